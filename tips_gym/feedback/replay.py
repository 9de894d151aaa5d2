"""Feedback logs: record what a source said at every step, and replay it."""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from tips_gym.core import atomic
from tips_gym.core.protocol import Control

__all__ = ["FeedbackLog", "ReplayFeedback", "read_log"]

FORMAT = "tips_gym.feedback_log"


class FeedbackLog:
    """Appends a run's feedback to a JSON-lines file, one episode at a time.

    The first line names the format and the feedback coordinates. Every step with
    non-zero feedback or a control request is one line ``{"episode", "step", "h"}``
    (``"control"`` too when there was one); every finished episode ends with
    ``{"episode", "end": steps}``. An episode reaches the disk when it ends, so a crash
    loses at most the episode in progress.

    Args:
        path: The log file; created with its header when missing.
        names: The feedback coordinates' names.

    """

    def __init__(self, path: str | os.PathLike[str], names: Sequence[str]) -> None:
        self.path = Path(path)
        self.names = list(names)
        self._pending: list[str] = []
        if not self.path.exists() or self.path.stat().st_size == 0:
            header = {"format": FORMAT, "version": 1, "names": self.names}
            self._write([json.dumps(header)])
        else:
            saved = _read_header(self.path, self.path.read_text().splitlines()[:1])["names"]
            if saved != self.names:
                raise ValueError(
                    f"feedback log {self.path} has coordinates {saved}, not {self.names}"
                )

    def record(self, episode: int, step: int, tips: dict[str, Any]) -> None:
        """Note one step's ``info["tips"]`` (kept in memory until the episode ends)."""
        h = tips["feedback"]
        control = tips.get("control", Control.NONE.value)
        if not h.any() and control == Control.NONE.value:
            return
        line: dict[str, Any] = {"episode": episode, "step": step, "h": h.tolist()}
        if control != Control.NONE.value:
            line["control"] = control
        self._pending.append(json.dumps(line))

    def end_episode(self, episode: int, steps: int) -> None:
        """Write the episode's lines and its end marker to disk."""
        self._pending.append(json.dumps({"episode": episode, "end": steps}))
        self._write(self._pending)
        self._pending = []

    def truncate(self, episodes: int) -> None:
        """Keep only the first ``episodes`` finished episodes (used when resuming)."""
        lines = self.path.read_text().splitlines()
        kept = [lines[0]] + [line for line in lines[1:] if _episode_of(line) < episodes]
        atomic.write_text(self.path, "\n".join(kept) + "\n")
        self._pending = []

    def _write(self, lines: list[str]) -> None:
        atomic.append_text(self.path, "".join(line + "\n" for line in lines))


def _episode_of(line: str) -> float:
    """The episode a log line belongs to; a torn or foreign line counts as never finished."""
    try:
        return int(json.loads(line)["episode"])
    except (json.JSONDecodeError, KeyError, TypeError, ValueError):
        return float("inf")


def read_log(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Parse a feedback log into its names and, per episode, ``{step: (h, control)}``.

    Raises:
        ValueError: Naming the file and line, when it is not a tips_gym feedback log or a
            line is malformed.

    """
    path = Path(path)
    lines = path.read_text().splitlines()
    header = _read_header(path, lines)
    episodes: dict[int, dict[int, tuple[np.ndarray, str]]] = {}
    ended: dict[int, int] = {}
    k = len(header["names"])
    for number, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        try:
            entry = json.loads(line)
            episode = int(entry["episode"])
            if "end" in entry:
                ended[episode] = int(entry["end"])
                continue
            h = _feedback(entry["h"], k)
            control = Control(entry.get("control", Control.NONE.value)).value
            episodes.setdefault(episode, {})[int(entry["step"])] = (h, control)
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"{path}, line {number} is malformed: {exc}") from exc
    return {"names": header["names"], "episodes": episodes, "ended": ended}


def _feedback(raw: Any, k: int) -> np.ndarray:
    valid = isinstance(raw, list) and len(raw) == k
    if not valid or not all(type(v) is int and v in (-1, 0, 1) for v in raw):
        raise ValueError(f"h must be a list of {k} integers in {{-1, 0, 1}}, got {raw!r}")
    return np.asarray(raw, dtype=np.int8)


def _read_header(path: Path, lines: list[str]) -> dict[str, Any]:
    try:
        header = json.loads(lines[0])
    except (IndexError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path} is not a tips_gym feedback log (no header line)") from exc
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        raise ValueError(f"{path} is not a tips_gym feedback log (header {lines[0][:80]!r})")
    return header


class ReplayFeedback:
    """Gives, step by step, the feedback recorded in a log.

    Episodes are replayed in order from ``first_episode``; each ``reset`` starts the
    next. Steps the log does not mention get no feedback. Recorded control requests
    (an episode ended by a key) are replayed through :meth:`control`.

    Args:
        path: A log written by :class:`FeedbackLog`.
        first_episode: The episode the first ``reset`` replays.

    """

    def __init__(self, path: str | os.PathLike[str], first_episode: int = 0) -> None:
        log = read_log(path)
        self.names: list[str] = log["names"]
        self._episodes: dict[int, dict[int, tuple[np.ndarray, str]]] = log["episodes"]
        self._zero = np.zeros(len(self.names), dtype=np.int8)
        self._episode = first_episode - 1
        self._step = 0
        self._control = Control.NONE

    def reset(self, obs: Any, info: dict[str, Any]) -> None:
        """Move to the next recorded episode."""
        self._episode += 1
        self._step = 0

    def __call__(self, obs: Any, action: Any, info: dict[str, Any]) -> np.ndarray:
        """The recorded feedback of this step."""
        entry = self._episodes.get(self._episode, {}).get(self._step)
        self._step += 1
        if entry is None:
            self._control = Control.NONE
            return self._zero
        self._control = Control(entry[1])
        return entry[0]

    def control(self) -> Control:
        """The control request recorded at the step just replayed."""
        return self._control

    def close(self) -> None:
        """Nothing to release."""
