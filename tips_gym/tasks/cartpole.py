"""CartPole-v1's preset: feedback on the pole tip's horizontal velocity."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

from tips_gym.core.spaces import FeedbackSpace
from tips_gym.tasks.experts import CartPoleExpert
from tips_gym.tasks.registry import Preset
from tips_gym.tasks.scene import Anchor, Cue, Scene

__all__ = ["CARTPOLE", "preset"]


def _cartpole_tip_velocity(obs: np.ndarray) -> np.ndarray:
    """Horizontal velocity of the pole tip: cart velocity plus pole rotation (length 1 m)."""
    obs = np.asarray(obs)
    return (obs[:, 1] + 1.0 * np.cos(obs[:, 2]) * obs[:, 3])[:, None]


def _cartpole_space() -> FeedbackSpace:
    return FeedbackSpace(["pole_tip_velocity"], _cartpole_tip_velocity)


def _pole_tip(env: Any) -> Anchor | None:
    """The pole tip's pixel in CartPole's frame, and the cart's for the push.

    Gymnasium draws a 600x400 frame: the cart's top 100 pixels above the bottom, a pole
    of ``2 * length`` upwards from the axle.
    """
    if getattr(env, "state", None) is None:
        return None
    x, _, theta, _ = np.asarray(env.state, dtype=float)
    width, height = env.screen_width, env.screen_height
    scale = width / (2 * env.x_threshold)
    cart_x, axle_y = x * scale + width / 2, 100 + 30 / 4
    reach = scale * 2 * env.length - 5  # the drawn pole ends half its width short
    tip = (cart_x + reach * np.sin(theta), height - (axle_y + reach * np.cos(theta)))
    return Anchor(tip, ((1.0, 0.0),), action_pixel=(cart_x, height - 100 + 30))


def _push(action: Any) -> str:
    return ("push left", "push right")[int(action)]


def _push_direction(action: Any) -> tuple[float, float]:
    return (-1.0, 0.0) if int(action) == 0 else (1.0, 0.0)


CARTPOLE_SCENE = Scene(
    (Cue("pole tip", "left", "right"),),
    anchor=_pole_tip,
    action=_push,
    action_direction=_push_direction,
)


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
    people_fps=10.0,
    scene=CARTPOLE_SCENE,
    action_threshold=0.5,
    notes=(
        "Table 1 of the paper. The feedback coordinate is the pole tip's horizontal "
        "velocity: Gymnasium integrates CartPole with explicit Euler, so the tip's "
        "position (and the pole angle) one step ahead is the same for both actions, "
        "while its velocity responds at once. Returns range from 0 to the 500-step limit. "
        "A person teaches at 10 steps a second (people_fps), a fifth of the task's own "
        "50: a reaction time of 0.2-0.6 s then spans 2-6 steps, where at 50 it spans "
        "10-30 and the pole has fallen before the answer arrives."
    ),
)


def preset() -> Preset:
    """CartPole-v1's preset (the registry's entry point)."""
    return CARTPOLE
