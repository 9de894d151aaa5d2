"""Teaching again from a run's configuration: the ``teach`` arguments its file records.

:func:`teach_arguments` gives the :func:`~tips_gym.runs.teach` arguments that a
``config.json`` records, to change and teach with.

Example:
    >>> from tips_gym.runs.rerun import teach_arguments
    >>> config = {"env_id": "CartPole-v1", "method": "tips", "teacher": "expert",
    ...           "episodes": 3, "seed": 2, "overrides": {"batch_size": 8}}
    >>> sorted(teach_arguments(config).items())  # doctest: +NORMALIZE_WHITESPACE
    [('env_id', 'CartPole-v1'), ('episodes', 3), ('method', 'tips'),
     ('overrides', {'batch_size': 8}), ('seed', 2), ('teacher', 'expert')]

"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from tips_gym.feedback.teachers import NOISE_PRESETS
from tips_gym.runs.folder import CONFIG
from tips_gym.runs.teaching import config_noise

__all__ = ["read_run_config", "teach_arguments"]

#: The entries of a run's configuration that are :func:`~tips_gym.runs.teach` arguments.
ARGUMENTS = ("method", "episodes", "seed", "eval_episodes", "teacher_model")


def read_run_config(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The configuration in ``path``: a run's ``config.json`` (or a copy), or a run folder.

    Only its form is checked here; :func:`~tips_gym.runs.teach` checks every value.

    Raises:
        ValueError: No such file, not JSON, or not a JSON object with an ``env_id``.

    """
    given = Path(path)
    file = given / CONFIG if given.is_dir() else given
    if not file.is_file():
        raise ValueError(f"{given} is neither a run folder nor a run's {CONFIG}")
    try:
        config = json.loads(file.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{file} is not a readable JSON file: {exc}") from exc
    if not isinstance(config, dict) or not isinstance(config.get("env_id"), str):
        raise ValueError(f"{file} is not a run's configuration (a JSON object with an env_id)")
    return config


def teach_arguments(config: dict[str, Any]) -> dict[str, Any]:
    """The keyword arguments of :func:`~tips_gym.runs.teach` that made the run.

    ``env_id``, ``method``, ``episodes``, ``seed``, ``eval_episodes``, ``teacher_model``
    and ``overrides`` (the wrapper settings it changed) as recorded, and ``teacher``: the
    simulated teacher's noise preset, or its own
    :class:`~tips_gym.feedback.teachers.NoiseModel`. A run taught by a person or another
    source has no ``teacher`` here (give a feedback source or a teacher). The preset entry
    point a run recorded (``"preset"``) is left out: loading it runs its module, so the
    caller names it.

    Raises:
        ValueError: A ``"noise"`` entry that is not a NoiseModel's fields, or
            ``overrides`` that are not a JSON object.

    """
    arguments: dict[str, Any] = {"env_id": config["env_id"]}
    arguments.update({key: config[key] for key in ARGUMENTS if key in config})
    if "noise" in config:
        arguments["teacher"] = config_noise(config)
    elif config.get("teacher") in NOISE_PRESETS:
        arguments["teacher"] = config["teacher"]
    overrides = config.get("overrides")
    if overrides is not None:
        if not isinstance(overrides, dict):
            raise ValueError(f"overrides must be a JSON object of settings, got {overrides!r}")
        arguments["overrides"] = dict(overrides)
    return arguments
