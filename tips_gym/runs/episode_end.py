"""An episode's end in a teaching run: its row and files, written beside the next episode.

A teaching run writes, after every episode, its metrics row, its feedback-log lines,
its recorded trajectory and the checkpoint. The row and the checkpoint wait for the
learning still running beside the env (the FDM update after the episode), so writing
them at once would hold the next episode. :class:`EpisodeEnd` instead takes, at the
episode's end, what the next reset changes (the source's state, the recorded
trajectory); the next episode resets (and the window counts down) while the update
runs; just before its first step :meth:`EpisodeEnd.finish` takes the rest (the row
and a copy of the wrapper's state: nothing has changed them since the episode ended)
and hands the files to a writer thread, which writes them in today's order while the
episode runs. The files are the same, byte for byte in everything but the wall time.
"""

from __future__ import annotations

import contextlib
import copy
import signal
import threading
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import torch

from tips_gym.core.atomic import write_json
from tips_gym.core.checkpoint import save_checkpoint
from tips_gym.core.worker import Lane
from tips_gym.data.demonstrations import FOLDER as DEMONSTRATIONS
from tips_gym.data.demonstrations import write_episode
from tips_gym.runs.folder import (
    CHECKPOINT,
    MODEL,
    MetricsFile,
    checkpoint_payload,
    model_payload,
    source_state,
)

__all__ = ["EpisodeEnd", "frozen", "interrupts_deferred", "writer"]


@contextlib.contextmanager
def interrupts_deferred() -> Iterator[None]:
    """Hold back Ctrl-C (SIGINT) until the block is done; raise it afterwards."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    received: list[int] = []
    previous = signal.signal(signal.SIGINT, lambda number, frame: received.append(number))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if received:
        raise KeyboardInterrupt


def writer(wrapper: Any) -> Lane:
    """The lane an episode's files are written on: overlapping when the wrapper's learning does."""
    return Lane("writer", overlap=bool(getattr(wrapper, "overlap", True)), threads=None)


def frozen(state: Any) -> Any:
    """A copy of a checkpoint's state that later training cannot change (tensors cloned)."""
    if isinstance(state, torch.Tensor):
        return state.detach().clone()
    if isinstance(state, dict):
        return {key: frozen(value) for key, value in state.items()}
    if isinstance(state, list | tuple):
        return type(state)(frozen(value) for value in state)
    if isinstance(state, np.ndarray):
        return state.copy()
    return copy.deepcopy(state)


class EpisodeEnd:
    """One finished episode of a run, until its row and files are handed to the writer.

    Args:
        run: The run folder.
        wrapper: The teaching wrapper (the episode has just ended in it).
        config: The run's configuration.
        episode: The episode's number.
        seconds: The episode's wall time.
        recorder: The run's trajectory recorder, or ``None``.
        row: Completes the row (``row -> row``: normalised return, evaluation columns).
        report: Called with the finished row (the episode line, callbacks); its result
            is :meth:`finish`'s.

    """

    def __init__(
        self,
        run: Path,
        wrapper: Any,
        config: dict[str, Any],
        episode: int,
        seconds: float,
        recorder: Any,
        row: Callable[[dict[str, Any]], dict[str, Any]],
        report: Callable[[dict[str, Any]], bool],
    ) -> None:
        self.run, self.wrapper, self.config, self.episode = run, wrapper, config, episode
        self.seconds = seconds
        self._feedback_state = frozen(source_state(wrapper))
        self._trajectory = recorder.episode() if recorder is not None and recorder.steps else None
        self._row, self._report = row, report
        self._result: bool | None = None

    def finish(self, metrics: MetricsFile, log: Any, lane: Lane, written: Any) -> bool:
        """Take the row and the state, hand the files to ``lane``, report; once.

        Ctrl-C waits until the files are handed over (inline: written).
        ``written(run, episode)`` is the context the files are written in. Returns the
        report's answer (``False``: stop the run).
        """
        if self._result is not None:
            return self._result
        with interrupts_deferred():
            wrapper = self.wrapper
            row = self._row({**wrapper.last_episode, "seconds": self.seconds})
            payload = frozen(checkpoint_payload(wrapper, self.config, self._feedback_state))
            model = model_payload(wrapper)
            self._result = False  # from here on, a failure writes nothing more
            lane.join()  # the previous episode's files: an error in them is raised here
            lines = log.close_episode(self.episode, row["steps"], wrapper.late_feedback)
            lane.submit(self._write, metrics, row, log, lines, payload, model, written)
        self._result = bool(self._report(row))
        return self._result

    def _write(
        self, metrics: MetricsFile, row: dict[str, Any], log: Any, lines: list[str],
        payload: dict[str, Any], model: dict[str, Any] | None, written: Any,
    ) -> None:  # fmt: skip
        """The episode's files, in order: row, log lines, trajectory, model report, checkpoint."""
        with written(self.run, self.episode):
            metrics.append(row)  # a finished episode is written whole
            log.write(lines)
            if self._trajectory is not None:
                write_episode(self.run / DEMONSTRATIONS, self.episode, self._trajectory)
            if model is not None:
                write_json(self.run / MODEL, model)
            save_checkpoint(self.run / CHECKPOINT, payload)
