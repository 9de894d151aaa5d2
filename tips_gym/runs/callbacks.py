"""Callbacks on the teaching loop: called per step and per episode; TensorBoard's is one."""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

from tips_gym.core.protocol import TipsInfo

__all__ = ["Callbacks", "TeachingCallback", "TensorBoardCallback", "latest_run_number"]


@runtime_checkable
class TeachingCallback(Protocol):
    """What :func:`tips_gym.runs.teach` calls; a callback may define either method or both.

    ``on_step(wrapper, episode, step, tips)``: after every teaching step, with the
    wrapper, the episode number (from 0), the step in the episode (from 0) and that
    step's ``info["tips"]``. ``on_episode(wrapper, row)``: after every finished episode
    has been written (metrics row, log, checkpoint), with its ``metrics.csv`` row as a
    dict; returning ``False`` stops teaching there (the run stays resumable). Other
    return values are ignored.

    Example:
        >>> class Count:
        ...     steps = 0
        ...     def on_step(self, wrapper, episode, step, tips):
        ...         self.steps += 1
        >>> isinstance(Count(), TeachingCallback)
        True

    """


class Callbacks:
    """A list of callbacks called in order; checked up front."""

    def __init__(self, callbacks: Sequence[Any] | None) -> None:
        callbacks = list(callbacks or ())
        for callback in callbacks:
            if not any(callable(getattr(callback, n, None)) for n in ("on_step", "on_episode")):
                raise TypeError(
                    "a teaching callback has on_step(wrapper, episode, step, tips) and/or "
                    f"on_episode(wrapper, row); {callback!r} has neither"
                )
        self._steps = [c.on_step for c in callbacks if callable(getattr(c, "on_step", None))]
        self._episodes = [
            c.on_episode for c in callbacks if callable(getattr(c, "on_episode", None))
        ]
        self._closers = [c.close for c in callbacks if callable(getattr(c, "close", None))]

    def __bool__(self) -> bool:
        return bool(self._steps or self._episodes)

    @property
    def per_step(self) -> bool:
        """Whether any callback wants every step."""
        return bool(self._steps)

    @property
    def per_episode(self) -> bool:
        """Whether any callback wants every finished episode."""
        return bool(self._episodes)

    def step(self, wrapper: Any, episode: int, step: int, tips: TipsInfo) -> None:
        """Call every ``on_step``."""
        for on_step in self._steps:
            on_step(wrapper, episode, step, tips)

    def episode(self, wrapper: Any, row: dict[str, Any]) -> bool:
        """Call every ``on_episode``; ``False`` when one of them asks to stop."""
        answers = [on_episode(wrapper, dict(row)) for on_episode in self._episodes]
        return not any(answer is False for answer in answers)

    def close(self) -> None:
        """Close the callbacks that can be closed (a TensorBoard writer)."""
        for close in self._closers:
            close()


class TensorBoardCallback:
    """Write each episode's metrics as TensorBoard scalars (``torch.utils.tensorboard``).

    Tags are ``teaching/<column>`` of ``metrics.csv`` (return, normalised return,
    feedback rate, losses, evaluation columns when present), with the episode number
    (from 1) as the step. Each run writes into its own subfolder of ``log_dir``,
    ``<name>_<n>``, with ``n`` one more than the highest already there (Stable-Baselines3's
    convention, so runs into one folder are separate TensorBoard runs); a resumed run
    (``resume=True``) continues in the highest one. Needs the ``tensorboard`` package
    (``pip install 'tips_gym[tensorboard]'``).

    Args:
        log_dir: The TensorBoard log folder (``tensorboard --logdir`` it).
        name: The run's name in it (``tips-gym teach`` gives the run folder's name).
        resume: Continue in ``<name>_<n>`` of the highest ``n`` (a new one if none).

    Raises:
        ImportError: Without the ``tensorboard`` package.
        ValueError: A ``name`` that is empty or holds a path separator.

    """

    COLUMNS = (
        "return",
        "normalised_return",
        "steps",
        "feedback_rate",
        "policy_loss",
        "fdm_loss",
        "eval_return_mean",
        "eval_normalised_return",
    )

    def __init__(
        self, log_dir: str | os.PathLike[str], name: str = "teaching", *, resume: bool = False
    ) -> None:
        try:
            from torch.utils.tensorboard import SummaryWriter
        except ImportError as exc:
            raise ImportError(
                "--tensorboard needs the tensorboard package: pip install 'tips_gym[tensorboard]'"
            ) from exc
        if not isinstance(name, str) or not name or Path(name).name != name:
            raise ValueError(f"name must be a folder name without separators, got {name!r}")
        self.log_dir = _writable_folder(Path(log_dir))
        self.name, self.resume = name, resume
        #: The run's subfolder of ``log_dir``; ``None`` until the first episode writes.
        self.run_dir: Path | None = None
        self._make_writer = SummaryWriter
        self._writer: Any = None  # made at the first episode: a failed command writes nothing

    def on_episode(self, wrapper: Any, row: dict[str, Any]) -> None:
        """Add the row's scalars at step ``episode + 1``."""
        if self._writer is None:
            latest = latest_run_number(self.log_dir, self.name)
            number = latest if self.resume and latest else latest + 1
            self.run_dir = self.log_dir / f"{self.name}_{number}"
            self._writer = self._make_writer(log_dir=str(self.run_dir))
        step = int(row["episode"]) + 1
        for column in self.COLUMNS:
            value = row.get(column)
            if isinstance(value, int | float) and math.isfinite(value):
                self._writer.add_scalar(f"teaching/{column}", float(value), step)
        self._writer.flush()

    def close(self) -> None:
        """Flush and close the writer (if an episode opened it)."""
        if self._writer is not None:
            self._writer.close()
            self._writer = None


def _writable_folder(folder: Path) -> Path:
    """``folder`` when it is (or can be made) a folder this process may write; nothing made.

    Raises:
        ValueError: A file stands at ``folder`` or above it, or the nearest existing folder
            above it cannot be written.

    """
    existing = folder
    while not existing.exists() and existing != existing.parent:
        existing = existing.parent
    if not existing.is_dir():
        raise ValueError(
            f"--tensorboard {folder}: {existing} is a file, not a folder; choose a folder "
            "to write the TensorBoard logs into"
        )
    if not os.access(existing, os.W_OK | os.X_OK):
        raise ValueError(
            f"--tensorboard {folder}: {existing} cannot be written (permission denied); "
            "choose a folder you can write"
        )
    return folder


def latest_run_number(log_dir: str | os.PathLike[str], name: str) -> int:
    """The highest ``n`` of the ``<name>_<n>`` folders in ``log_dir`` (0: none)."""
    folder = Path(log_dir)
    if not folder.is_dir():
        return 0
    prefix = name + "_"
    numbers = [
        int(path.name[len(prefix) :])
        for path in folder.iterdir()
        if path.is_dir() and path.name.startswith(prefix) and path.name[len(prefix) :].isdigit()
    ]
    return max(numbers, default=0)
