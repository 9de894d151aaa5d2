"""Export a run's recorded episodes as a Minari dataset."""

from __future__ import annotations

import os
import shutil
import warnings
from pathlib import Path
from typing import Any

from tips_gym.core import atomic
from tips_gym.data.demonstrations import (
    check_dataset_id,
    datasets_root,
    episode_buffer,
    read_episodes,
)
from tips_gym.runs.folder import read_config
from tips_gym.tasks.registry import get as get_preset

__all__ = ["export_minari"]


def export_minari(
    run: str | os.PathLike[str],
    dataset_id: str,
    *,
    root: str | os.PathLike[str] | None = None,
    successful_only: bool = False,
    threshold: float = 0.4,
    author: str | None = None,
    author_email: str | None = None,
    code_permalink: str | None = None,
    description: str | None = None,
) -> Path:
    """Write a run's recorded episodes as a Minari dataset (HDF5); return its folder.

    Each episode becomes one Minari episode (ids from 0, in teaching order) with the
    run's observations, executed actions, rewards, terminations and truncations, and
    the episode's reset seed. ``infos`` holds, per entry (``T + 1`` of them, the first
    for the reset, as Minari stores infos): ``feedback`` (int8, ``(T + 1, k)``: the
    ``h`` of the step that led there, zeros at the reset), ``substituted`` (bool) and
    ``teaching_episode`` (the run's episode number). The dataset's reference scores
    are the task's return range, so ``minari.get_normalized_score`` gives the same
    normalised return as the run's ``metrics.csv``.

    Args:
        run: A run folder (``tips-gym teach --out``).
        dataset_id: Minari's ``[namespace/]name-v<version>``.
        root: The datasets folder (default Minari's own: ``MINARI_DATASETS_PATH`` or
            ``~/.minari/datasets``); the environment variable is set only while writing.
        successful_only: Only episodes whose normalised return is at least ``threshold``.
        threshold: The normalised return a successful episode reaches.
        author: Minari metadata (recommended by Minari; omitted when not given).
        author_email: Minari metadata.
        code_permalink: Minari metadata.
        description: The dataset's description (default: one naming the run).

    Raises:
        ValueError: A bad id, an existing dataset, a run without recorded episodes, or
            no episode left after ``successful_only``.

    """
    import minari
    from minari.data_collector import EpisodeBuffer

    check_dataset_id(dataset_id)
    run = Path(run)
    config = read_config(run)
    env_id = str(config["env_id"])
    preset = get_preset(env_id)
    episodes = read_episodes(run)
    kept = [
        e for e in episodes
        if not successful_only or preset.normalise(float(e["rewards"].sum())) >= threshold
    ]  # fmt: skip
    if not kept:
        raise ValueError(
            f"none of the {len(episodes)} episodes of {run} reaches a normalised return of "
            f"{threshold} (successful_only); nothing to export"
        )
    buffers = [episode_buffer(EpisodeBuffer, i, e) for i, e in enumerate(kept)]
    method = str(config.get("method", "tips"))
    if description is None:
        description = _description(len(kept), successful_only, config, run.name)
    env = preset.make_env()
    try:
        spec, obs_space, act_space = env.spec, env.observation_space, env.action_space
    finally:
        env.close()
    low, high = preset.return_range
    with datasets_root(root) as datasets:
        path = datasets / dataset_id
        if path.exists():
            raise ValueError(
                f"a Minari dataset {dataset_id!r} already exists at {path}; choose another "
                "name or version, or delete it (minari.delete_dataset)"
            )
        try:
            with warnings.catch_warnings():
                warnings.filterwarnings("ignore", message=r".*is set to None", module="minari")
                minari.create_dataset_from_buffers(
                    dataset_id,
                    buffers,
                    env=spec,
                    observation_space=obs_space,
                    action_space=act_space,
                    algorithm_name=f"tips_gym/{method}",
                    author=author,
                    author_email=author_email,
                    code_permalink=code_permalink,
                    ref_min_score=float(low),
                    ref_max_score=float(high),
                    description=description,
                    data_format="hdf5",
                )
        except BaseException:
            shutil.rmtree(path, ignore_errors=True)  # leave no half dataset behind
            raise
    provenance = {
        "run": str(run.resolve()),
        "env_id": env_id,
        "method": method,
        "teaching_episodes": [int(e["episode"]) for e in kept],
    }
    atomic.write_json(path / "tips_gym.json", provenance)
    return path


def _description(count: int, successful_only: bool, config: dict[str, Any], name: str) -> str:
    """The dataset description written when the caller gives none."""
    return (
        f"{count} {'successful ' if successful_only else ''}teaching episodes of "
        f"{config['env_id']} recorded by tips_gym (method {config.get('method', 'tips')}, "
        f"demonstrator/teacher {config['teacher']}, seed {config['seed']}) from run {name}; "
        "actions are the executed ones, infos['feedback'] the feedback or command of each step."
    )
