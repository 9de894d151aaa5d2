"""The competence check of a simulated teacher: an agent that only obeys it must succeed.

A simulated teacher is a measuring instrument. Before a study trusts it, an agent with
no policy and no learning, that does what the teacher says and nothing else, must reach
the task's goal with it:

- obeying state-space feedback ``h``: execute the candidate action whose next feedback
  coordinates (by the simulator's own look-ahead) lie nearest ``g(s) + h·e``;
- obeying action-space feedback ``h``: execute ``a + e·h`` (clipped to the Box) where
  ``a`` is the last action; for Discrete actions, move ``h`` indices (clipped).

With no feedback the agent repeats its last action (``silent="hold"``) or does nothing
(``silent="idle"``: the Box action nearest zero, e.g. engines off or no torque).

:func:`obey` runs such an agent and returns its episodes (:class:`Episode`).
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from tips_gym.core.protocol import FeedbackSource
from tips_gym.core.spaces import FeedbackSpace, batch_of_one
from tips_gym.feedback.lookahead import Lookahead, SimulatorLookahead

__all__ = ["SILENT", "Episode", "candidate_actions", "obey"]

#: What an obeying agent does on a step without feedback (:func:`obey`'s ``silent``).
SILENT = ("hold", "idle")


@dataclass(frozen=True)
class Episode:
    """One episode of an obeying agent.

    Attributes:
        reward: The episode's return.
        observations: Every observation from the reset to the last step.
        feedback_steps: Steps with non-zero feedback.
        terminated: Whether the episode terminated (rather than being truncated).

    """

    reward: float
    observations: list[Any]
    feedback_steps: int
    terminated: bool


def candidate_actions(
    action_space: spaces.Space[Any], per_dimension: int = 9, bounds: float | None = None
) -> list[Any]:
    """Every Discrete action, or a grid of ``per_dimension`` values per Box dimension.

    ``bounds`` narrows a Box to ``[-bounds, bounds]`` (as a TIPS preset's
    ``candidate_bounds``).
    """
    if isinstance(action_space, spaces.Discrete):
        return [int(action_space.start) + i for i in range(int(action_space.n))]
    if isinstance(action_space, spaces.Box) and action_space.is_bounded():
        low, high = action_space.low.ravel(), action_space.high.ravel()
        if bounds is not None:
            low, high = np.maximum(low, -bounds), np.minimum(high, bounds)
        axes = [np.linspace(lo, hi, per_dimension) for lo, hi in zip(low, high, strict=True)]
        return [
            np.array(values, dtype=action_space.dtype).reshape(action_space.shape)
            for values in itertools.product(*axes)
        ]
    raise TypeError(f"obey needs a Discrete or bounded Box action space, got {action_space}")


def _realise(
    obs: Any,
    h: np.ndarray,
    space: FeedbackSpace,
    error_constant: np.ndarray,
    lookahead: Lookahead,
    candidates: Sequence[Any],
) -> Any:
    desired = space(batch_of_one(obs))[0] + h * error_constant
    reached = np.stack([space(batch_of_one(lookahead(a)))[0] for a in candidates])
    distance = np.linalg.norm(reached - desired, axis=1)
    return candidates[int(np.argmin(distance))]


def _correct(action: Any, h: np.ndarray, error_constant: float, action_space: Any) -> Any:
    if isinstance(action_space, spaces.Discrete):
        lo, hi = int(action_space.start), int(action_space.start + action_space.n - 1)
        return int(np.clip(int(action) + int(h.ravel()[0]), lo, hi))
    moved = np.asarray(action, dtype=np.float64) + error_constant * h.reshape(action_space.shape)
    return np.clip(moved, action_space.low, action_space.high).astype(action_space.dtype)


def obey(
    env: gym.Env[Any, Any],
    teacher: FeedbackSource,
    *,
    kind: Literal["state", "action"],
    error_constant: Any,
    space: FeedbackSpace | None = None,
    lookahead: Lookahead | None = None,
    episodes: int = 3,
    seed: int = 0,
    per_dimension: int = 9,
    candidate_bounds: float | None = None,
    silent: str = "hold",
) -> list[Episode]:
    """Run an agent that only obeys ``teacher`` on ``env``; return its episodes.

    Args:
        env: The task (with its time limit); the teacher watches the same env.
        teacher: The feedback source under test.
        kind: ``"state"`` (needs ``space`` and a look-ahead) or ``"action"``.
        error_constant: ``e``: per coordinate (state) or the action step (action).
        space: The feedback coordinates the teacher's ``h`` refers to (state kind).
        lookahead: Where an action would take the env; defaults to
            :class:`~tips_gym.feedback.lookahead.SimulatorLookahead` on ``env``.
        episodes: How many episodes, seeded ``seed, seed + 1, ...``.
        seed: The first episode's seed.
        per_dimension: Candidate values per Box dimension when realising state feedback.
        candidate_bounds: Narrows the candidates to ``[-b, b]`` (a preset's setting).
        silent: Without feedback, ``"hold"`` repeats the last action, ``"idle"`` takes
            the Box action nearest zero (Box action spaces only: a Discrete space has no
            "do nothing").

    """
    if kind not in ("state", "action"):
        raise ValueError(f"kind must be 'state' or 'action', got {kind!r}")
    if silent not in SILENT:
        raise ValueError(f"silent must be one of {SILENT}, got {silent!r}")
    if silent == "idle" and not isinstance(env.action_space, spaces.Box):
        raise ValueError(
            f"silent='idle' needs a Box action space (a Discrete space has no 'do nothing' "
            f"action), got {env.action_space}; use silent='hold'"
        )
    if kind == "state":
        if not isinstance(space, FeedbackSpace):
            raise TypeError(f"obeying state feedback needs space=, a FeedbackSpace, got {space!r}")
        lookahead = SimulatorLookahead(env) if lookahead is None else lookahead
        candidates = candidate_actions(env.action_space, per_dimension, candidate_bounds)
    else:
        candidates = []
    return [
        _episode(env, teacher, kind, error_constant, space, lookahead, candidates, silent, seed + i)
        for i in range(episodes)
    ]


def _episode(
    env: gym.Env[Any, Any],
    teacher: FeedbackSource,
    kind: str,
    error_constant: Any,
    space: FeedbackSpace | None,
    lookahead: Lookahead | None,
    candidates: Sequence[Any],
    silent: str,
    seed: int,
) -> Episode:
    obs, info = env.reset(seed=seed)
    teacher.reset(obs, info)
    action, observations, reward, given = _start_action(env.action_space), [obs], 0.0, 0
    while True:
        h = np.asarray(teacher(obs, action, info), dtype=np.float64)
        if h.any():
            given += 1
            if kind == "state":
                e = np.broadcast_to(np.asarray(error_constant, dtype=np.float64), h.shape)
                action = _realise(obs, h, space, e, lookahead, candidates)  # type: ignore[arg-type]
            else:
                action = _correct(action, h, float(error_constant), env.action_space)
        elif silent == "idle":
            action = _start_action(env.action_space)
        obs, r, terminated, truncated, info = env.step(action)
        observations.append(obs)
        reward += float(r)
        if terminated or truncated:
            return Episode(reward, observations, given, bool(terminated))


def _start_action(action_space: spaces.Space[Any]) -> Any:
    if isinstance(action_space, spaces.Discrete):
        return int(action_space.start)
    if not isinstance(action_space, spaces.Box):
        raise TypeError(f"obey needs a Discrete or Box action space, got {action_space}")
    zero = np.zeros(action_space.shape)
    return np.clip(zero, action_space.low, action_space.high).astype(action_space.dtype)
