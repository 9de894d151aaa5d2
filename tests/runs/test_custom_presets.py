"""A task of one's own: a preset without an expert, loaded again from the run folder."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import pytest
from custom_presets import ENTRY, ENV_ID, forget_presets_of_elsewhere, pendulum, pendulum_run

from tips_gym import presets, runs
from tips_gym.cli.main import main
from tips_gym.core.checkpoint import load_checkpoint, save_checkpoint
from tips_gym.tasks import registry

__all__ = ["pendulum_run"]  # a fixture


def test_a_preset_needs_no_expert_but_a_simulated_teacher_does() -> None:
    preset = pendulum()
    assert preset.expert is None and preset.teacher_threshold == 0.0
    saved = dict(registry._PRESETS)
    try:
        registry._PRESETS[ENV_ID] = preset
        env = gym.make(ENV_ID)
        with pytest.raises(ValueError, match=r"'Pendulum-v1' has no expert.*feedback="):
            presets.make_teacher(env, ENV_ID)
        env.close()
    finally:
        registry._PRESETS = saved


def test_a_run_records_its_preset_and_evaluate_loads_it(
    pendulum_run: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert json.loads((pendulum_run / "config.json").read_text())["preset"] == ENTRY
    forget_presets_of_elsewhere()  # as in a fresh process
    assert ENV_ID not in presets.names()
    assert main(["evaluate", str(pendulum_run), "--episodes", "1"]) == 0
    assert "Pendulum-v1 after 1 teaching episodes" in capsys.readouterr().out
    forget_presets_of_elsewhere()
    wrapper, info = runs.load_run(pendulum_run / "checkpoint.pt")  # the checkpoint alone too
    assert info["preset"] == ENTRY and wrapper.action_space.shape == (1,)
    wrapper.close()


def test_evaluate_takes_preset_for_a_run_whose_preset_was_registered_in_code(
    pendulum_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = tmp_path / "run"
    run.mkdir()
    (run / "metrics.csv").write_bytes((pendulum_run / "metrics.csv").read_bytes())
    saved = load_checkpoint(pendulum_run / "checkpoint.pt")
    del saved["run"]["preset"]
    save_checkpoint(run / "checkpoint.pt", saved)
    config = json.loads((pendulum_run / "config.json").read_text())
    del config["preset"]
    (run / "config.json").write_text(json.dumps(config))
    forget_presets_of_elsewhere()
    assert main(["evaluate", str(run), "--episodes", "1"]) == 2
    assert "--preset module:function" in capsys.readouterr().err
    assert main(["evaluate", str(run), "--episodes", "1", "--preset", ENTRY]) == 0


def test_teach_on_the_command_line_with_preset_but_no_expert_says_why(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    forget_presets_of_elsewhere()
    argv = ["teach", ENV_ID, "--preset", ENTRY, "--teacher", "expert", "--out", str(tmp_path / "r")]
    assert main(argv) == 2
    assert "has no expert" in capsys.readouterr().err
    assert not (tmp_path / "r" / "config.json").exists()
    forget_presets_of_elsewhere()


@pytest.mark.parametrize(
    ("entry", "error", "match"),
    [
        ("no_colon", ValueError, "module:function"),
        ("no_such_module_anywhere:f", ValueError, "cannot load"),
        ("custom_presets:nothing_here", ValueError, "cannot load"),
        ("custom_presets:Damping", TypeError, "must register presets or return a Preset"),
    ],
)
def test_load_refuses_bad_entry_points(entry: str, error: type[Exception], match: str) -> None:
    with pytest.raises(error, match=match):
        presets.load(entry)


def test_load_registers_once_and_remembers_the_origin() -> None:
    forget_presets_of_elsewhere()
    try:
        assert presets.load(ENTRY) == [ENV_ID]
        assert presets.load(ENTRY) == [ENV_ID]  # a second load does nothing new
        assert presets.origin(ENV_ID) == ENTRY and presets.get(ENV_ID).env_id == ENV_ID
        assert presets.origin("CartPole-v1") == "tips_gym.tasks.cartpole:preset"
    finally:
        forget_presets_of_elsewhere()
