from __future__ import annotations

import csv
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tips_gym.cli import main


def rows(run: Path) -> list[dict[str, str]]:
    with (run / "metrics.csv").open(newline="") as handle:
        return list(csv.DictReader(handle))


def test_teach_prints_episode_lines_and_the_run_folder(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = tmp_path / "run"
    status = main(["teach", "CartPole-v1", "--episodes", "1", "--out", str(run), "--quiet"])
    out = capsys.readouterr().out
    assert status == 0
    assert re.search(r"episode   1/1  return +\d+\.\d  feedback +\d+\.\d%", out), out
    assert re.search(r"model error \d+\.\d\d e", out), out  # the FDM's held-out miss
    assert f"run folder: {run}" in out
    assert len(rows(run)) == 1

    # --resume continues it to a new total
    status = main(["teach", "--resume", str(run), "--episodes", "2", "--quiet"])
    out = capsys.readouterr().out
    assert status == 0
    assert "episode   2/2  return" in out
    assert "episode   1/2" not in out  # the finished episode is not taught again
    assert [r["episode"] for r in rows(run)] == ["0", "1"]


def test_teach_with_evaluation_prints_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = tmp_path / "run"
    argv = ["teach", "CartPole-v1", "--episodes", "1", "--eval-episodes", "1", "--seed", "2"]
    assert main([*argv, "--out", str(run), "--quiet"]) == 0
    assert re.search(r"eval \d+\.\d ± \d+\.\d", capsys.readouterr().out)
    assert rows(run)[0]["eval_return_mean"] != ""


def test_set_changes_settings_and_a_runs_config_teaches_again_with_a_change(
    tmp_path: Path,
) -> None:
    quick = ["--set", "n_exploration_steps=100", "--set", "fdm_initial_updates=50"]
    first = tmp_path / "first"
    argv = ["teach", "CartPole-v1", "--teacher", "expert", "--episodes", "1", "--seed", "4"]
    assert main([*argv, *quick, "--set", "fdm_hidden=[8, 8]", "--out", str(first), "--quiet"]) == 0
    config = json.loads((first / "config.json").read_text())
    assert config["overrides"] == {
        "n_exploration_steps": 100, "fdm_initial_updates": 50, "fdm_hidden": [8, 8],
    }  # fmt: skip
    assert config["wrapper"]["fdm_hidden"] == [8, 8]
    same = tmp_path / "same"  # the run's own configuration teaches the same run again
    assert (
        main(["teach", "--config", str(first / "config.json"), "--out", str(same), "--quiet"]) == 0
    )
    assert [{**r, "seconds": ""} for r in rows(same)] == [{**r, "seconds": ""} for r in rows(first)]
    changed = tmp_path / "changed"
    rerun = ["teach", "--config", str(first), "--set", "batch_size=8", "--set", "t_update=5"]
    assert main([*rerun, "--seed", "5", "--out", str(changed), "--quiet"]) == 0
    again = json.loads((changed / "config.json").read_text())
    assert again["overrides"] == {**config["overrides"], "batch_size": 8, "t_update": 5}
    assert again["wrapper"] == {**config["wrapper"], "batch_size": 8, "t_update": 5, "seed": 5}
    for key in ("env_id", "method", "teacher", "teacher_model", "episodes", "eval_episodes"):
        assert again[key] == config[key], key
    assert again["seed"] == 5 and len(rows(changed)) == 1


def test_evaluate_prints_return_and_normalised_return(
    taught_run: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["evaluate", str(taught_run), "--episodes", "2"]) == 0
    out = capsys.readouterr().out
    assert "CartPole-v1 after 2 teaching episodes, 2 evaluation episodes" in out
    match = re.search(r"return (\d+\.\d) ± (\d+\.\d) \(mean ± std\)", out)
    assert match, out
    mean = float(match.group(1))
    normalised = re.search(r"normalised return (\d+\.\d{3}) \(range 0 to 500\)", out)
    assert normalised, out
    assert float(normalised.group(1)) == pytest.approx(mean / 500, abs=1e-3)
    assert main(["evaluate", str(taught_run), "--episodes", "1"]) == 0
    assert "after 2 teaching episodes, 1 evaluation episode:" in capsys.readouterr().out


def test_evaluate_counts_one_teaching_episode_in_the_singular(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from tips_gym import runs

    first = runs.teach(
        "CartPole-v1", episodes=1, out=tmp_path / "one", quiet=True, figure=False,
        overrides={"n_exploration_steps": 50, "fdm_initial_updates": 10},
    )  # fmt: skip
    assert main(["evaluate", str(first), "--episodes", "1"]) == 0
    assert "after 1 teaching episode, 1 evaluation episode:" in capsys.readouterr().out


def error_of(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert captured.err.startswith("tips-gym: error: "), captured.err
    return captured.err


def test_unknown_env_is_an_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    err = error_of(["teach", "NoSuchEnv-v0", "--out", str(tmp_path / "x"), "--quiet"], capsys)
    assert "NoSuchEnv-v0" in err and "CartPole-v1" in err


def test_teaching_into_an_existing_run_is_an_error(
    taught_run: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    err = error_of(["teach", "CartPole-v1", "--out", str(taught_run), "--quiet"], capsys)
    assert "--resume" in err


def test_teaching_into_a_file_is_an_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    file = tmp_path / "notes.txt"
    file.write_text("mine")
    err = error_of(["teach", "CartPole-v1", "--out", str(file), "--quiet"], capsys)
    assert str(file) in err
    assert file.read_text() == "mine"


def test_evaluating_a_missing_path_is_an_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    missing = tmp_path / "no_such_run"
    err = error_of(["evaluate", str(missing)], capsys)
    assert str(missing) in err


def test_bad_episode_count_is_an_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    err = error_of(["teach", "CartPole-v1", "--episodes", "0", "--out", str(tmp_path)], capsys)
    assert "episodes" in err


def test_resuming_a_folder_that_is_not_a_run_is_an_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    err = error_of(["teach", "--resume", str(tmp_path), "--quiet"], capsys)
    assert "not a run folder" in err


@pytest.mark.parametrize(
    "argv",
    [
        ["teach", "CartPole-v1", "--resume", "runs/x"],
        ["teach", "--resume", "runs/x", "--out", "elsewhere"],
        ["teach", "--resume", "runs/x", "--seed", "3"],
        ["teach", "--resume", "runs/x", "--teacher", "expert"],
        ["teach", "--resume", "runs/x", "--eval-episodes", "2"],
        ["teach", "--resume", "runs/x", "--set", "batch_size=8"],
        ["teach", "--resume", "runs/x", "--config", "runs/x"],
        ["teach"],
        ["teach", "CartPole-v1", "--teacher", "genius"],
        ["teach", "CartPole-v1", "--episodes", "many"],
        ["evaluate"],
        ["fly"],
        [],
    ],
)
def test_usage_errors_exit_with_status_2(
    argv: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    assert "usage: tips-gym" in capsys.readouterr().err


def test_a_config_with_a_preset_module_needs_it_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    config = tmp_path / "config.json"
    config.write_text(json.dumps({"env_id": "Mine-v0", "preset": "mine:task"}))
    with pytest.raises(SystemExit) as exc:
        main(["teach", "--config", str(config), "--out", str(tmp_path / "run")])
    assert exc.value.code == 2
    assert "give --preset mine:task" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


def test_console_script_help() -> None:
    script = Path(sys.executable).parent / "tips-gym"
    found = str(script) if script.exists() else shutil.which("tips-gym")
    assert found, "the tips-gym console script is not installed"
    done = subprocess.run(
        [found, "--help"],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "MPLBACKEND": "Agg"},
        check=False,
    )
    assert done.returncode == 0, done.stderr
    assert "usage: tips-gym" in done.stdout
    for command in ("teach", "evaluate", "bench"):
        assert command in done.stdout


def test_keyboard_without_a_display_is_refused_with_a_reason(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.delenv("SDL_VIDEODRIVER", raising=False)
    argv = ["teach", "CartPole-v1", "--feedback", "keyboard", "--out", str(tmp_path / "r")]
    assert main(argv) == 2
    assert "needs a display" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()


def test_a_simulated_teacher_and_the_keyboard_exclude_each_other(
    capsys: pytest.CaptureFixture[str],
) -> None:
    with pytest.raises(SystemExit) as exited:
        main(["teach", "CartPole-v1", "--feedback", "keyboard", "--teacher", "expert"])
    assert exited.value.code == 2
    assert "--teacher names a simulated teacher" in capsys.readouterr().err


def test_without_a_display_teach_falls_back_to_the_simulated_teacher(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    run = tmp_path / "run"
    assert main(["teach", "CartPole-v1", "--episodes", "1", "--out", str(run), "--quiet"]) == 0
    config = (run / "config.json").read_text()
    assert '"teacher": "non_expert"' in config


def test_replay_prints_whether_the_run_is_reproduced(
    taught_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["replay", str(taught_run), "--out", str(tmp_path / "same"), "--quiet"]) == 0
    assert "reproduces every metric" in capsys.readouterr().out

    changed = tmp_path / "changed"
    changed.mkdir()
    for name in ("config.json", "feedback.jsonl"):
        shutil.copy(taught_run / name, changed / name)
    text = (taught_run / "metrics.csv").read_text().splitlines()
    cells = text[1].split(",")
    cells[1] = str(int(cells[1]) + 1)  # the return of the first episode
    (changed / "metrics.csv").write_text("\n".join([text[0], ",".join(cells), *text[2:]]) + "\n")
    assert main(["replay", str(changed), "--out", str(tmp_path / "other"), "--quiet"]) == 1
    assert "episode 0: return was" in capsys.readouterr().out


def test_replay_refuses_a_log_whose_episodes_end_elsewhere_than_the_metrics_say(
    taught_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    changed = tmp_path / "changed"
    shutil.copytree(taught_run, changed)
    text = (taught_run / "metrics.csv").read_text().splitlines()
    cells = text[1].split(",")
    cells[3] = str(int(cells[3]) + 1)  # steps of the first episode
    (changed / "metrics.csv").write_text("\n".join([text[0], ",".join(cells), *text[2:]]) + "\n")
    assert main(["replay", str(changed), "--out", str(tmp_path / "other"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "feedback.jsonl, line" in err and "episode 0 ends after" in err
    assert not (tmp_path / "other").exists()


def test_replay_of_a_folder_that_is_no_run_exits_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["replay", str(tmp_path)]) == 2
    assert "is not a run folder" in capsys.readouterr().err


def test_teach_with_dcoach_names_the_method_and_resume_keeps_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = tmp_path / "run"
    argv = ["teach", "CartPole-v1", "--method", "dcoach", "--episodes", "1", "--out", str(run)]
    assert main([*argv, "--quiet"]) == 0
    assert '"method": "dcoach"' in (run / "config.json").read_text()
    with pytest.raises(SystemExit):
        main(["teach", "--resume", str(run), "--method", "tips"])
    assert "drop --method" in capsys.readouterr().err
    assert main(["teach", "--resume", str(run), "--episodes", "2", "--quiet"]) == 0
    assert len(rows(run)) == 2


def test_export_then_imitate_with_bc(tmp_path, capsys):
    run = tmp_path / "teleop"
    assert main(["teach", "CartPole-v1", "--method", "teleop-action", "--teacher", "expert",
                 "--episodes", "3", "--quiet", "--out", str(run)]) == 0  # fmt: skip
    datasets = tmp_path / "datasets"
    assert main(["export", str(run), "--minari", "tips/cartpole-expert-v0",
                 "--dir", str(datasets)]) == 0  # fmt: skip
    out = tmp_path / "bc"
    dataset = ["tips/cartpole-expert-v0", "--dir", str(datasets), "--env", "CartPole-v1"]
    assert main(["imitate", *dataset, "--out", str(out), "--eval-episodes", "2", "--quiet"]) == 0
    result = json.loads((out / "result.json").read_text())
    assert result["method"] == "bc" and result["episodes_used"] == 3
    assert "bc on 3 of 3 episodes" in capsys.readouterr().out
    # Nothing reaches a normalised return of 2: a clear error, exit code 2.
    code = main(["imitate", *dataset, "--out", str(tmp_path / "none"), "--success-threshold", "2"])
    assert code == 2
    assert "no episode of the dataset reaches" in capsys.readouterr().err
