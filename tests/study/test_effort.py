"""The teacher's effort: feedback signals and key presses counted from a run's log."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tips_gym.feedback.replay import FeedbackLog
from tips_gym.study import effort


def write_log(run: Path, episodes: list[list[list[int]]]) -> None:
    log = FeedbackLog(run / "feedback.jsonl", ["x", "y"])
    for episode, steps in enumerate(episodes):
        for step, h in enumerate(steps):
            log.record(episode, step, {"feedback": np.asarray(h)})
        log.end_episode(episode, len(steps))


def test_a_held_key_is_one_press_and_turning_round_is_another(tmp_path: Path) -> None:
    write_log(
        tmp_path,
        [
            # x held 3 steps (1 press), released, pressed again (1), turned round (1);
            # y pressed with x at step 1 (1 press)
            [[1, 0], [1, 1], [1, 0], [0, 0], [1, 0], [-1, 0]],
            [[0, 0], [0, 0]],
        ],
    )
    rows = effort.episode_effort(tmp_path)
    assert rows == [
        {"feedback_signals": 5, "key_presses": 4},
        {"feedback_signals": 0, "key_presses": 0},
    ]


def test_presses_do_not_carry_over_an_episode_end(tmp_path: Path) -> None:
    write_log(tmp_path, [[[1, 0]], [[1, 0]]])
    assert [r["key_presses"] for r in effort.episode_effort(tmp_path)] == [1, 1]


def test_until_sums_the_effort_up_to_the_first_episode_at_the_threshold() -> None:
    rows = [{"feedback_signals": 10, "key_presses": 3}] * 4
    reached = effort.until(rows, [0.1, None, 0.85, 0.9], threshold=0.8)
    assert reached == {"episodes": 3, "feedback_signals": 30, "key_presses": 9}
    never = effort.until(rows, [0.1, 0.2, 0.3, 0.79], threshold=0.8)
    assert never == {"episodes": None, "feedback_signals": None, "key_presses": None}


def test_a_run_without_a_log_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="no feedback log"):
        effort.episode_effort(tmp_path)
