"""Run folders that tips_gym 0.1.0 wrote still resume, replay and evaluate.

The folders in ``tests/fixtures/runs-0.1.0/`` were written by the release before the
package was arranged in layers (see their README); every test works on a copy.
"""

from __future__ import annotations

import csv
import json
import math
import shutil
from pathlib import Path

import pytest

from tips_gym import runs
from tips_gym.cli import main

FIXTURES = Path(__file__).resolve().parent / "fixtures" / "runs-0.1.0"
METHODS = ("tips", "dcoach", "teleop-action", "teleop-state")
LEARNS_POLICY = ("tips", "dcoach")
TELEOPERATION = ("teleop-action", "teleop-state")

#: The fourth episode 0.1.0 teaches when the same command asks for 4 episodes at once
#: (``episode`` to ``skipped_nonfinite``; the wall time differs, the rest is empty).
FOURTH_EPISODE = {
    "tips": "3,500,1,500,38,0.076,0.331686,0.586964,208,0",
    "dcoach": "3,500,1,500,38,0.076,,0.580595,178,0",
    "teleop-action": "3,162,0.324,162,37,0.228395,,,697,0",
    "teleop-state": "3,24,0.048,24,10,0.416667,0.432235,,110,0",
}


def _copy(method: str, tmp_path: Path) -> Path:
    """A copy of the 0.1.0 run folder of ``method`` (the fixture stays as it is)."""
    return Path(shutil.copytree(FIXTURES / f"cartpole-{method}", tmp_path / f"cartpole-{method}"))


def _rows(run: Path) -> list[dict[str, str]]:
    """The rows of a run's ``metrics.csv``, as strings."""
    with (run / runs.METRICS_FILE).open(newline="") as handle:
        return list(csv.DictReader(handle))


@pytest.mark.parametrize("method", METHODS)
def test_the_fixtures_are_the_runs_that_0_1_0_wrote(method: str) -> None:
    config = json.loads((FIXTURES / f"cartpole-{method}" / runs.CONFIG).read_text())
    assert config["tips_gym_version"] == "0.1.0"
    assert (config["env_id"], config["method"], config["episodes"]) == ("CartPole-v1", method, 3)
    assert len(_rows(FIXTURES / f"cartpole-{method}")) == 3


@pytest.mark.parametrize("method", METHODS)
def test_an_old_run_resumes_to_more_episodes_keeping_its_first_three(
    method: str, tmp_path: Path
) -> None:
    run = _copy(method, tmp_path)
    assert runs.resume(run, episodes=4, quiet=True) == run
    rows = _rows(run)
    assert len(rows) == 4
    assert rows[:3] == _rows(FIXTURES / f"cartpole-{method}")
    fourth = dict(zip(runs.METRICS, FOURTH_EPISODE[method].split(","), strict=False))
    assert runs.compare_metrics([fourth], rows[3:]) == []
    assert runs.read_config(run)["episodes"] == 4
    recorded = sorted(path.name for path in (run / "demonstrations").iterdir())
    assert recorded == [f"episode-{episode:06d}.npz" for episode in range(4)]


@pytest.mark.parametrize("method", METHODS)
def test_an_old_run_replays_without_differences(method: str, tmp_path: Path) -> None:
    run = _copy(method, tmp_path)
    replayed, differences = runs.replay(run, quiet=True)
    assert differences == []
    assert replayed == run.with_name(f"{run.name}-replay")
    assert len(_rows(replayed)) == 3


@pytest.mark.parametrize("method", LEARNS_POLICY)
def test_the_policy_of_an_old_run_evaluates(method: str, tmp_path: Path) -> None:
    result = runs.evaluate(_copy(method, tmp_path), episodes=2)
    assert len(result["returns"]) == 2
    assert math.isfinite(result["return_mean"])
    assert result["teaching_episodes"] == 3


@pytest.mark.parametrize("method", TELEOPERATION)
def test_an_old_teleoperation_run_has_no_policy_to_evaluate(method: str, tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="tele-operation learns no policy"):
        runs.evaluate(_copy(method, tmp_path), episodes=2)


def test_the_evaluate_command_reads_an_old_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["evaluate", str(_copy("tips", tmp_path)), "--episodes", "2"]) == 0
    assert "CartPole-v1 after 3 teaching episodes, 2 evaluation episodes" in capsys.readouterr().out
