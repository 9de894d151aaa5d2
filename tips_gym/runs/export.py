"""Export a run: its policy as TorchScript or ONNX, its recorded episodes as a Minari dataset."""

from __future__ import annotations

import io
import os
import shutil
import warnings
from pathlib import Path
from typing import Any

import torch

from tips_gym.core import atomic
from tips_gym.data.demonstrations import (
    check_dataset_id,
    datasets_root,
    episode_buffer,
    read_episodes,
)
from tips_gym.runs.evaluation import check_preset, load_run
from tips_gym.runs.folder import CHECKPOINT, CONFIG, read_config
from tips_gym.tasks.registry import get as get_preset

__all__ = ["POLICY_FORMATS", "check_minari_target", "check_policy_target", "export_minari",
           "export_policy"]  # fmt: skip

#: The policy files :func:`export_policy` writes, by suffix.
POLICY_FORMATS = {".pt": "TorchScript", ".onnx": "ONNX"}


def check_policy_target(
    run: str | os.PathLike[str], path: str | os.PathLike[str], *, force: bool = False
) -> Path:
    """The policy file ``path`` checked before anything is written; returned as a ``Path``.

    Refused: a suffix other than :data:`POLICY_FORMATS`, a path inside the run folder
    (its files are the run's: a checkpoint replaced by a module could no longer be
    resumed or evaluated) or inside any other run folder, a folder, and an existing file
    unless ``force``.

    Raises:
        ValueError: Naming the path and what is accepted.

    """
    path = Path(path)
    if path.suffix not in POLICY_FORMATS:
        raise ValueError(
            f"the policy file's suffix chooses its format: .pt (TorchScript) or .onnx (ONNX); "
            f"got {str(path)!r}"
        )
    target = path.absolute().resolve()
    source = Path(run).absolute().resolve()
    folder = source if source.is_dir() else source.parent
    inside = folder == target.parent or folder in target.parents
    if inside or _is_run_folder(target.parent):
        where = folder if inside else target.parent
        raise ValueError(
            f"export never writes into a run folder: {path} is inside {where}, whose files "
            "the run needs; write the policy outside it"
        )
    if target.is_dir():
        raise ValueError(f"{path} is a folder; give the policy a file name ending in .pt or .onnx")
    if target.exists() and not force:
        raise ValueError(
            f"{path} exists and is kept; choose another file, or replace it with --force "
            "(force=True)"
        )
    return path


def _is_run_folder(folder: Path) -> bool:
    """Whether ``folder`` holds a run (its ``config.json`` or ``checkpoint.pt``)."""
    return (folder / CONFIG).is_file() or (folder / CHECKPOINT).is_file()


def export_policy(
    run: str | os.PathLike[str], path: str | os.PathLike[str], *, force: bool = False
) -> Path:
    """Write a run's policy as one self-contained file: TorchScript (``.pt``) or ONNX.

    The file holds the policy with its input standardisation and its action decoding
    (:class:`~tips_gym.core.action_policy.ActionPolicy`): a batch of flat float32
    observations ``(n, obs_dim)`` in, the env's actions out (``Discrete``: int64
    indices ``(n,)``; ``Box``: float32 ``(n, *shape)``), as ``predict`` gives them.
    Load it without tips_gym: ``torch.jit.load(path)``, or an ONNX Runtime
    ``InferenceSession(path)`` with input ``observation`` and output ``action``
    (ONNX needs the ``onnx`` package: ``pip install tips_gym[export]``).

    The file is written atomically (beside its destination, then renamed over it).

    Args:
        run: A run folder or checkpoint (:func:`~tips_gym.runs.load_run`).
        path: The file to write; its suffix chooses the format (:data:`POLICY_FORMATS`).
            Never inside a run folder (:func:`check_policy_target`).
        force: Replace an existing file at ``path`` (default: refuse it).

    Raises:
        ValueError: Another suffix, a path inside a run folder, an existing file without
            ``force``, or a run whose method learns no policy.
        ImportError: ONNX without the ``onnx`` package.

    """
    path = check_policy_target(run, path, force=force)
    wrapper, _ = load_run(run)
    try:
        module = wrapper.action_policy()
        obs_dim = int(module.mean.shape[0])
    finally:
        wrapper.close()
    buffer = io.BytesIO()
    with warnings.catch_warnings():  # torch 2.9+ calls both formats legacy; both still load
        warnings.simplefilter("ignore", DeprecationWarning)
        if path.suffix == ".pt":
            torch.jit.save(torch.jit.script(module), buffer)
        else:
            _onnx(module, obs_dim, buffer)
    atomic.write_bytes(path, buffer.getvalue())
    return path


def _onnx(module: torch.nn.Module, obs_dim: int, buffer: io.BytesIO) -> None:
    """ONNX with a dynamic batch axis (TorchScript-based exporter unless onnxscript is there)."""
    try:
        import onnx  # noqa: F401  (torch's exporter needs it)
    except ImportError as exc:
        raise ImportError(
            "exporting to ONNX needs the onnx package: pip install 'tips_gym[export]' "
            "(onnx and onnxruntime), or export TorchScript (.pt)"
        ) from exc
    try:
        import onnxscript  # noqa: F401
    except ImportError:
        dynamo = False
    else:
        dynamo = True
    torch.onnx.export(
        module,
        (torch.zeros(1, obs_dim),),
        buffer,  # type: ignore[arg-type]  # the TorchScript-based exporter takes a file object
        input_names=["observation"],
        output_names=["action"],
        dynamic_axes={"observation": {0: "batch"}, "action": {0: "batch"}},
        dynamo=dynamo,
    )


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

    run = Path(run)
    config, kept = _minari_plan(run, dataset_id, root, successful_only, threshold)
    env_id = str(config["env_id"])
    preset = get_preset(env_id)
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
        path = _new_dataset(datasets, dataset_id)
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


def check_minari_target(
    run: str | os.PathLike[str],
    dataset_id: str,
    *,
    root: str | os.PathLike[str] | None = None,
    successful_only: bool = False,
    threshold: float = 0.4,
) -> None:
    """Everything :func:`export_minari` checks before it writes, with nothing written.

    Raises:
        ValueError: See :func:`export_minari`.

    """
    _minari_plan(Path(run), dataset_id, root, successful_only, threshold)
    with datasets_root(root) as datasets:
        _new_dataset(datasets, dataset_id)


def _minari_plan(
    run: Path,
    dataset_id: str,
    root: str | os.PathLike[str] | None,
    successful_only: bool,
    threshold: float,
) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """The run's config and the episodes to export, every input checked."""
    check_dataset_id(dataset_id)
    config = read_config(run)
    check_preset(config, run)
    preset = get_preset(str(config["env_id"]))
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
    return config, kept


def _new_dataset(datasets: Path, dataset_id: str) -> Path:
    """The folder of a new dataset ``dataset_id``; refused when it exists."""
    path = datasets / dataset_id
    if path.exists():
        raise ValueError(
            f"a Minari dataset {dataset_id!r} already exists at {path}; choose another "
            "name or version, or delete it (minari.delete_dataset)"
        )
    return path


def _description(count: int, successful_only: bool, config: dict[str, Any], name: str) -> str:
    """The dataset description written when the caller gives none."""
    return (
        f"{count} {'successful ' if successful_only else ''}teaching episodes of "
        f"{config['env_id']} recorded by tips_gym (method {config.get('method', 'tips')}, "
        f"demonstrator/teacher {config['teacher']}, seed {config['seed']}) from run {name}; "
        "actions are the executed ones, infos['feedback'] the feedback or command of each step."
    )
