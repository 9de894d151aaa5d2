"""Layer 5, teaching runs: teach, resume, replay and evaluate, each in a run folder.

A run folder holds ``config.json``, ``metrics.csv``, the feedback log, a checkpoint
after every finished episode, the recorded demonstrations and a learning-curve figure
(:mod:`tips_gym.runs.folder`). The teaching window is :mod:`tips_gym.runs.window`; a
person's input for a method :mod:`tips_gym.runs.person`; the screens between episodes
:mod:`tips_gym.runs.screens`; the NASA-TLX questionnaire :mod:`tips_gym.runs.questionnaire`.
"""

from __future__ import annotations

from tips_gym.methods.registry import names as _method_names
from tips_gym.runs.callbacks import TeachingCallback, TensorBoardCallback
from tips_gym.runs.evaluation import evaluate, evaluate_policy, load_run
from tips_gym.runs.export import POLICY_FORMATS, export_minari, export_policy
from tips_gym.runs.figures import plot_learning_curve
from tips_gym.runs.folder import (
    CHECKPOINT,
    CONFIG,
    FIGURE,
    LOG,
    METRICS,
    METRICS_FILE,
    MODEL,
    read_config,
)
from tips_gym.runs.teaching import compare_metrics, episode_seed, replay, resume, teach

__all__ = [
    "CHECKPOINT",
    "CONFIG",
    "FIGURE",
    "LOG",
    "METHODS",
    "METRICS",
    "METRICS_FILE",
    "MODEL",
    "POLICY_FORMATS",
    "TeachingCallback",
    "TensorBoardCallback",
    "compare_metrics",
    "episode_seed",
    "evaluate",
    "evaluate_policy",
    "export_minari",
    "export_policy",
    "load_run",
    "plot_learning_curve",
    "read_config",
    "replay",
    "resume",
    "teach",
]

#: The methods a run can use (:mod:`tips_gym.methods.registry`).
METHODS = tuple(_method_names())
