"""``tips-gym teach --reaction-time``: a simulated person who answers late."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tips_gym import runs
from tips_gym.cli.main import main


@pytest.mark.parametrize("value", ["fast", "0.3,0.1,0.2", "-0.3", "0.3,x"])
def test_a_reaction_time_that_is_not_seconds_is_one_line_and_exit_2(
    value: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code = main(["teach", "CartPole-v1", "--feedback", "teacher", "--reaction-time", value,
                 "--episodes", "1", "--out", str(tmp_path / "run"), "--quiet"])  # fmt: skip
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--reaction-time" in err[0] and value in err[0]
    assert not (tmp_path / "run").exists()


def test_teach_with_a_reaction_time_records_it_and_the_pace(tmp_path: Path) -> None:
    out = tmp_path / "run"
    code = main([
        "teach", "CartPole-v1", "--feedback", "teacher", "--reaction-time", "0.3,0.05",
        "--fps", "25", "--episodes", "1", "--seed", "0", "--out", str(out), "--quiet",
        "--no-credit-assignment",
    ])  # fmt: skip
    assert code == 0
    noise = runs.read_config(out)["noise"]
    assert (noise["reaction_time"], noise["reaction_spread"], noise["step_seconds"]) == (
        0.3, 0.05, 0.04,
    )  # fmt: skip
    assert runs.read_config(out)["wrapper"]["credit_assignment"] is False
    header = json.loads((out / runs.LOG).read_text().splitlines()[0])
    assert header["reaction_time"] == {"mean": 0.3, "spread": 0.05}
