"""Demonstrators: who commands the action in action-space tele-operation.

A demonstrator is ``obs -> action | None`` (``None``: hold the previous command), with
``reset(obs, info)``, ``control()`` and ``close()`` where it has them. Shipped here: a
simulated person (:class:`SimulatedDemonstrator`, the task's expert with the simulated
teachers' noise model) and the replay of a recorded run (:class:`ReplayDemonstrator`);
a person's keyboard or gamepad is in :mod:`tips_gym.feedback.teleop`.
"""

from __future__ import annotations

import os
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces

from tips_gym.core.protocol import Control
from tips_gym.data.demonstrations import read_episodes
from tips_gym.feedback.replay import ReplayFeedback
from tips_gym.feedback.teachers import NoiseModel, _check_threshold, resolve_noise

__all__ = ["Demonstrator", "ReplayDemonstrator", "SimulatedDemonstrator", "neutral_action"]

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
