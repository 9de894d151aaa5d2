"""Simulated people with a reaction time: answers arrive late, also after the episode."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from tips_gym import presets, runs
from tips_gym.core.credit import ReactionTime
from tips_gym.feedback import ActionTeacher, ReplayFeedback
from tips_gym.feedback.teachers import NoiseModel


def _always(obs: object) -> np.ndarray:
    return np.array([1.0])


def _teacher(**noise: float) -> ActionTeacher:
    return ActionTeacher(_always, threshold=0.0, noise=NoiseModel(**noise), seed=0)


def test_an_answer_arrives_its_reaction_time_later() -> None:
    teacher = _teacher(reaction_time=0.1, step_seconds=0.02)  # 5 steps
    teacher.reset(None, {})
    given = [teacher(None, np.array([0.0]), {}).tolist() for _ in range(8)]
    assert given == [[0]] * 5 + [[1]] * 3
    assert teacher.reaction_time == ReactionTime(0.1) and teacher.step_seconds == 0.02
    assert [h.tolist() for h in teacher.late_feedback()] == [[1]] * 5  # the last five answers


def test_answers_with_a_spread_arrive_within_it() -> None:
    teacher = _teacher(reaction_time=0.3, reaction_spread=0.05, step_seconds=0.02)
    teacher.reset(None, {})
    one = np.zeros(40, dtype=int)
    one[0] = 1  # one answer only: judged at step 0
    teacher.expert = lambda obs: np.array([1.0 if one[teacher._step] else 0.0])
    arrived = [int(teacher(None, np.array([0.0]), {})[0]) for _ in range(40)]
    assert sum(arrived) == 1 and 10 <= arrived.index(1) <= 20  # 0.2-0.4 s at 50 Hz


def test_a_new_episode_starts_without_the_last_one_s_answers() -> None:
    teacher = _teacher(reaction_time=0.1, step_seconds=0.02)
    teacher.reset(None, {})
    for _ in range(3):
        teacher(None, np.array([0.0]), {})
    teacher.reset(None, {})
    assert teacher.late_feedback() == []
    assert teacher(None, np.array([0.0]), {}).tolist() == [0]


@pytest.mark.parametrize(
    ("noise", "match"),
    [
        ({"reaction_time": 0.3, "delay": 2}, "not both"),
        ({"reaction_time": -0.3}, "seconds"),
        ({"reaction_time": 0.3, "step_seconds": 0.0}, "step_seconds"),
    ],
)
def test_a_noise_model_refuses_a_reaction_time_it_cannot_use(noise: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        NoiseModel(**noise)


def test_a_teacher_with_a_reaction_time_needs_the_seconds_a_step_lasts() -> None:
    with pytest.raises(ValueError, match="step_seconds"):
        _teacher(reaction_time=0.3)


def test_the_presets_teachers_watch_at_the_task_s_pace_for_people() -> None:
    noise = presets.paced(NoiseModel(reaction_time=0.3), "CartPole-v1")
    assert noise.step_seconds == pytest.approx(1.0 / presets.people_fps("CartPole-v1"))
    assert presets.paced("non_expert", "CartPole-v1") == "non_expert"


def test_a_run_with_a_late_teacher_replays_exactly(tmp_path: Path) -> None:
    noise = NoiseModel(
        feedback_probability=0.5, wrong_sign_probability=0.1, one_key=True,
        reaction_time=0.2, reaction_spread=0.05, step_seconds=0.02,
    )  # fmt: skip
    run = runs.teach(
        "CartPole-v1", teacher=noise, episodes=3, seed=0, out=tmp_path / "run", quiet=True,
        overrides={"n_exploration_steps": 100, "fdm_initial_updates": 50},
    )  # fmt: skip
    lines = [json.loads(line) for line in (run / runs.LOG).read_text().splitlines()]
    assert lines[0]["reaction_time"] == {"mean": 0.2, "spread": 0.05}
    assert lines[0]["step_seconds"] == 0.02
    assert any("late" in line for line in lines if "end" in line)
    replay = ReplayFeedback(run / runs.LOG)
    assert replay.reaction_time == ReactionTime(0.2, 0.05) and replay.step_seconds == 0.02
    _, differences = runs.replay(run, quiet=True)
    assert differences == []
