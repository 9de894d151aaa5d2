"""The command's own texts: --version, python -m tips_gym, every subcommand's description."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import tips_gym
from tips_gym import cli
from tips_gym.runs.window import WindowStats, summary_line

ROOT = Path(__file__).resolve().parents[2]
SUBCOMMANDS = (
    "teach", "replay", "evaluate", "export", "imitate", "bench", "reproduce", "options", "plot",
    "teachers",
)  # fmt: skip


def test_version_prints_the_package_version(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exited:
        cli.main(["--version"])
    assert exited.value.code == 0
    assert capsys.readouterr().out.strip() == f"tips-gym {tips_gym.__version__}"


def test_python_dash_m_tips_gym_is_the_command() -> None:
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
    }
    done = subprocess.run(
        [sys.executable, "-m", "tips_gym", "--version"], env=env, capture_output=True, text=True,
        timeout=120,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == f"tips-gym {tips_gym.__version__}"


@pytest.mark.parametrize("command", SUBCOMMANDS)
def test_every_subcommand_describes_itself(
    command: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit):
        cli.main([command, "--help"])
    text = capsys.readouterr().out
    usage, _, rest = text.partition("\n\n")
    description = rest.split("\n\n")[0]
    assert usage.startswith(f"usage: tips-gym {command}")
    # a sentence of its own, not the options list
    assert not description.lstrip().startswith(("positional", "options")), text
    assert len(description.split()) >= 10, text


def test_resuming_a_finished_run_says_it_is_complete(
    taught_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = shutil.copytree(taught_run, tmp_path / "run")
    assert cli.main(["teach", "--resume", str(run), "--quiet"]) == 0
    out = capsys.readouterr().out
    assert f"the run is complete: {run} has all its 2 episodes" in out
    assert "--episodes N" in out


def test_the_window_summary_without_key_presses_has_no_nan() -> None:
    stats = WindowStats(periods=[0.02] * 5)
    summary = stats.summary(50.0)
    assert summary["presses"] == 0 and summary["latency_median_ms"] is None
    line = summary_line(summary)
    assert "nan" not in line and "no key was pressed" in line
    stats.latencies = [0.010, 0.030]
    assert "latency median 20.0 ms, max 30.0 ms over 2 presses" in summary_line(stats.summary(50))
