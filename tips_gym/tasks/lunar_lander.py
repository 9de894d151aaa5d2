"""LunarLanderContinuous-v3's preset: feedback on the vertical and angular velocity."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym

from tips_gym.core.protocol import FeedbackSource
from tips_gym.core.spaces import FeedbackSpace
from tips_gym.feedback.teachers import TargetTeacher
from tips_gym.tasks.experts import LunarLanderExpert
from tips_gym.tasks.registry import Preset
from tips_gym.tasks.table1 import TABLE_1_CONTINUOUS

__all__ = ["LUNAR_LANDER", "preset"]


def _lunar_lander_space() -> FeedbackSpace:
    return FeedbackSpace.from_indices([3, 5], names=["vertical_velocity", "angular_velocity"])


def _lunar_lander_expert(env: gym.Env[Any, Any]) -> Callable[[Any], Any]:
    return LunarLanderExpert()


def _lunar_lander_teacher(env: gym.Env[Any, Any], noise: Any, seed: Any) -> FeedbackSource:
    expert = LunarLanderExpert()
    return TargetTeacher(
        expert.corrections, expert, threshold=_LUNAR_THRESHOLD, noise=noise, seed=seed, k=2
    )


#: The heuristic lander acts on corrections above 0.05 (its discrete version's rule).
_LUNAR_THRESHOLD = 0.05


LUNAR_LANDER = Preset(
    env_id="LunarLanderContinuous-v3",
    space=_lunar_lander_space,
    wrapper={
        "error_constant": 0.15,
        "n_action_samples": 500,
        "n_exploration_steps": 20_000,
        **TABLE_1_CONTINUOUS,
    },
    return_range=(-240.0, 285.0),
    expert=_lunar_lander_expert,
    teacher_threshold=_LUNAR_THRESHOLD,
    fps=50.0,
    teacher=_lunar_lander_teacher,
    action_threshold=0.1,
    dcoach_error_constant=1.0,
    notes=(
        "Table 1 of the paper. Feedback on the vertical and the angular velocity "
        "(observation entries 3 and 5): the authors' implementation with Table 1's "
        "e = 0.15, N_a = 500 and N_e = 20000 corrects these, and one step cannot move the "
        "vertical position or the angle by e. D-COACH's error constant is the authors' 1.0. "
        "Box2D cannot be copied for a look-ahead, so the "
        "state-space teacher follows the heuristic lander's own corrections toward its "
        "hover height and angle (TargetTeacher). Return range: -240 is the mean return "
        "of uniformly random actions, 285 that of the heuristic lander (30 seeds each: "
        "-239 and 286)."
    ),
)


def preset() -> Preset:
    """LunarLanderContinuous-v3's preset (the registry's entry point)."""
    return LUNAR_LANDER
