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
VERSION = 1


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
            header = {"format": FORMAT, "version": VERSION, "names": self.names}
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
        self.write(self.close_episode(episode, steps))

    def close_episode(self, episode: int, steps: int) -> list[str]:
        """The episode's lines and its end marker, to :meth:`write` (the next may start)."""
        lines, self._pending = self._pending, []
        lines.append(json.dumps({"episode": episode, "end": steps}))
        return lines

    def write(self, lines: list[str]) -> None:
        """Append lines that :meth:`close_episode` gave to the file."""
        self._write(lines)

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


def read_log(
    path: str | os.PathLike[str],
    names: Sequence[str] | None = None,
    steps: Sequence[int] | None = None,
) -> dict[str, Any]:
    """Parse and check a feedback log: its names and, per episode, ``{step: (h, control)}``.

    Every line is checked: the header's format, version and names; on the other lines
    the keys, an ``episode`` that has not ended yet, a ``step`` that is new and lies
    before the episode's end, ``h`` with one entry in ``{-1, 0, 1}`` per name, a known
    ``control``; episodes end in order 0, 1, 2, ... Lines after the last end marker
    belong to an episode a crash interrupted (its lines reach the disk only with its
    end): they are returned in ``"unfinished"`` (line numbers) and not replayed.

    Args:
        path: The log file.
        names: When given, the header's names must be these (the run's coordinates).
        steps: When given, the log must end exactly these episodes, each after its
            number of steps (the run's ``metrics.csv``).

    Returns:
        ``{"names", "episodes", "ended", "unfinished"}``: ``ended`` maps every finished
        episode to its steps.

    Raises:
        ValueError: Naming the file and the line, and what is wrong with it.

    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"no feedback log at {path}")
    text = path.read_text()
    lines = text.splitlines()
    header = _read_header(path, lines)
    if names is not None and header["names"] != list(names):
        raise ValueError(
            f"{path}, line 1: the log's coordinates are {header['names']}, the run's are "
            f"{list(names)}"
        )
    parser = _LogParser(path, len(header["names"]))
    for number, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        torn = number == len(lines) and not text.endswith("\n")
        parser.line(number, line, torn=torn)
    log = parser.result(header["names"])
    if steps is not None:
        _check_steps(path, log, list(steps), parser.end_lines)
    return log


def _check_steps(
    path: Path, log: dict[str, Any], steps: list[int], end_lines: dict[int, int]
) -> None:
    ended = log["ended"]
    if len(ended) != len(steps):
        raise ValueError(
            f"{path} ends {len(ended)} episodes (line {end_lines.get(len(ended) - 1, 1)}), "
            f"the run's metrics.csv has {len(steps)}"
        )
    for episode, want in enumerate(steps):
        if ended[episode] != want:
            raise ValueError(
                f"{path}, line {end_lines[episode]}: episode {episode} ends after "
                f"{ended[episode]} steps, its row in metrics.csv says {want}"
            )


class _LogParser:
    """The checks of :func:`read_log`, one line at a time."""

    def __init__(self, path: Path, k: int) -> None:
        self.path, self.k = path, k
        self.episodes: dict[int, dict[int, tuple[np.ndarray, str]]] = {}
        self.ended: dict[int, int] = {}
        self.end_lines: dict[int, int] = {}
        self.unfinished: list[int] = []
        self._open = 0  # the episode whose lines may come now
        self._last_step = -1
        self._last_line = 0

    def line(self, number: int, line: str, *, torn: bool) -> None:
        try:
            entry = json.loads(line)
        except json.JSONDecodeError as exc:
            if torn:  # the last line, cut by a crash while it was appended
                self.unfinished.append(number)
                return
            raise self._error(number, f"is not JSON ({exc.msg})") from exc
        if not isinstance(entry, dict):
            raise self._error(number, f"is not a JSON object: {line[:60]!r}")
        episode = entry.get("episode")
        if type(episode) is not int or episode < 0:
            raise self._error(number, f"needs an integer 'episode' >= 0, got {episode!r}")
        if episode != self._open:
            raise self._error(
                number,
                f"belongs to episode {episode}, but episode {self._open} is the next to "
                "end (episodes are logged in order, each ends once)",
            )
        if "end" in entry:
            self._end(number, entry, episode)
        else:
            self._step(number, entry, episode)

    def _end(self, number: int, entry: dict[str, Any], episode: int) -> None:
        if set(entry) != {"episode", "end"}:
            raise self._error(number, f"has unknown keys {sorted(set(entry) - {'episode', 'end'})}")
        end = entry["end"]
        if type(end) is not int or end < 1:
            raise self._error(number, f"ends episode {episode} after {end!r} steps (an int >= 1)")
        if end <= self._last_step:
            raise ValueError(
                f"{self.path}, line {self._last_line}: step {self._last_step} lies beyond the end "
                f"of episode {episode} after {end} steps (line {number})"
            )
        self.ended[episode] = end
        self.end_lines[episode] = number
        self.unfinished = []
        self._open, self._last_step = episode + 1, -1

    def _step(self, number: int, entry: dict[str, Any], episode: int) -> None:
        unknown = set(entry) - {"episode", "step", "h", "control"}
        if unknown:
            raise self._error(number, f"has unknown keys {sorted(unknown)}")
        step = entry.get("step")
        if type(step) is not int or step <= self._last_step:
            raise self._error(
                number,
                f"needs an integer 'step' after the episode's previous one ({self._last_step}), "
                f"got {step!r}",
            )
        try:
            h = _feedback(entry.get("h"), self.k)
            control = Control(entry.get("control", Control.NONE.value)).value
        except ValueError as exc:
            raise self._error(number, str(exc)) from exc
        self.episodes.setdefault(episode, {})[step] = (h, control)
        self.unfinished.append(number)
        self._last_step, self._last_line = step, number

    def result(self, names: list[str]) -> dict[str, Any]:
        for episode in list(self.episodes):
            if episode not in self.ended:
                del self.episodes[episode]  # interrupted: its lines are not replayed
        return {
            "names": names,
            "episodes": self.episodes,
            "ended": self.ended,
            "unfinished": list(self.unfinished),
        }

    def _error(self, number: int, what: str) -> ValueError:
        return ValueError(f"{self.path}, line {number} {what}")


def _feedback(raw: Any, k: int) -> np.ndarray:
    valid = isinstance(raw, list) and len(raw) == k
    if not valid or not all(type(v) is int and v in (-1, 0, 1) for v in raw):
        raise ValueError(f"h must be a list of {k} integers in {{-1, 0, 1}}, got {raw!r}")
    return np.asarray(raw, dtype=np.int8)


def _read_header(path: Path, lines: list[str]) -> dict[str, Any]:
    try:
        header = json.loads(lines[0])
    except (IndexError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}, line 1: not a tips_gym feedback log (no header line)") from exc
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        raise ValueError(f"{path}, line 1: not a tips_gym feedback log (header {lines[0][:80]!r})")
    unknown = sorted(set(header) - {"format", "version", "names"})
    if unknown:
        raise ValueError(f"{path}, line 1: the header has unknown keys {unknown}")
    version = header.get("version")
    if type(version) is not int or version != VERSION:
        raise ValueError(
            f"{path}, line 1: feedback log format version {version!r}; this tips_gym reads "
            f"version {VERSION}"
        )
    names = header.get("names")
    if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
        raise ValueError(
            f"{path}, line 1: 'names' must be a list of coordinate names, got {names!r}"
        )
    if len(set(names)) != len(names):
        raise ValueError(f"{path}, line 1: the names {names} repeat one")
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
