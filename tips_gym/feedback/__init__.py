"""Feedback sources: who says how the state should change."""

from __future__ import annotations

from tips_gym.core.protocol import Control, FeedbackSource, NoFeedback, TipsInfo, check_feedback
from tips_gym.feedback.replay import FeedbackLog, ReplayFeedback, read_log
from tips_gym.feedback.teachers import (
    NOISE_PRESETS,
    ActionTeacher,
    NoiseModel,
    StateTeacher,
    TargetTeacher,
)

__all__ = [
    "NOISE_PRESETS",
    "ActionTeacher",
    "Control",
    "FeedbackLog",
    "FeedbackSource",
    "NoFeedback",
    "NoiseModel",
    "ReplayFeedback",
    "StateTeacher",
    "TargetTeacher",
    "TipsInfo",
    "check_feedback",
    "read_log",
]
