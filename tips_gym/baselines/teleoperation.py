"""Tele-operation baselines: the demonstrator drives, nothing is learnt.

The paper compares TIPS with a person tele-operating the task, in action space (the
person commands the action) and in state space (the person commands how the feedback
coordinates should change and the forward dynamics model picks the action). Both
wrappers here have the shape of :class:`~tips_gym.TIPSWrapper` and
:class:`~tips_gym.dcoach.DCOACHWrapper` (``predict``, ``last_episode``, ``episodes``,
``state_dict``, ``info["tips"]``, ...), so a teaching run drives them unchanged; their
episodes' returns are the demonstrator's own, and their recorded trajectories
(``<run>/demonstrations/``) are state–action demonstrations.

- :class:`ActionTeleopWrapper` (``teleop-action``): a demonstrator ``obs -> action | None``
  (:class:`~tips_gym.feedback.teleop.KeyboardTeleop`,
  :class:`~tips_gym.feedback.teleop.GamepadTeleop`, or :class:`SimulatedDemonstrator`)
  commands the action; ``None`` holds the previous command.
- :class:`StateTeleopWrapper` (``teleop-state``): a
  :class:`~tips_gym.feedback.FeedbackSource` gives ``h`` exactly as for TIPS and the
  action is selected with the FDM exactly as in TIPS; without feedback the previous
  action is held. No policy is trained.
"""

from __future__ import annotations

import os
from collections import deque
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces

from tips_gym.actions import make_codec
from tips_gym.dcoach import episode_summary
from tips_gym.feedback.base import Control, FeedbackSource
from tips_gym.feedback.teachers import NoiseModel, _check_threshold, resolve_noise
from tips_gym.feedback.teleop import action_names
from tips_gym.spaces import FeedbackSpace
from tips_gym.wrapper import TIPSWrapper

__all__ = [
    "TELEOP_METHODS",
    "ActionTeleopWrapper",
    "Demonstrator",
    "ReplayDemonstrator",
    "SimulatedDemonstrator",
    "StateTeleopWrapper",
    "neutral_action",
]

#: The run methods of this module.
TELEOP_METHODS = ("teleop-action", "teleop-state")

#: What :class:`StateTeleopWrapper` executes without feedback: the previous action or
#: the neutral one.
IDLE = ("state", "hold", "neutral")

#: What commands the action: one observation in, an env action (or None: hold) out.
Demonstrator = Callable[[Any], Any]


def neutral_action(action_space: spaces.Space[Any], given: Any = None) -> Any:
    """The action held before the demonstrator's first command of an episode.

    ``Box``: zeros, clipped into the bounds (no torque, engines off). ``Discrete``: the
    middle action ``start + (n - 1) // 2`` (CartPole: 0, push left; three actions: the
    middle one, usually "none"). ``given`` overrides it (checked against the space).

    Raises:
        ValueError: A ``given`` action outside the space.
        TypeError: Another kind of action space.

    """
    if isinstance(action_space, spaces.Discrete):
        if given is None:
            return int(action_space.start) + (int(action_space.n) - 1) // 2
        if isinstance(given, bool) or not isinstance(given, int | np.integer):
            raise ValueError(
                f"neutral_action must be an int action of {action_space}, got {given!r}"
            )
        if not action_space.contains(np.int64(given)):
            raise ValueError(f"neutral_action {given!r} is not an action of {action_space}")
        return int(given)
    if isinstance(action_space, spaces.Box):
        low, high = action_space.low, action_space.high
        if given is None:
            return np.clip(np.zeros_like(low), low, high).astype(action_space.dtype)
        try:
            arr = np.asarray(given, dtype=action_space.dtype).reshape(action_space.shape)
        except (TypeError, ValueError) as exc:
            raise ValueError(
                f"neutral_action must be an action of shape {action_space.shape}, got {given!r}"
            ) from exc
        if not (np.all(np.isfinite(arr)) and np.all(arr >= low) and np.all(arr <= high)):
            raise ValueError(f"neutral_action {arr.tolist()} is outside the action box")
        return arr
    raise TypeError(f"tele-operation takes Discrete or Box action spaces, got {action_space}")


