from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from tips_gym import FeedbackSpace, TIPSWrapper
from tips_gym.feedback import Control, FeedbackLog, ReplayFeedback, read_log

NAMES = ["x_velocity", "y_velocity"]


def tips(h: list[int], control: str = "none") -> dict[str, Any]:
    return {"feedback": np.asarray(h, dtype=np.int8), "control": control}


def lines(path: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def write_episode(log: FeedbackLog, episode: int, steps: dict[int, list[int]], n: int) -> None:
    for step in range(n):
        log.record(episode, step, tips(steps.get(step, [0, 0])))
    log.end_episode(episode, n)


def test_log_writes_header_feedback_steps_and_end_markers(tmp_path: Path) -> None:
    path = tmp_path / "feedback.jsonl"
    log = FeedbackLog(path, NAMES)
    log.record(0, 0, tips([0, 0]))
    log.record(0, 1, tips([1, 0]))
    log.record(0, 2, tips([0, 0]))
    log.record(0, 3, tips([0, -1]))
    log.record(0, 4, tips([0, 0], control="end_episode"))
    log.end_episode(0, 5)
    log.record(1, 0, tips([0, 0]))
    log.end_episode(1, 1)

    assert lines(path) == [
        {"format": "tips_gym.feedback_log", "version": 1, "names": NAMES},
        {"episode": 0, "step": 1, "h": [1, 0]},
        {"episode": 0, "step": 3, "h": [0, -1]},
        {"episode": 0, "step": 4, "h": [0, 0], "control": "end_episode"},
        {"episode": 0, "end": 5},
        {"episode": 1, "end": 1},
    ]
    parsed = read_log(path)
    assert parsed["names"] == NAMES
    assert parsed["ended"] == {0: 5, 1: 1}
    assert sorted(parsed["episodes"][0]) == [1, 3, 4]
    h, control = parsed["episodes"][0][3]
    assert h.tolist() == [0, -1] and control == "none"
    assert parsed["episodes"][0][4][1] == "end_episode"
    assert 1 not in parsed["episodes"]


def test_nothing_reaches_the_file_before_the_episode_ends(tmp_path: Path) -> None:
    path = tmp_path / "feedback.jsonl"
    log = FeedbackLog(path, NAMES)
    header = path.read_text()
    assert header.count("\n") == 1
    for step in range(20):
        log.record(0, step, tips([1, -1]))
    assert path.read_text() == header  # a crash now loses only this episode
    log.end_episode(0, 20)
    assert len(lines(path)) == 1 + 20 + 1


def test_reopening_a_log_appends_without_a_second_header(tmp_path: Path) -> None:
    path = tmp_path / "feedback.jsonl"
    write_episode(FeedbackLog(path, NAMES), 0, {2: [1, 1]}, 3)
    write_episode(FeedbackLog(path, NAMES), 1, {0: [-1, 0]}, 2)
    content = lines(path)
    assert sum("format" in line for line in content) == 1
    assert read_log(path)["ended"] == {0: 3, 1: 2}


def test_reopening_with_other_coordinates_raises(tmp_path: Path) -> None:
    path = tmp_path / "feedback.jsonl"
    write_episode(FeedbackLog(path, NAMES), 0, {}, 1)
    before = path.read_text()
    with pytest.raises(ValueError, match="coordinates") as exc:
        FeedbackLog(path, ["pole_tip_velocity"])
    assert str(path) in str(exc.value)
    assert path.read_text() == before


def test_truncate_keeps_the_first_episodes(tmp_path: Path) -> None:
    path = tmp_path / "feedback.jsonl"
    log = FeedbackLog(path, NAMES)
    for episode in range(4):
        write_episode(log, episode, {0: [1, 0], 2: [0, 1]}, 3)
    log.record(4, 0, tips([1, 1]))  # pending when a run is resumed: dropped too
    log.truncate(2)
    parsed = read_log(path)
    assert parsed["ended"] == {0: 3, 1: 3}
    assert sorted(parsed["episodes"]) == [0, 1]
    assert lines(path)[0]["names"] == NAMES
    log.end_episode(2, 7)
    assert read_log(path)["ended"] == {0: 3, 1: 3, 2: 7}
    assert 4 not in read_log(path)["episodes"]


def test_truncate_to_zero_keeps_only_the_header(tmp_path: Path) -> None:
    path = tmp_path / "feedback.jsonl"
    log = FeedbackLog(path, NAMES)
    write_episode(log, 0, {0: [1, 0]}, 2)
    log.truncate(0)
    assert lines(path) == [{"format": "tips_gym.feedback_log", "version": 1, "names": NAMES}]


# ----------------------------------------------------------------------------- replay


@pytest.fixture
def recorded(tmp_path: Path) -> Path:
    path = tmp_path / "feedback.jsonl"
    log = FeedbackLog(path, NAMES)
    write_episode(log, 0, {1: [1, 0], 3: [0, -1]}, 5)
    log.record(1, 0, tips([-1, -1]))
    log.record(1, 2, tips([0, 0], control="end_episode"))
    log.end_episode(1, 3)
    write_episode(log, 2, {0: [0, 1]}, 2)
    return path


def replay_episode(source: ReplayFeedback, steps: int) -> list[tuple[list[int], Control]]:
    source.reset(None, {})
    out = []
    for _ in range(steps):
        h = source(None, 0, {})
        out.append((np.asarray(h).tolist(), source.control()))
    return out


def test_replay_gives_recorded_feedback_at_its_steps_and_zero_elsewhere(recorded: Path) -> None:
    source = ReplayFeedback(recorded)
    assert source.names == NAMES
    none = Control.NONE
    assert replay_episode(source, 6) == [
        ([0, 0], none),
        ([1, 0], none),
        ([0, 0], none),
        ([0, -1], none),
        ([0, 0], none),
        ([0, 0], none),  # beyond the recorded episode: silence
    ]
    assert replay_episode(source, 3) == [
        ([-1, -1], none),
        ([0, 0], none),
        ([0, 0], Control.END_EPISODE),
    ]
    assert replay_episode(source, 2) == [([0, 1], none), ([0, 0], none)]
    assert replay_episode(source, 2) == [([0, 0], none), ([0, 0], none)]  # past the log


def test_replay_can_start_at_a_later_episode(recorded: Path) -> None:
    source = ReplayFeedback(recorded, first_episode=2)
    assert replay_episode(source, 1) == [([0, 1], Control.NONE)]


def test_replayed_control_ends_the_wrappers_episode(tmp_path: Path) -> None:
    path = tmp_path / "feedback.jsonl"
    log = FeedbackLog(path, ["pole_velocity"])
    log.record(0, 3, tips([0], control="end_episode"))
    log.end_episode(0, 4)
    env = TIPSWrapper(
        gym.make("CartPole-v1"),
        ReplayFeedback(path),
        FeedbackSpace.from_indices([3], names=["pole_velocity"]),
        n_exploration_steps=50,
        fdm_initial_updates=5,
        fdm_updates_per_episode=5,
        progress=False,
        seed=0,
        error_constant=0.1,
    )
    obs, _ = env.reset(seed=0)
    truncated_at = None
    for step in range(50):
        obs, _, terminated, truncated, info = env.step(0 if step % 2 else 1)
        assert not terminated
        if truncated:
            truncated_at = step
            break
    assert truncated_at == 3
    assert info["tips"]["control"] == "end_episode"
    assert env.last_episode["steps"] == 4


# ----------------------------------------------------------------------------- malformed


HEADER = json.dumps({"format": "tips_gym.feedback_log", "version": 1, "names": ["a"]})


def write(tmp_path: Path, *rows: str) -> Path:
    path = tmp_path / "feedback.jsonl"
    path.write_text("".join(row + "\n" for row in rows))
    return path


@pytest.mark.parametrize(
    "header",
    ["", json.dumps({"format": "something_else", "names": ["a"]}), "not json at all", "[1, 2]"],
)
def test_bad_header_raises(tmp_path: Path, header: str) -> None:
    path = write(tmp_path, header, json.dumps({"episode": 0, "end": 1}))
    with pytest.raises(ValueError, match="not a tips_gym feedback log") as exc:
        read_log(path)
    assert str(path) in str(exc.value)
    with pytest.raises(ValueError, match="not a tips_gym feedback log"):
        ReplayFeedback(path)


def test_log_over_a_foreign_file_raises(tmp_path: Path) -> None:
    path = write(tmp_path, "episode,return", "0,12")
    with pytest.raises(ValueError, match="not a tips_gym feedback log"):
        FeedbackLog(path, ["a"])


@pytest.mark.parametrize(
    ("line", "why"),
    [
        ('{"episode": 0, "step": 1, "h": [1, 0]}', "wrong number of coordinates"),
        ('{"episode": 0, "step": 1, "h": []}', "no coordinates"),
        ('{"episode": 0, "step": 1, "h": [2]}', "value 2"),
        ('{"episode": 0, "step": 1, "h": [-3]}', "value -3"),
        ('{"episode": 0, "step": 1, "h": [[1]]}', "nested"),
        ('{"episode": 0, "step": 1, "h": [null]}', "null"),
        ('{"episode": 0, "step": 1, "h": [1]', "invalid JSON"),
        ('{"episode": 0, "h": [1]}', "no step"),
        ('{"step": 0, "h": [1]}', "no episode"),
        ('{"episode": 0, "step": 1}', "no h"),
        ('{"episode": "first", "step": 1, "h": [1]}', "episode not a number"),
        ("[0, 1, [1]]", "not an object"),
    ],
)
def test_malformed_line_raises_naming_file_and_line(tmp_path: Path, line: str, why: str) -> None:
    path = write(
        tmp_path,
        HEADER,
        '{"episode": 0, "step": 0, "h": [1]}',
        "",
        line,
        '{"episode": 0, "end": 5}',
    )
    with pytest.raises(ValueError, match="line 4") as exc:
        read_log(path)
    assert str(path) in str(exc.value), why


@pytest.mark.filterwarnings("ignore:NumPy will stop allowing conversion:DeprecationWarning")
@pytest.mark.parametrize("value", ["0.5", "1.5", "255", "256", '"1"'])
def test_values_outside_the_feedback_set_are_refused(tmp_path: Path, value: str) -> None:
    path = write(tmp_path, HEADER, f'{{"episode": 0, "step": 0, "h": [{value}]}}')
    with pytest.raises(ValueError, match="line 2"):
        read_log(path)


def test_unknown_control_request_is_refused_when_read(tmp_path: Path) -> None:
    path = write(tmp_path, HEADER, '{"episode": 0, "step": 0, "h": [0], "control": "bogus"}')
    with pytest.raises(ValueError, match="line 2") as exc:
        read_log(path)
    assert str(path) in str(exc.value)
