"""A run's configuration as ``teach`` arguments: what is kept, what is left to the caller."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from tips_gym.feedback.teachers import NoiseModel
from tips_gym.runs.rerun import read_run_config, teach_arguments

RECORDED = {
    "env_id": "CartPole-v1", "method": "dcoach", "teacher": "custom", "teacher_model": "fair",
    "episodes": 4, "seed": 9, "eval_episodes": 2, "overrides": {"batch_size": 8},
    "feedback_space": ["a"], "return_range": [0, 500], "wrapper": {"batch_size": 8},
    "created": "2026-12-24T00:00:00+00:00", "preset": "mine:task",
}  # fmt: skip


def test_a_config_gives_its_teach_arguments_with_its_own_noise() -> None:
    noise = NoiseModel(feedback_probability=0.3)
    arguments = teach_arguments({**RECORDED, "noise": dataclasses.asdict(noise)})
    assert arguments == {
        "env_id": "CartPole-v1", "method": "dcoach", "teacher_model": "fair", "episodes": 4,
        "seed": 9, "eval_episodes": 2, "overrides": {"batch_size": 8}, "teacher": noise,
    }  # fmt: skip  # no preset: loading it runs its module, the caller names it


def test_a_run_taught_by_a_person_has_no_teacher_to_repeat() -> None:
    arguments = teach_arguments({**RECORDED, "teacher": "KeyboardFeedback"})
    assert "teacher" not in arguments and arguments["env_id"] == "CartPole-v1"
    with pytest.raises(ValueError, match="overrides must be a JSON object"):
        teach_arguments({**RECORDED, "overrides": [1]})


def test_a_config_is_read_from_its_file_a_copy_or_its_run_folder(tmp_path: Path) -> None:
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "config.json").write_text(json.dumps(RECORDED))
    (tmp_path / "edited.json").write_text(json.dumps({**RECORDED, "seed": 1}))
    assert read_run_config(tmp_path / "run") == RECORDED
    assert read_run_config(tmp_path / "run" / "config.json") == RECORDED
    assert read_run_config(tmp_path / "edited.json")["seed"] == 1
    (tmp_path / "list.json").write_text("[]")
    with pytest.raises(ValueError, match="not a run's configuration"):
        read_run_config(tmp_path / "list.json")
    with pytest.raises(ValueError, match="neither a run folder nor"):
        read_run_config(tmp_path / "missing.json")
