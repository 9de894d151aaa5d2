"""How far one step moves the feedback coordinates: the scale of the error constant.

TIPS realises ``g(s) + h * e``: the action whose predicted next feedback coordinates are
nearest. When ``e`` is small against what one step changes anyway (gravity, momentum),
the nearest action can be one that *opposes* the asked direction, because the
coordinate already moves further than ``e`` without help. :func:`one_step_change`
measures that scale on an env under random actions, per feedback coordinate, so that
``e`` can be chosen from it (the docs' "Your own environment" suggests three times the
root mean square).

>>> import gymnasium as gym
>>> from tips_gym.core.spaces import FeedbackSpace
>>> change = one_step_change(gym.make("MountainCar-v0"), FeedbackSpace.from_indices([1]))
>>> 0.0005 < change["rms"][0] < 0.002
True
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from tips_gym.core.spaces import FeedbackSpace

__all__ = ["one_step_change"]


def one_step_change(
    env: gym.Env[Any, Any], space: FeedbackSpace, *, steps: int = 2000, seed: int = 0
) -> dict[str, Any]:
    """One step's change of each feedback coordinate under uniform random actions.

    Args:
        env: The environment (stepped ``steps`` times; reset when an episode ends).
        space: The feedback coordinates.
        steps: Random steps to measure.
        seed: Seeds the resets and the action space.

    Returns:
        ``{"names", "rms", "p90", "steps"}``: per coordinate the root mean square and
        the 90th percentile of ``|g(s') - g(s)|``.

    """
    if isinstance(steps, bool) or not isinstance(steps, int) or steps < 1:
        raise ValueError(f"steps must be an int >= 1, got {steps!r}")
    env.action_space.seed(seed)
    obs, _ = env.reset(seed=seed)
    before, changes = _coordinates(space, obs), []
    for _ in range(steps):
        obs, _, terminated, truncated, _ = env.step(env.action_space.sample())
        after = _coordinates(space, obs)
        changes.append(np.abs(after - before))
        if terminated or truncated:
            obs, _ = env.reset()
            after = _coordinates(space, obs)
        before = after
    delta = np.asarray(changes)
    return {
        "names": list(space.names),
        "rms": np.sqrt(np.mean(delta**2, axis=0)).tolist(),
        "p90": np.percentile(delta, 90, axis=0).tolist(),
        "steps": steps,
    }


def _coordinates(space: FeedbackSpace, obs: Any) -> np.ndarray:
    batch = {k: np.asarray(v)[None] for k, v in obs.items()} if isinstance(obs, dict) else (
        np.asarray(obs, dtype=np.float64)[None]
    )  # fmt: skip
    return np.asarray(space(batch), dtype=np.float64)[0]
