"""Mutated feedback logs and metrics files: refused with a line number, or read exactly.

A property-based test (hypothesis) breaks a valid file in many ways (lines deleted,
repeated, swapped, cut, fields replaced by other values, text inserted). Every mutation
must either be refused with a ``ValueError`` that names the file's line, or be read so
that replaying it gives back exactly what the file says: the log replayed through
:class:`ReplayFeedback` and recorded again by :class:`FeedbackLog` is the same log, and
the accepted metrics rows are the file's rows, none dropped or changed.
"""

from __future__ import annotations

import csv
import io
import json
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tips_gym.core.protocol import Control
from tips_gym.feedback import FeedbackLog, ReplayFeedback, read_log
from tips_gym.runs.folder import METRICS, read_metrics

NAMES = ["x", "y"]
STEPS = [6, 4]
#: (episode, step, h, control) of the base log
LINES = [(0, 1, [1, 0], "none"), (0, 3, [0, -1], "pause"), (0, 5, [1, 1], "end_episode"),
         (1, 0, [-1, 0], "none"), (1, 3, [0, 0], "quit")]  # fmt: skip
LINE_NUMBER = re.compile(r", line \d+")

VALUES = st.one_of(
    st.integers(-3, 8), st.sampled_from([None, True, "1", 1.5, [], [1], [1, 0, 0], "quit", "nope"])
)
FIELDS = ["format", "version", "names", "episode", "step", "h", "control", "end"]


def base_log(path: Path) -> Path:
    log = FeedbackLog(path, NAMES)
    for episode, steps in enumerate(STEPS):
        for e, step, h, control in LINES:
            if e == episode:
                log.record(episode, step, {"feedback": np.array(h, np.int8), "control": control})
        log.end_episode(episode, steps)
    return path


@st.composite
def mutations(draw: Any, lines: list[str]) -> str:
    lines = list(lines)
    i = draw(st.integers(0, len(lines) - 1))
    kind = draw(st.sampled_from(["delete", "repeat", "swap", "cut", "field", "insert", "blank"]))
    if kind == "delete":
        del lines[i]
    elif kind == "repeat":
        lines.insert(i, lines[i])
    elif kind == "swap" and i + 1 < len(lines):
        lines[i], lines[i + 1] = lines[i + 1], lines[i]
    elif kind == "cut":
        text = "\n".join(lines) + "\n"
        return text[: draw(st.integers(0, len(text) - 1))]
    elif kind == "field":
        entry = json.loads(lines[i])
        entry[draw(st.sampled_from(FIELDS))] = draw(VALUES)
        lines[i] = json.dumps(entry)
    elif kind == "insert":
        lines.insert(i, draw(st.sampled_from(["{", "[]", "garbage", '{"episode": 0}', "0"])))
    elif kind == "blank":
        lines.insert(i, "")
    return "\n".join(lines) + "\n"


def recorded(parsed: dict[str, Any], mutated: Path, path: Path) -> list[dict[str, Any]]:
    """The log that replaying ``mutated`` with ReplayFeedback records again into ``path``."""
    source, log = ReplayFeedback(mutated), FeedbackLog(path, parsed["names"])
    for episode, steps in sorted(parsed["ended"].items()):
        source.reset(None, {})
        for step in range(steps):
            h = source(None, None, {})
            log.record(episode, step, {"feedback": h, "control": source.control().value})
        log.end_episode(episode, steps)
    return [json.loads(line) for line in path.read_text().splitlines()]


def meant(text: str) -> list[dict[str, Any]]:
    """What a log's text says: its lines without blanks, lines that say nothing, an
    unfinished episode's lines, and ``"control": "none"`` (the default)."""
    entries = [json.loads(line) for line in text.splitlines() if line.strip()]
    last_end = max((i for i, e in enumerate(entries) if "end" in e), default=0)
    out = []
    for index, entry in enumerate(entries):
        if index > last_end:
            break
        if entry.get("control") == Control.NONE.value:
            del entry["control"]
        if "h" in entry and not any(entry["h"]) and "control" not in entry:
            continue
        out.append(entry)
    return out


