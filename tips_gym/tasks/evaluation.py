"""Run a policy alone on a task: no feedback, no learning."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

from tips_gym.core.config import SEED
from tips_gym.tasks.registry import get, names

__all__ = ["evaluate_policy"]


def evaluate_policy(
    predict: Callable[[Any], Any], env_id: str, *, episodes: int = 10, seed: int = 0
) -> dict[str, Any]:
    """Run a policy alone (no feedback, no learning) for ``episodes`` on ``env_id``."""
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes must be an int >= 1, got {episodes!r}")
    SEED("seed", seed)
    env = get(env_id).make_env() if env_id in names() else gym.make(env_id)
    returns = []
    try:
        for i in range(episodes):
            obs, _ = env.reset(seed=seed + i)
            total, done = 0.0, False
            while not done:
                obs, reward, terminated, truncated, _ = env.step(predict(obs))
                total += float(reward)
                done = terminated or truncated
            returns.append(total)
    finally:
        env.close()
    return {
        "returns": returns,
        "return_mean": float(np.mean(returns)),
        "return_std": float(np.std(returns)),
    }
