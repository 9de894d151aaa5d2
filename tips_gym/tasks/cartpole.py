"""CartPole-v1's preset: feedback on the pole tip's horizontal velocity."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

from tips_gym.core.spaces import FeedbackSpace
from tips_gym.tasks.experts import CartPoleExpert
from tips_gym.tasks.registry import Preset

__all__ = ["CARTPOLE", "preset"]


def _cartpole_tip_velocity(obs: np.ndarray) -> np.ndarray:
    """Horizontal velocity of the pole tip: cart velocity plus pole rotation (length 1 m)."""
    obs = np.asarray(obs)
    return (obs[:, 1] + 1.0 * np.cos(obs[:, 2]) * obs[:, 3])[:, None]


def _cartpole_space() -> FeedbackSpace:
    return FeedbackSpace(["pole_tip_velocity"], _cartpole_tip_velocity)


def _cartpole_expert(env: gym.Env[Any, Any]) -> Callable[[Any], Any]:
    return CartPoleExpert(env)


CARTPOLE = Preset(
    env_id="CartPole-v1",
    space=_cartpole_space,
    wrapper={
        "error_constant": 0.1,
        "n_action_samples": 10,
        "n_exploration_steps": 500,
        "max_exploration_steps": 0,  # the paper's fixed model-learning phase
        "t_update": 10,
        "fdm_hidden": (16, 16),
        "policy_hidden": (16, 16),
        "learning_rate": 0.005,
        "batch_size": 16,
    },
    return_range=(0.0, 500.0),
    expert=_cartpole_expert,
    teacher_threshold=0.01,
    fps=50.0,
    action_threshold=0.5,
    notes=(
        "Table 1 of the paper. The feedback coordinate is the pole tip's horizontal "
        "velocity: Gymnasium integrates CartPole with explicit Euler, so the tip's "
        "position (and the pole angle) one step ahead is the same for both actions, "
        "while its velocity responds at once. Returns range from 0 to the 500-step limit."
    ),
)


def preset() -> Preset:
    """CartPole-v1's preset (the registry's entry point)."""
    return CARTPOLE
