"""Load a run's policy and evaluate it alone."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from tips_gym import presets
from tips_gym.core.checkpoint import CheckpointError, load_checkpoint
from tips_gym.core.protocol import NoFeedback
from tips_gym.data.demonstrations import FOLDER as DEMONSTRATIONS
from tips_gym.methods import registry as methods
from tips_gym.runs.folder import CHECKPOINT, CONFIG, METRICS_FILE, read_config
from tips_gym.tasks.evaluation import evaluate_policy
from tips_gym.tasks.registry import get as get_preset

__all__ = ["check_preset", "evaluate", "evaluate_policy", "load_run"]


def load_run(path: str | os.PathLike[str]) -> tuple[Any, dict[str, Any]]:
    """A wrapper (with no feedback) rebuilt from a run folder or a checkpoint file."""
    path = Path(path)
    checkpoint = path / CHECKPOINT if path.is_dir() else path
    if path.is_dir() and not checkpoint.exists() and not (path / CONFIG).exists():
        raise CheckpointError(f"{path} is not a run folder: it has no {CONFIG} and no {CHECKPOINT}")
    if path.is_dir() and not checkpoint.exists():
        raise CheckpointError(
            f"run {path} has no {CHECKPOINT} yet (no episode finished); nothing to load"
        )
    info = load_checkpoint(checkpoint).get("run")
    if not isinstance(info, dict) or "env_id" not in info:
        raise CheckpointError(f"checkpoint {checkpoint} does not say which env it was made on")
    check_preset(info, checkpoint)
    if path.is_dir() and (path / CONFIG).exists():
        check_preset(read_config(path), path)
    env_id = str(info["env_id"])
    method = methods.get(str(info.get("method", "tips")))
    if not method.learns_policy:
        raise ValueError(
            f"{path} is a {info['method']} run: tele-operation learns no policy, so there is "
            "nothing to load or evaluate; the episodes' returns are the demonstrator's own "
            f"(in {METRICS_FILE}), and its demonstrations are in {DEMONSTRATIONS}/"
        )
    if not method.has_model:
        saved = load_checkpoint(checkpoint)
        action = saved["spaces"]["action"]
        k = 1 if action["type"] == "Discrete" else int(np.prod(action["shape"]))
        rebuilt = presets.make_method(method.name, env_id, feedback=NoFeedback(k))
        rebuilt.load_state_dict(saved)
        return rebuilt, {**info, "checkpoint": str(checkpoint)}
    space = get_preset(env_id).space()
    wrapper = method.wrapper.load(
        checkpoint, get_preset(env_id).make_env(), NoFeedback(space.k), space, progress=False
    )
    return wrapper, {**info, "checkpoint": str(checkpoint)}


def check_preset(config: dict[str, Any], where: str | os.PathLike[str]) -> None:
    """Refuse a run whose recorded preset entry point (``"preset"``) is not loaded here.

    The entry point is provenance: it is never imported from a run's files
    (:func:`tips_gym.presets.require`).
    """
    entry = config.get("preset")
    presets.require(None if entry is None else str(entry), f"run {os.fspath(where)}")


def evaluate(
    path: str | os.PathLike[str], *, episodes: int = 10, seed: int = 10_000
) -> dict[str, Any]:
    """Evaluate the policy of a run folder or checkpoint; returns returns and their summary."""
    wrapper, info = load_run(path)
    result = evaluate_policy(wrapper, info["env_id"], episodes=episodes, seed=seed)
    preset = get_preset(info["env_id"])
    result.update(
        env_id=info["env_id"],
        teaching_episodes=wrapper.episodes,
        normalised_return=preset.normalise(result["return_mean"]),
        return_range=list(preset.return_range),
    )
    return result