@settings(
    max_examples=120, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(data=st.data())
def test_a_mutated_log_is_refused_with_its_line_or_replays_exactly(
    data: st.DataObject, tmp_path: Path
) -> None:
    base = tmp_path / "base.jsonl"
    base.unlink(missing_ok=True)
    lines = base_log(base).read_text().splitlines()
    text = data.draw(mutations(lines))
    path = tmp_path / "mutated.jsonl"
    path.write_text(text)
    try:
        parsed = read_log(path, NAMES, STEPS)
    except ValueError as exc:
        assert LINE_NUMBER.search(str(exc)) or "ends" in str(exc), exc
        assert str(path) in str(exc)
        return
    again = tmp_path / "again.jsonl"
    again.unlink(missing_ok=True)
    assert recorded(parsed, path, again) == meant(text)


def base_metrics() -> str:
    out = io.StringIO()
    writer = csv.DictWriter(out, METRICS)
    writer.writeheader()
    for episode in range(3):
        writer.writerow({**dict.fromkeys(METRICS, ""), "episode": episode, "return": 20 + episode,
                         "normalised_return": 0.04, "steps": 20 + episode, "feedback_steps": 3,
                         "feedback_rate": 0.15, "policy_loss": 0.5, "demonstrations": 3 * episode,
                         "skipped_nonfinite": 0, "seconds": 0.1})  # fmt: skip
    return out.getvalue()


@st.composite
def metrics_mutations(draw: Any) -> str:
    lines = base_metrics().splitlines(keepends=True)
    i = draw(st.integers(0, len(lines) - 1))
    kind = draw(st.sampled_from(["delete", "repeat", "swap", "cut", "field"]))
    if kind == "delete":
        del lines[i]
    elif kind == "repeat":
        lines.insert(i, lines[i])
    elif kind == "swap" and i + 1 < len(lines):
        lines[i], lines[i + 1] = lines[i + 1], lines[i]
    elif kind == "cut":
        text = "".join(lines)
        return text[: draw(st.integers(0, len(text) - 1))]
    elif kind == "field":
        fields = next(csv.reader([lines[i]]))
        j = draw(st.integers(0, len(fields) - 1))
        fields[j] = draw(st.sampled_from(["", "x", "-1", "nan", "inf", "1e9", "2", "0.5", "a,b"]))
        row = io.StringIO()
        csv.writer(row).writerow(fields)
        lines[i] = row.getvalue()
    return "".join(lines)


@settings(
    max_examples=120, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(text=metrics_mutations())
def test_mutated_metrics_are_refused_with_their_line_or_read_exactly(
    text: str, tmp_path: Path
) -> None:
    path = tmp_path / "metrics.csv"
    path.write_bytes(text.encode())
    for torn_last in (False, True):
        try:
            rows, torn = read_metrics(path, torn_last=torn_last)
        except ValueError as exc:
            assert LINE_NUMBER.search(str(exc)), exc
            continue
        body = text.splitlines(keepends=True)[1:]
        if torn is not None:
            assert torn_last and body[-1] == torn and not torn.endswith("\n")
            body = body[:-1]
        assert rows == list(
            csv.DictReader(io.StringIO(text.splitlines(keepends=True)[0] + "".join(body)))
        )
        assert [int(r["episode"]) for r in rows] == list(range(len(rows)))
        assert len(rows) == len(body)  # no line dropped without a word


@pytest.mark.parametrize(
    ("change", "phrase"),
    [
        (
            lambda t: t.replace('"version": 1', '"version": 2'),
            "line 1: feedback log format version 2",
        ),
        (lambda t: t.replace('"version": 1', '"version": "banana"'), "version 'banana'"),
        (lambda t: t.replace('"names": ["x", "y"]', '"names": ["x", "z"]'), "line 1"),
        (lambda t: t.replace('"step": 5,', '"step": 9,'), "line 4: step 9 lies beyond"),
        (lambda t: t.replace('"step": 1,', '"step": -1,'), "line 2"),
        (
            lambda t: t + '{"episode": 5, "step": 0, "h": [1, 0]}\n{"episode": 5, "end": 3}\n',
            "line 9",
        ),
    ],
)
def test_the_audits_log_changes_are_refused_naming_the_line(
    change: Any, phrase: str, tmp_path: Path
) -> None:
    path = base_log(tmp_path / "log.jsonl")
    path.write_text(change(path.read_text()))
    with pytest.raises(ValueError, match=re.escape(phrase)):
        read_log(path, NAMES, STEPS)
