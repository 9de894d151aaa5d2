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
>>> 0.0005 < min(change["rms"]) < 0.002
True
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from tips_gym.core.spaces import FeedbackSpace
from tips_gym.core.wrapper import TIPSWrapper

__all__ = ["calibrate_error_constant", "one_step_change"]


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


def calibrate_error_constant(
    make_env: Callable[[], gym.Env[Any, Any]],
    feedback: Any,
    space: FeedbackSpace,
    *,
    scales: Sequence[float] = (1.0, 3.0),
    episodes: int = 5,
    seed: int = 0,
    **settings: Any,
) -> dict[str, Any]:
    """Choose ``e`` among multiples of one step's change by the teaching episodes' returns.

    For each scale, a new :class:`~tips_gym.TIPSWrapper` with ``e = scale × rms`` (of
    :func:`one_step_change` on ``make_env()``) is taught ``episodes`` episodes by
    ``feedback``, and the scale whose episodes return more on average is kept. It looks
    only at what teaching shows: the teacher's corrections realised or not, not the
    policy alone. A person teaches these episodes too (``2 × episodes`` by default).

    Args:
        make_env: Makes the environment (called once per scale, and once to measure).
        feedback: The feedback source (reset at each episode's start, as always).
        space: The feedback coordinates.
        scales: The multiples of the rms change to try.
        episodes: Teaching episodes per scale.
        seed: The wrappers' seed; episode ``i`` resets with ``seed * 1000 + i``.
        **settings: Further :class:`~tips_gym.TIPSWrapper` settings.

    Returns:
        ``{"scales", "error_constants", "teaching_returns", "scale", "error_constant"}``:
        what was tried, the mean teaching return of each, and the choice.

    Raises:
        ValueError: No scale, a scale that is not positive, or ``episodes`` below 1.

    """
    scales = [float(s) for s in scales]
    if not scales or not all(s > 0 for s in scales):
        raise ValueError(f"scales must be positive numbers, got {scales!r}")
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes must be an int >= 1, got {episodes!r}")
    probe = make_env()
    try:
        rms = np.asarray(one_step_change(probe, space, seed=seed)["rms"])
    finally:
        probe.close()
    constants, returns = [], []
    for scale in scales:
        error = (scale * rms).tolist()
        wrapper = TIPSWrapper(make_env(), feedback, space, error_constant=error, seed=seed,
                              progress=False, **settings)  # fmt: skip
        try:
            returns.append(float(np.mean([_episode(wrapper, seed * 1000 + i)
                                          for i in range(episodes)])))  # fmt: skip
        finally:
            wrapper.close()
        constants.append(error)
    best = int(np.argmax(returns))
    return {"scales": scales, "error_constants": constants, "teaching_returns": returns,
            "scale": scales[best], "error_constant": constants[best]}  # fmt: skip


def _episode(wrapper: Any, seed: int) -> float:
    """One teaching episode of ``wrapper`` (the agent: its own policy); its return."""
    obs, _ = wrapper.reset(seed=seed)
    done, total = False, 0.0
    while not done:
        obs, reward, terminated, truncated, _ = wrapper.step(wrapper.predict(obs)[0])
        total += float(reward)
        done = terminated or truncated
    return total
