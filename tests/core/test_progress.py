"""Progress bars: animated on a terminal, plain lines in a log."""

from __future__ import annotations

import io
import time

import pytest

from tips_gym.core import progress


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_a_log_gets_one_summary_line_and_no_redraws() -> None:
    log = io.StringIO()
    for _ in progress.bar(range(500), desc="exploring", unit="step", file=log):
        pass
    text = log.getvalue()
    assert "\r" not in text
    lines = text.splitlines()
    assert len(lines) == 1, lines
    assert lines[0].startswith("exploring: 100%") and "500/500" in lines[0]


def test_a_log_gets_a_line_every_interval_with_the_time_left(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(progress, "LOG_INTERVAL", 0.0)
    log = io.StringIO()
    bar = progress.bar(total=4, desc="jobs", unit="job", file=log)
    bar.mininterval = 0.0
    for _ in range(4):
        time.sleep(0.01)
        bar.update(1)
    bar.close()
    lines = log.getvalue().splitlines()
    assert [line.split("|")[-1].split()[0] for line in lines] == ["1/4", "2/4", "3/4", "4/4"]
    assert "[00:00<00:00" in lines[0]  # elapsed<remaining: the estimate of the time left
    assert "\r" not in log.getvalue()


def test_a_bar_that_is_left_open_in_a_log_writes_nothing_at_the_start() -> None:
    log = io.StringIO()
    bar = progress.bar(total=10, desc="teaching", file=log)
    bar.update(3)
    assert log.getvalue() == ""
    bar.close()
    assert "3/10" in log.getvalue()


def test_a_terminal_gets_tqdms_animated_bar() -> None:
    tty = Terminal()
    for _ in progress.bar(range(3), desc="x", file=tty):
        pass
    assert "\r" in tty.getvalue()


def test_a_disabled_bar_writes_nothing() -> None:
    log = io.StringIO()
    for _ in progress.bar(range(3), enabled=False, file=log):
        pass
    assert log.getvalue() == ""
    assert not progress.is_terminal(log) and progress.is_terminal(Terminal())
