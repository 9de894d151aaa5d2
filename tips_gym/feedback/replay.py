"""Feedback logs: record what a source said at every step, and replay it."""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from tips_gym.core import atomic
from tips_gym.core.credit import ReactionTime, declared
from tips_gym.core.protocol import Control

__all__ = ["FeedbackLog", "ReplayFeedback", "read_log"]

FORMAT = "tips_gym.feedback_log"
VERSION = 1


class FeedbackLog:
    """Appends a run's feedback to a JSON-lines file, one episode at a time.

    The first line names the format and the feedback coordinates, and, for a source
    that declares one, its reaction time and the seconds a step lasted
    (``"reaction_time"``, ``"step_seconds"``: what credit assignment used, see
    :mod:`tips_gym.core.credit`). Every step with non-zero feedback or a control request
    is one line ``{"episode", "step", "h"}`` (``"control"`` too when there was one, and
    ``"seconds"`` at a step where the source's pace changed); every finished episode
    ends with ``{"episode", "end": steps}`` (and ``"late"``: the signals the source gave
    after the episode's last step). An episode reaches the disk when it ends, so a
    crash loses at most the episode in progress.

    Args:
        path: The log file; created with its header when missing.
        names: The feedback coordinates' names.
        source: The feedback source, whose ``reaction_time`` and ``step_seconds`` are
            recorded (default none: a source that answers at once).

    """

    def __init__(
        self, path: str | os.PathLike[str], names: Sequence[str], source: Any = None
    ) -> None:
        self.path = Path(path)
        self.names = list(names)
        self._pending: list[str] = []
        reaction = declared(source)
        self._source = None if reaction.none else source
        self._seconds = None if self._source is None else _seconds_of(source)
        if not self.path.exists() or self.path.stat().st_size == 0:
            header: dict[str, Any] = {"format": FORMAT, "version": VERSION, "names": self.names}
            if self._source is not None:
                header["reaction_time"] = reaction.to_dict()
                header["step_seconds"] = self._seconds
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
        seconds = None
        if self._source is not None:
            now = _seconds_of(self._source)
            if now != self._seconds:
                seconds = self._seconds = now
        if not h.any() and control == Control.NONE.value and seconds is None:
            return
        line: dict[str, Any] = {"episode": episode, "step": step, "h": h.tolist()}
        if control != Control.NONE.value:
            line["control"] = control
        if seconds is not None:
            line["seconds"] = seconds
        self._pending.append(json.dumps(line))

    def end_episode(
        self, episode: int, steps: int, late: Sequence[np.ndarray] | None = None
    ) -> None:
        """Write the episode's lines and its end marker to disk."""
        self.write(self.close_episode(episode, steps, late))

    def close_episode(
        self, episode: int, steps: int, late: Sequence[np.ndarray] | None = None
    ) -> list[str]:
        """The episode's lines and its end marker, to :meth:`write` (the next may start).

        ``late``: the signals the source gave after the episode's last step
        (the wrapper's ``late_feedback``).
        """
        lines, self._pending = self._pending, []
        end: dict[str, Any] = {"episode": episode, "end": steps}
        if late:
            end["late"] = [np.asarray(h).tolist() for h in late]
        lines.append(json.dumps(end))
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


def _seconds_of(source: Any) -> float | None:
    value = getattr(source, "step_seconds", None)
    return None if value is None else float(value)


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
        ``{"names", "episodes", "ended", "unfinished", "reaction_time", "step_seconds",
        "seconds", "late"}``: ``ended`` maps every finished episode to its steps;
        ``reaction_time`` (a :class:`~tips_gym.core.credit.ReactionTime`, ``None``
        without one) and ``step_seconds`` come from the header; ``seconds`` maps an
        episode to ``{step: seconds}`` where the pace changed, ``late`` an episode to its
        signals after its end.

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
    try:
        reaction = header.get("reaction_time")
        log["reaction_time"] = None if reaction is None else ReactionTime.from_dict(reaction)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{path}, line 1: {exc}") from exc
    log["step_seconds"] = header.get("step_seconds")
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
        self.seconds: dict[int, dict[int, float]] = {}
        self.late: dict[int, list[np.ndarray]] = {}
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
        unknown = set(entry) - {"episode", "end", "late"}
        if unknown:
            raise self._error(number, f"has unknown keys {sorted(unknown)}")
        late = entry.get("late", [])
        try:
            if not isinstance(late, list):
                raise ValueError(f"'late' must be a list of feedback, got {late!r}")
            self.late[episode] = [_feedback(h, self.k) for h in late]
        except ValueError as exc:
            raise self._error(number, str(exc)) from exc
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
        unknown = set(entry) - {"episode", "step", "h", "control", "seconds"}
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
        if "seconds" in entry:
            seconds = entry["seconds"]
            if not (isinstance(seconds, int | float) and not isinstance(seconds, bool)) or not (
                seconds > 0
            ):
                raise self._error(number, f"needs 'seconds' > 0, got {seconds!r}")
            self.seconds.setdefault(episode, {})[step] = float(seconds)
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
            "seconds": {e: v for e, v in self.seconds.items() if e in self.ended},
            "late": {e: v for e, v in self.late.items() if e in self.ended},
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
    unknown = sorted(set(header) - {"format", "version", "names", "reaction_time", "step_seconds"})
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
    (an episode ended by a key) are replayed through :meth:`control`. The recorded
    reaction time, pace and late signals are declared again (``reaction_time``,
    ``step_seconds``, :meth:`late_feedback`), so credit assignment repeats too.

    Args:
        path: A log written by :class:`FeedbackLog`.
        first_episode: The episode the first ``reset`` replays.

    """

    def __init__(self, path: str | os.PathLike[str], first_episode: int = 0) -> None:
        log = read_log(path)
        self.names: list[str] = log["names"]
        self._episodes: dict[int, dict[int, tuple[np.ndarray, str]]] = log["episodes"]
        self.reaction_time: ReactionTime | None = log["reaction_time"]
        self.step_seconds: float | None = log["step_seconds"]
        self._seconds: dict[int, dict[int, float]] = log["seconds"]
        self._late: dict[int, list[np.ndarray]] = log["late"]
        for episode in sorted(e for e in self._seconds if e < first_episode):
            self.step_seconds = self._seconds[episode][max(self._seconds[episode])]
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
        seconds = self._seconds.get(self._episode, {}).get(self._step)
        if seconds is not None:
            self.step_seconds = seconds
        self._step += 1
        if entry is None:
            self._control = Control.NONE
            return self._zero
        self._control = Control(entry[1])
        return entry[0]

    def control(self) -> Control:
        """The control request recorded at the step just replayed."""
        return self._control

    def late_feedback(self) -> list[np.ndarray]:
        """The signals recorded after the episode's end."""
        return [h.copy() for h in self._late.get(self._episode, [])]

    def close(self) -> None:
        """Nothing to release."""
