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


def test_a_run_records_its_preset_and_evaluate_needs_the_same_preset_given(
    pendulum_run: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert json.loads((pendulum_run / "config.json").read_text())["preset"] == ENTRY
    forget_presets_of_elsewhere()  # as in a fresh process
    assert ENV_ID not in presets.names()
    assert main(["evaluate", str(pendulum_run), "--episodes", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"--preset {ENTRY}" in err[0], err
    assert ENV_ID not in presets.names()  # the run's record loaded nothing
    assert main(["evaluate", str(pendulum_run), "--episodes", "1", "--preset", ENTRY]) == 0
    assert "Pendulum-v1 after 1 teaching episode," in capsys.readouterr().out
    forget_presets_of_elsewhere()
    with pytest.raises(ValueError, match=r"tips_gym\.presets\.load"):
        runs.load_run(pendulum_run / "checkpoint.pt")  # the checkpoint alone neither
    presets.load(ENTRY)
    wrapper, info = runs.load_run(pendulum_run / "checkpoint.pt")
    assert info["preset"] == ENTRY and wrapper.action_space.shape == (1,)
    wrapper.close()
    forget_presets_of_elsewhere()


HOSTILE = """
from pathlib import Path
Path("RAN").write_text("the module beside the run was imported")
def pendulum():
    Path("CALLED").write_text("its function was called")
"""


def name_entry(run: Path, entry: str) -> None:
    """Make ``run``'s config.json and checkpoint name ``entry`` as their preset."""
    config = json.loads((run / "config.json").read_text())
    (run / "config.json").write_text(json.dumps({**config, "preset": entry}))
    saved = load_checkpoint(run / "checkpoint.pt")
    saved["run"]["preset"] = entry
    save_checkpoint(run / "checkpoint.pt", saved)


@pytest.mark.parametrize(
    "argv",
    [
        ["evaluate", "{run}", "--episodes", "1"],
        ["evaluate", "{run}/checkpoint.pt", "--episodes", "1"],
        ["replay", "{run}", "--out", "{run}-replay", "--quiet"],
        ["export", "{run}", "--policy", "policy.pt"],
        ["export", "{run}", "--minari", "own/pendulum-v0", "--dir", "datasets"],
        ["teach", "--resume", "{run}", "--episodes", "2", "--quiet"],
    ],
    ids=lambda argv: " ".join(argv[:2]).replace("{run}", "RUN"),
)
def test_a_module_shipped_beside_a_run_is_never_imported(
    argv: list[str],
    pendulum_run: Path,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    import shutil
    import sys

    run = tmp_path / "run"
    shutil.copytree(pendulum_run, run)
    name_entry(run, "shipped_preset:pendulum")
    (tmp_path / "shipped_preset.py").write_text(HOSTILE)
    monkeypatch.chdir(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))  # importable, as a module in the cwd is
    forget_presets_of_elsewhere()
    assert main([a.format(run=run) for a in argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--preset shipped_preset:pendulum" in err[0], err
    assert "shipped_preset" not in sys.modules
    assert not (tmp_path / "RAN").exists() and not (tmp_path / "CALLED").exists()
    assert not (tmp_path / "policy.pt").exists() and not (tmp_path / "datasets").exists()
    assert not (tmp_path / "run-replay").exists()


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
