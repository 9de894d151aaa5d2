"""Tele-operation baselines: the demonstrator drives, nothing is learnt.

The paper compares TIPS with a person tele-operating the task, in action space (the
person commands the action) and in state space (the person commands how the feedback
coordinates should change and the forward dynamics model picks the action). Both
wrappers here have the shape of :class:`~tips_gym.TIPSWrapper` and
:class:`~tips_gym.methods.dcoach.DCOACHWrapper` (``predict``, ``last_episode``, ``episodes``,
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

from collections.abc import Callable, Sequence
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces

from tips_gym.core.actions import make_codec
from tips_gym.core.checkpoint import plain
from tips_gym.core.protocol import Control, FeedbackSource
from tips_gym.core.spaces import FeedbackSpace
from tips_gym.core.wrapper import TIPSWrapper
from tips_gym.feedback.demonstrators import (
    Demonstrator,
    ReplayDemonstrator,
    SimulatedDemonstrator,
    neutral_action,
)
from tips_gym.feedback.teleop import action_names
from tips_gym.methods.dcoach import episode_summary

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

_neutral_action = neutral_action  # the wrappers' argument of the same name shadows it


def _plain_action(action: Any) -> Any:
    """An action as JSON-able config (an int or a list)."""
    if isinstance(action, np.ndarray):
        return action.tolist()
    return action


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
        if plain(state["spaces"]["action"]) != plain(self._codec.spec()):
            raise ValueError(
                f"the state was saved for action space {state['spaces']['action']}, this env "
                f"has {self._codec.spec()}"
            )
        self.episodes = int(state["counters"]["episodes"])
        self.total_steps = int(state["counters"]["total_steps"])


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