_neutral_action = neutral_action  # the wrappers' argument of the same name shadows it


def _plain_action(action: Any) -> Any:
    """An action as JSON-able config (an int or a list)."""
    if isinstance(action, np.ndarray):
        return action.tolist()
    return action


# ----------------------------------------------------------------------------- demonstrator


class SimulatedDemonstrator:
    """A simulated person tele-operating in action space: the expert, with a noise model.

    It holds a command, as a person holds a key or a stick, and at each step:

    1. compares the held command ``c`` with the expert's action ``a*``; dimensions where
       ``|a*_j - c_j| <= threshold_j`` need no change;
    2. ``one_key``: only the dimension with the largest change (relative to its
       threshold) moves;
    3. a wrong sign (probability ``wrong_sign_probability`` per moving dimension) flips
       that dimension's change: the command goes to ``c_j - (a*_j - c_j)``, clipped into
       the action box;
    4. with probability ``p(t) = feedback_probability * exp(-decay * t)`` (``t``: steps
       judged so far, across episodes) the changed command is taken up; otherwise the
       previous command is held (reaction lag);
    5. ``delay``: what was decided at step ``t`` is commanded at step ``t + delay`` (the
       first ``delay`` steps of an episode hold the neutral action).

    ``Discrete`` actions (CartPole): the command is an action index and the same rules
    apply to the index: a change is needed when ``a* != c``, it goes to ``a*``, and a
    wrong sign goes to ``c - (a* - c)`` clipped into ``[start, start + n - 1]`` (with two
    actions: the command stays, like pressing the key that is already held).

    It returns the new command when it changed, ``None`` when it holds (the wrapper
    then keeps executing the held command). The random draws are those of the
    simulated teachers (:class:`~tips_gym.feedback.teachers.NoiseModel`, one gate and one
    flip per dimension per step), from its own generator; :meth:`state_dict` keeps it
    so that a resumed run continues exactly.

    Args:
        expert: ``obs -> action`` that solves the task.
        action_space: The env's action space (Discrete or Box).
        threshold: Changes at most this are not made (Box: scalar or one per dimension).
        noise: A preset name (``expert``, ``non_expert``) or a NoiseModel.
        seed: Seeds the noise.
        neutral: The command held at an episode's start (default :func:`neutral_action`).

    Example:
        >>> import numpy as np
        >>> from gymnasium.spaces import Box
        >>> demo = SimulatedDemonstrator(lambda obs: np.array([0.5, -0.2]),
        ...                              Box(-1, 1, (2,)), threshold=0.1, noise="expert")
        >>> demo.reset(None, {})
        >>> demo(None).tolist()  # the second dimension differs by 0.2 > 0.1: both move
        [0.5, -0.20000000298023224]
        >>> demo(None) is None  # nothing left to change: the command is held
        True

    """

    def __init__(
        self,
        expert: Demonstrator,
        action_space: spaces.Space[Any],
        *,
        threshold: Any = 0.0,
        noise: str | NoiseModel = "non_expert",
        seed: Any = None,
        neutral: Any = None,
    ) -> None:
        if not callable(expert):
            raise TypeError(f"expert must be a callable obs -> action, got {expert!r}")
        self.expert = expert
        self.action_space = action_space
        self.noise = resolve_noise(noise)
        self.neutral = neutral_action(action_space, neutral)
        self._discrete = isinstance(action_space, spaces.Discrete)
        if self._discrete:
            assert isinstance(action_space, spaces.Discrete)
            self._k = 1
            self._low = np.array([float(action_space.start)])
            self._high = np.array([float(action_space.start + action_space.n - 1)])
            self._threshold = _check_threshold(0.5, 1)
        else:
            assert isinstance(action_space, spaces.Box)
            self._k = int(np.prod(action_space.shape))
            self._low = action_space.low.astype(np.float64).reshape(-1)
            self._high = action_space.high.astype(np.float64).reshape(-1)
            self._threshold = _check_threshold(threshold, self._k)
        self._rng = np.random.default_rng(seed)
        self._pending: deque[np.ndarray | None] = deque()
        self._command = self._raw(self.neutral)
        self.steps = 0  # steps judged so far, across episodes
        self.given = 0  # steps at which the command changed, across episodes

    def _raw(self, action: Any) -> np.ndarray:
        return np.asarray(action, dtype=np.float64).reshape(-1).copy()

    def _env(self, raw: np.ndarray) -> Any:
        if self._discrete:
            return round(float(raw[0]))
        assert isinstance(self.action_space, spaces.Box)
        return raw.reshape(self.action_space.shape).astype(self.action_space.dtype)

    def reset(self, obs: Any, info: dict[str, Any]) -> None:
        """An episode starts: the command goes back to neutral, pending ones are dropped."""
        self._pending.clear()
        self._command = self._raw(self.neutral)

    def __call__(self, obs: Any) -> Any:
        """The new command (an env action), or None to hold the previous one."""
        target = self._raw(self.expert(obs))
        if target.shape != self._command.shape:
            raise ValueError(
                f"the expert's action has {target.size} dimensions, the action space {self._k}"
            )
        change = target - self._command
        moving = np.abs(change) > self._threshold
        if self.noise.one_key and np.count_nonzero(moving) > 1:
            with np.errstate(divide="ignore", invalid="ignore"):
                ratio = np.where(moving, np.abs(change) / self._threshold, -np.inf)
            best = np.lexsort((np.abs(change), ratio))[-1]
            moving = np.arange(self._k) == best
        gate, flips = self._rng.random(), self._rng.random(self._k)
        change = np.where(flips < self.noise.wrong_sign_probability, -change, change)
        decided: np.ndarray | None = None
        if moving.any() and gate < self.noise.probability(self.steps):
            new = np.where(moving, self._command + change, self._command)
            decided = np.clip(new, self._low, self._high)
        self.steps += 1
        self._pending.append(decided)
        if len(self._pending) <= self.noise.delay:
            return None
        out = self._pending.popleft()
        if out is None or np.array_equal(out, self._command):
            return None
        self._command = out
        self.given += 1
        return self._env(out)

    def state_dict(self) -> dict[str, Any]:
        """The random state and counters (a run checkpoints between episodes)."""
        return {"rng": self._rng.bit_generator.state, "steps": self.steps, "given": self.given}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what :meth:`state_dict` saved."""
        self._rng.bit_generator.state = state["rng"]
        self.steps, self.given = int(state["steps"]), int(state["given"])

    def close(self) -> None:
        """Nothing to release."""


class ReplayDemonstrator:
    """Commands, step by step, the actions a tele-operation run recorded.

    It reads the run's ``demonstrations/`` (the executed actions and whether the
    demonstrator commanded them) and its feedback log (the episode ends and quits a
    person asked for), so that replaying a person's run reproduces it.

    Args:
        run: A ``teleop-action`` run folder.
        first_episode: The episode the first :meth:`reset` replays.

    """

    def __init__(self, run: str | os.PathLike[str], first_episode: int = 0) -> None:
        from tips_gym.demonstrations import read_episodes
        from tips_gym.feedback.replay import ReplayFeedback

        self._episodes = read_episodes(run)
        self._controls = ReplayFeedback(Path(run) / "feedback.jsonl", first_episode)
        self._episode = first_episode - 1
        self._step = 0
        self._held: Any = None

    def reset(self, obs: Any, info: dict[str, Any]) -> None:
        """Move to the next recorded episode."""
        self._episode += 1
        self._step = 0
        self._held = None
        self._controls.reset(obs, info)

    def __call__(self, obs: Any) -> Any:
        """The recorded command of this step (None where the run held its command)."""
        self._controls(obs, None, {})
        step, self._step = self._step, self._step + 1
        if self._episode >= len(self._episodes):
            return None
        episode = self._episodes[self._episode]
        if step >= len(episode["actions"]):
            return None
        action = episode["actions"][step]
        action = action.item() if action.ndim == 0 else action
        previous, self._held = self._held, action
        commanded = bool(episode["substituted"][step]) if "substituted" in episode else True
        if not commanded and (previous is None or np.array_equal(previous, action)):
            return None  # the run held its command (the neutral one at the start)
        return action

    def control(self) -> Control:
        """The control request recorded at the step just replayed."""
        return self._controls.control()

    def close(self) -> None:
        """Nothing to release."""


# ----------------------------------------------------------------------------- action space


class ActionTeleopWrapper(gym.Wrapper[Any, Any, Any, Any], gym.utils.RecordConstructorArgs):
    """Tele-operation in action space: the demonstrator's command is executed.

    At every step the demonstrator (``obs -> action``, or ``None``) is asked; a command
    is executed, ``None`` holds the previous command (at an episode's start: the neutral
    action, :func:`neutral_action`). The action passed to :meth:`step` is ignored:
    :meth:`predict` returns the held command. Nothing is learnt.

    A step counts as feedback (``feedback_steps``, ``info["tips"]["substituted"]``) when
    the demonstrator commanded something other than the neutral action (a held key, a
    stick off centre, a simulated demonstrator's change); ``info["tips"]["feedback"]``
    is then ``sign(command - neutral)`` per action dimension (``Discrete``: ``[1]``), and
    zeros otherwise. ``demonstrations`` counts the recorded state–action pairs: every
    step (held commands are the demonstrator's too).

    Args:
        env: A Gymnasium env with a Discrete or Box action space.
        demonstrator: ``obs -> action | None``; ``reset(obs, info)``, ``control()`` and
            ``close()`` are called when it has them.
        neutral_action: The action held before the first command (default: zeros, or
            the middle Discrete action).

    """

    def __init__(
        self,
        env: gym.Env[Any, Any],
        demonstrator: Demonstrator,
        *,
        neutral_action: Any = None,
    ) -> None:
        gym.Wrapper.__init__(self, env)
        if not callable(demonstrator):
            raise TypeError(
                f"demonstrator must be a callable obs -> action (or None), got {demonstrator!r}"
            )
        self._names = tuple(action_names(env.action_space))
        self._codec = make_codec(env.action_space)
        self._neutral = _neutral_action(env.action_space, neutral_action)
        self.config: dict[str, Any] = {"neutral_action": _plain_action(self._neutral)}
        gym.utils.RecordConstructorArgs.__init__(self, **self.config)
        self._source = demonstrator
        self._control: Callable[[], Control] | None = getattr(demonstrator, "control", None)
        self._discrete = isinstance(env.action_space, spaces.Discrete)
        self._zero = np.zeros(len(self._names), dtype=np.int8)
        self.model_ready = True
        self.episodes = self.total_steps = 0
        self.last_episode: dict[str, Any] = {}
        self.quit_requested = False
        self._open = False
        self._held: Any = self._neutral
        self._obs: Any = None
        self._stats: dict[str, Any] = {}

    @property
    def feedback(self) -> Any:
        """The demonstrator."""
        return self._source

    @property
    def feedback_names(self) -> tuple[str, ...]:
        """One per action dimension: ``action`` (Discrete) or ``action_0``, ``action_1``, ..."""
        return self._names

    @property
    def neutral(self) -> Any:
        """The action held before the demonstrator's first command."""
        return self._neutral

    def learn_model(self) -> None:
        """Nothing to learn."""

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Start an episode holding the neutral action."""
        if self._open and self._stats["steps"]:
            self._end_episode()
        obs, info = self.env.reset(seed=seed, options=options)
        self._obs, self._held, self._open = obs, self._neutral, True
        self._stats = {"steps": 0, "return": 0.0, "feedback_steps": 0}
        reset = getattr(self._source, "reset", None)
        if callable(reset):
            reset(obs, info)
        return obs, info

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """Ask the demonstrator, execute its command (or hold the previous one)."""
        if not self._open:
            raise RuntimeError("call reset() before step(), and after an episode ends")
        command = self._source(self._obs)
        control = self._control() if self._control is not None else Control.NONE
        h = self._zero
        if command is not None:
            command = self._check(command)
            if self._discrete:
                h = np.ones(1, np.int8)
            elif not np.array_equal(command, self._neutral):
                h = np.sign(np.asarray(command, np.float64) - self._neutral).astype(np.int8)
                h = h.reshape(-1)
            self._held = command
        commanded = bool(h.any())
        executed = self._held
        obs, reward, terminated, truncated, info = self.env.step(executed)
        stats = self._stats
        stats["steps"] += 1
        stats["return"] += float(reward)
        stats["feedback_steps"] += commanded
        self.total_steps += 1
        if control is Control.END_EPISODE or control is Control.QUIT:
            truncated = True
            self.quit_requested = control is Control.QUIT
        info["tips"] = {
            "feedback": h,
            "substituted": commanded,
            "action": executed,
            "desired": None,
            "control": control.value,
        }
        self._obs = obs
        if terminated or truncated:
            self._end_episode()
        return obs, reward, terminated, truncated, info

    def _check(self, command: Any) -> Any:
        space = self.env.action_space
        if self._discrete:
            value = command.item() if isinstance(command, np.ndarray) else command
            if isinstance(value, bool) or not isinstance(value, int | np.integer):
                raise ValueError(
                    f"the demonstrator commanded {command!r}, not an action of {space}"
                )
            if not space.contains(np.int64(value)):
                raise ValueError(
                    f"the demonstrator commanded {command!r}, not an action of {space}"
                )
            return int(value)
        assert isinstance(space, spaces.Box)
        arr = np.asarray(command, dtype=space.dtype)
        if arr.shape != space.shape:
            raise ValueError(
                f"the demonstrator commanded an action of shape {arr.shape}; the action space "
                f"has shape {space.shape}"
            )
        return np.clip(arr, space.low, space.high)

    def predict(self, obs: Any) -> Any:
        """The held command (what is executed when the demonstrator gives none)."""
        return self._held.copy() if isinstance(self._held, np.ndarray) else self._held

    def _end_episode(self) -> None:
        self._open = False
        self.last_episode = episode_summary(
            self.episodes, self._stats, float("nan"), self.total_steps
        )
        self.episodes += 1

    def close(self) -> None:
        """Close the demonstrator (when it can be) and the env."""
        close = getattr(self._source, "close", None)
        if callable(close):
            close()
        super().close()

    def state_dict(self) -> dict[str, Any]:
        """Counters (the demonstrator's own state is checkpointed by the run)."""
        return {
            "method": "teleop-action",
            "config": self.config,
            "spaces": {"action": self._codec.spec()},
            "counters": {
                "episodes": self.episodes,
                "total_steps": self.total_steps,
                "model_ready": True,
            },
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what :meth:`state_dict` saved.

        Raises:
            ValueError: A state of another method or action space.

        """
        if state.get("method") != "teleop-action":
            raise ValueError(f"not an action tele-operation state (method {state.get('method')!r})")
        if _plain(state["spaces"]["action"]) != _plain(self._codec.spec()):
            raise ValueError(
                f"the state was saved for action space {state['spaces']['action']}, this env "
                f"has {self._codec.spec()}"
            )
        self.episodes = int(state["counters"]["episodes"])
        self.total_steps = int(state["counters"]["total_steps"])


def _plain(obj: Any) -> Any:
    from tips_gym.wrapper import _plain as plain

    return plain(obj)


# ----------------------------------------------------------------------------- state space


class StateTeleopWrapper(TIPSWrapper):
    """Tele-operation in state space: TIPS's action selection without a policy.

    The feedback source gives ``h`` per feedback coordinate exactly as for
    :class:`~tips_gym.TIPSWrapper` (the simulated state teacher, a keyboard), and with
    feedback the action is chosen exactly as TIPS chooses it (same selector, FDM,
    model-learning phase of ``n_exploration_steps`` and FDM updates after every
    episode). Without feedback the commanded state is held: the selector chooses the
    action whose predicted feedback coordinates stay where they are (``h = 0``). No
    policy is trained: the demonstration buffer stays empty, and :meth:`predict`
    returns the action that will be executed without feedback (at an episode's start
    the neutral action, :func:`neutral_action`).

    Takes :class:`~tips_gym.TIPSWrapper`'s arguments, ``neutral_action`` and ``idle``,
    what happens without feedback: ``"state"`` (default) holds the state as above,
    ``"hold"`` holds the previous action, ``"neutral"`` executes the neutral action
    (with ``"hold"`` a torque-controlled arm keeps the last selected torque). The
    policy's settings are accepted and unused.
    ``last_episode["demonstrations"]`` counts the recorded state–action pairs (every
    step).
    """

    def __init__(
        self,
        env: gym.Env[Any, Any],
        feedback: FeedbackSource,
        space: FeedbackSpace,
        error_constant: float | Sequence[float] = 0.1,
        n_action_samples: int = 10,
        *,
        neutral_action: Any = None,
        idle: str = "state",
        **kwargs: Any,
    ) -> None:
        if idle not in IDLE:
            raise ValueError(f"idle must be one of {list(IDLE)}, got {idle!r}")
        super().__init__(env, feedback, space, error_constant, n_action_samples, **kwargs)
        self._neutral = _neutral_action(env.action_space, neutral_action)
        self.config["neutral_action"] = _plain_action(self._neutral)
        self.config["idle"] = idle
        self._held: Any = self._neutral

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Start an episode holding the neutral action (the first runs model learning)."""
        self._held = self._neutral
        return super().reset(seed=seed, options=options)

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """As TIPS's step, but without feedback the idle action (``idle``) is executed."""
        out = super().step(self._held)
        idle = self.config["idle"]
        if idle == "state" and self._episode_open and self._flat_finite:
            self._held = self._hold_state()  # for the next step, should it get no feedback
        elif idle != "neutral":
            self._held = out[4]["tips"]["action"]
        return out

    def _hold_state(self) -> Any:
        """The action whose predicted feedback coordinates equal the current ones."""
        obs = torch.as_tensor(self._flat, device=self._device)[None]
        desired = self._coordinates(self._flat[None])[0]
        return self._codec.to_env(self._selector(self.fdm, obs, desired).action)

    def predict(self, obs: Any) -> Any:
        """The held action (teleoperation has no policy)."""
        return self._held.copy() if isinstance(self._held, np.ndarray) else self._held

    def _demonstrate(self, raw: np.ndarray) -> None:
        self._stats["feedback_steps"] += 1  # no demonstration buffer, no policy update

    def _end_episode(self) -> None:
        super()._end_episode()
        self.last_episode["demonstrations"] = self.total_steps

    def state_dict(self) -> dict[str, Any]:
        """TIPS's state (FDM, experience, counters, RNG), marked as a tele-operation."""
        return {**super().state_dict(), "method": "teleop-state"}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what :meth:`state_dict` saved.

        Raises:
            ValueError: A state of another method.

        """
        if state.get("method") != "teleop-state":
            raise ValueError(f"not a state tele-operation state (method {state.get('method')!r})")
        super().load_state_dict(state)
