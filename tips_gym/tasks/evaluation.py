"""Run a policy alone on a task: no feedback, no learning."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

from tips_gym.core.config import SEED
from tips_gym.tasks.registry import get, names

__all__ = ["SUCCESS_KEYS", "evaluate_policy", "policy_function"]

#: The ``info`` keys that say whether an episode reached its goal, looked up in order
#: (robosuite and tips_gym's robot tasks: ``success``; Gymnasium-Robotics: ``is_success``).
SUCCESS_KEYS = ("success", "is_success")


def evaluate_policy(
    policy: Any,
    env_id: str,
    *,
    episodes: int = 10,
    seed: int = 0,
    env: gym.Env[Any, Any] | None = None,
) -> dict[str, Any]:
    """Run a policy alone (no feedback, no learning) for ``episodes`` on ``env_id``.

    Args:
        policy: An object with Stable-Baselines3's ``predict(obs) -> (action, state)``
            (a teaching wrapper, a BC or GAIL policy, an SB3 model) or a callable
            ``obs -> action``.
        env_id: The task: a preset's env, else ``gym.make(env_id)``.
        episodes: Evaluation episodes (reset seeds ``seed``, ``seed + 1``, ...).
        seed: The first episode's reset seed.
        env: An env to evaluate on instead of making one (it is not closed).

    Returns:
        ``returns``, ``return_mean``, ``return_std``; where the last ``info`` of the
        episodes has ``success`` or ``is_success`` (:data:`SUCCESS_KEYS`), also
        ``successes`` (one bool per episode) and ``success_rate``.

    """
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes must be an int >= 1, got {episodes!r}")
    SEED("seed", seed)
    act = policy_function(policy)
    own = env is None
    if env is None:
        env = get(env_id).make_env() if env_id in names() else gym.make(env_id)
    returns, successes = [], []
    try:
        for i in range(episodes):
            total, info = _episode(act, env, seed + i)
            returns.append(total)
            successes.append(_success(info))
    finally:
        if own:
            env.close()
    result: dict[str, Any] = {
        "returns": returns,
        "return_mean": float(np.mean(returns)),
        "return_std": float(np.std(returns)),
    }
    reached = [s for s in successes if s is not None]
    if len(reached) == len(successes):
        result["successes"] = reached
        result["success_rate"] = float(np.mean(reached))
    return result


def policy_function(policy: Any) -> Callable[[Any], Any]:
    """``obs -> action`` from an object with SB3's ``predict`` or from a callable.

    Raises:
        TypeError: Neither.

    """
    predict = getattr(policy, "predict", None)
    if callable(predict):
        return lambda obs: predict(obs)[0]
    if callable(policy):
        return policy
    raise TypeError(
        "policy must have Stable-Baselines3's predict(obs) -> (action, state) or be a "
        f"callable obs -> action, got {policy!r}"
    )


def _episode(act: Callable[[Any], Any], env: gym.Env[Any, Any], seed: int) -> tuple[float, Any]:
    obs, info = env.reset(seed=seed)
    total, done = 0.0, False
    while not done:
        obs, reward, terminated, truncated, info = env.step(act(obs))
        total += float(reward)
        done = terminated or truncated
    return total, info


def _success(info: dict[str, Any]) -> bool | None:
    for key in SUCCESS_KEYS:
        if key in info:
            return bool(np.asarray(info[key]).any())
    return None
