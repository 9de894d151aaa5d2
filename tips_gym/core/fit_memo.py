"""A store of finished FDM fits, so that runs with the same model-learning phase share it.

Two runs of a study that explore the same task with the same seed and settings (TIPS
and tele-operation in state space, or one method taught by two simulated teachers)
train the same forward dynamics model on the same transitions: the same numbers,
computed twice. While a :class:`FitMemo` is active (:func:`active_memo`), each
:meth:`~tips_gym.core.learners.DynamicsLearner.train` call is keyed by a digest of
everything it reads, and a call whose key was stored before loads what the first one
left instead of computing it again:

- the FDM's parameters and buffers, its structure (``repr``) and class;
- the optimiser's class, hyper-parameters and state (Adam's moments and step counts);
- the action codec's scaling, the batch size and the number of updates;
- the experience buffer's rows as sampling reads them;
- the random generator's state;
- torch's and NumPy's versions, torch's thread count and default dtype.

What it leaves after a hit is what the computation leaves: the same parameters,
gradients, optimiser state and generator state (tested bit for bit). The code of the
networks and of the training step is not in the key, so a memo is kept for one run of
the same code: :func:`tips_gym.study.reproduce.reproduce` keeps one in a temporary
folder for the length of a study, shared by its worker processes
(:func:`temporary_store`). That folder records the process that made it, so a later
study removes a folder whose maker was killed before it could (:func:`remove_orphaned`).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import stat
import tempfile
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import torch
from torch import nn

from tips_gym.core import atomic
from tips_gym.core.buffers import ExperienceBuffer
from tips_gym.core.parent_watch import identity, is_gone

__all__ = [
    "OWNER",
    "PREFIX",
    "FitMemo",
    "activate",
    "active_memo",
    "current_memo",
    "hits",
    "remove_orphaned",
    "temporary_store",
]

#: Bumped when what a stored fit holds changes.
FORMAT = 1
#: The name of a study's temporary store of fits in the system's temporary folder.
PREFIX = "tips-gym-fits-"
#: The file in a temporary store that names the process that made it.
OWNER = "owner.json"

_ACTIVE: FitMemo | None = None


class Learner(Protocol):
    """What a memo reads of a :class:`~tips_gym.core.learners.DynamicsLearner`."""

    @property
    def fdm(self) -> nn.Module: ...
    @property
    def optimizer(self) -> torch.optim.Optimizer: ...
    @property
    def codec(self) -> Any: ...
    @property
    def batch_size(self) -> int: ...
    @property
    def device(self) -> torch.device: ...


class FitMemo:
    """Finished FDM fits in ``folder``, one file per key; see the module's text.

    Several processes may share a folder: a fit is written atomically
    (:mod:`tips_gym.core.atomic`), so a reader sees a whole file or none. Two processes that miss
    the same key at once both compute it (the same numbers) and the second rename wins.

    Attributes:
        hits: Fits loaded instead of computed, in this process.
        misses: Fits computed and stored, in this process.

    """

    def __init__(self, folder: str | os.PathLike[str], *, create: bool = True) -> None:
        """Open ``folder``; ``create=False``: it must exist already (``FileNotFoundError``)."""
        self.folder = Path(folder)
        if create:
            self.folder.mkdir(parents=True, exist_ok=True)
        elif not stat.S_ISDIR(self.folder.stat().st_mode):
            raise NotADirectoryError(f"{self.folder} is not a folder")
        self.hits = 0
        self.misses = 0

    def key(
        self,
        learner: Learner,
        buffer: ExperienceBuffer,
        n_updates: int,
        rng: np.random.Generator,
    ) -> str:
        """The digest of everything ``learner.train(buffer, n_updates, rng)`` reads."""
        digest = hashlib.sha256()
        fdm, optimizer, codec = learner.fdm, learner.optimizer, learner.codec
        _feed(
            digest,
            {
                "format": FORMAT,
                "torch": torch.__version__,
                "numpy": np.__version__,
                "threads": torch.get_num_threads(),
                "dtype": str(torch.get_default_dtype()),
                "fdm": [_qualname(fdm), repr(fdm), fdm.training, fdm.state_dict()],
                "optimizer": [_qualname(optimizer), optimizer.state_dict()],
                # the space's own generator is not read by encoding; its bounds and kind
                # are in the codec's other fields
                "codec": {k: v for k, v in vars(codec).items() if k != "action_space"},
                "batch_size": learner.batch_size,
                "device": str(learner.device),
                "n_updates": int(n_updates),
                "buffer": [_qualname(buffer), buffer.sampled_rows()],
                "rng": [_qualname(rng.bit_generator), rng.bit_generator.state],
            },
        )
        return digest.hexdigest()

    def recall(self, key: str, learner: Learner, rng: np.random.Generator) -> float | None:
        """Load the fit stored under ``key`` into ``learner`` and ``rng``; its loss.

        None (and nothing changed) when no whole fit is stored under ``key``.
        """
        try:
            saved = torch.load(self._path(key), weights_only=True)
        except Exception:  # none, or not a whole fit (torch's errors vary by damage)
            return None
        learner.fdm.load_state_dict(saved["fdm"])
        learner.optimizer.load_state_dict(saved["optimizer"])
        for parameter, grad in zip(learner.fdm.parameters(), saved["grads"], strict=True):
            parameter.grad = grad
        rng.bit_generator.state = saved["rng"]
        self.hits += 1
        return float(saved["loss"])

    def store(self, key: str, learner: Learner, rng: np.random.Generator, loss: float) -> None:
        """Keep the fit that ``learner`` and ``rng`` now hold, and its ``loss``, under ``key``.

        A fit that cannot be written (a full disk, the folder gone) is not shared: a
        ``RuntimeWarning`` says so and the caller goes on with it.
        """
        saved = {
            "fdm": learner.fdm.state_dict(),
            "optimizer": learner.optimizer.state_dict(),
            "grads": [p.grad for p in learner.fdm.parameters()],
            "rng": rng.bit_generator.state,
            "loss": float(loss),
        }
        self.misses += 1
        try:
            with atomic.atomic_file(self._path(key)) as handle:
                torch.save(saved, handle)
        except OSError as exc:
            warnings.warn(
                f"an FDM fit could not be stored in {self.folder} ({exc}); the run goes on "
                "with it, and a later run with the same model-learning phase computes it again",
                RuntimeWarning,
                stacklevel=3,  # the caller of DynamicsLearner.train
            )

    def _path(self, key: str) -> Path:
        return self.folder / f"{key}.pt"


@contextlib.contextmanager
def temporary_store() -> Iterator[str]:
    """A new temporary folder for shared fits, removed when the block ends.

    Stores of earlier studies whose process is gone are removed first
    (:func:`remove_orphaned`); the new one records this process in :data:`OWNER`.
    """
    remove_orphaned()
    folder = tempfile.mkdtemp(prefix=PREFIX)
    try:
        atomic.write_json(Path(folder) / OWNER, identity())
        yield folder
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def remove_orphaned(root: str | os.PathLike[str] | None = None) -> list[Path]:
    """Remove the temporary stores in ``root`` (default: the system's) whose maker is gone.

    Only a store whose :data:`OWNER` names a process that has certainly ended
    (:func:`~tips_gym.core.parent_watch.is_gone`) is removed: a store of a study still
    running, or one that does not say whose it is, is kept.

    Returns:
        The folders removed.

    """
    removed = []
    for folder in Path(tempfile.gettempdir() if root is None else root).glob(PREFIX + "*"):
        try:
            record = json.loads((folder / OWNER).read_text())
        except (OSError, ValueError):
            continue  # no proof whose it is
        if is_gone(record):
            shutil.rmtree(folder, ignore_errors=True)
            removed.append(folder)
    return removed


def current_memo() -> FitMemo | None:
    """The memo that FDM fits of this process use now (None: fits are computed)."""
    return _ACTIVE


def hits() -> int:
    """Fits this process has loaded from its memo so far (0 without one)."""
    return _ACTIVE.hits if _ACTIVE is not None else 0


@contextlib.contextmanager
def active_memo(memo: FitMemo | None) -> Iterator[FitMemo | None]:
    """Make ``memo`` the process's memo (None: none) inside the block, in every thread."""
    global _ACTIVE
    before, _ACTIVE = _ACTIVE, memo
    try:
        yield memo
    finally:
        _ACTIVE = before


def activate(memo: FitMemo | None) -> None:
    """Make ``memo`` the process's memo until the process ends (a worker's start)."""
    global _ACTIVE
    _ACTIVE = memo


def _qualname(obj: object) -> str:
    cls = type(obj)
    return f"{cls.__module__}.{cls.__qualname__}"


def _feed(digest: Any, value: Any) -> None:
    """Feed ``value`` to ``digest``, tagged by kind so that different values differ."""
    if isinstance(value, torch.Tensor):
        flat = value.detach().cpu().contiguous().reshape(-1)
        digest.update(f"T{value.dtype}{tuple(value.shape)}".encode())
        if flat.numel():  # (an empty tensor has no bytes to view)
            digest.update(flat.view(torch.uint8).numpy().tobytes())
    elif isinstance(value, np.ndarray):
        digest.update(f"A{value.dtype}{value.shape}".encode())
        digest.update(np.ascontiguousarray(value).tobytes())
    elif isinstance(value, dict):
        digest.update(f"D{len(value)}".encode())
        for k in sorted(value, key=repr):
            _feed(digest, k)
            _feed(digest, value[k])
    elif isinstance(value, list | tuple):
        digest.update(f"L{len(value)}".encode())
        for item in value:
            _feed(digest, item)
    elif value is None or isinstance(value, bool | int | float | str | np.generic):
        digest.update(f"S{type(value).__name__}:{value!r}".encode())
    else:
        digest.update(f"R{_qualname(value)}:{json.dumps(repr(value))}".encode())
