"""``tips-gym bench --robot``: both look-aheads teach the same run; the table says so."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("robosuite")

from tips_gym.cli import main
from tips_gym.study import robot_bench

pytestmark = pytest.mark.simulator


def test_the_reference_and_the_look_ahead_teach_the_same_run(tmp_path, capsys) -> None:
    out = tmp_path / "robot.json"
    assert main(["bench", "--robot", "--steps", "12", "--out", str(out)]) == 0
    result = json.loads(out.read_text())
    assert result["same_trajectory"] is True
    assert list(result["rows"]) == list(robot_bench.ROWS)
    for row in result["rows"].values():
        assert 0 < row["median"] <= row["p99"] <= row["max"]
    assert result["rows"][robot_bench.REFERENCE]["ratio_mean"] == 1.0
    assert result["ratio_mean"] == result["rows"][robot_bench.CURRENT]["ratio_mean"] > 0
    printed = capsys.readouterr().out
    assert "same trajectory: True" in printed and "ratio (as it is / reference)" in printed


def test_the_reference_really_copies_and_simulates_every_step() -> None:
    from tips_gym import presets

    env = presets.get(robot_bench.ENV_ID).make_env()
    try:
        env.reset(seed=0)
        robot_bench.copy_all_of_mjdata(env)
        inner = env.unwrapped
        saved = inner.save_state()
        assert isinstance(saved[1], dict) and "qpos" in saved[1] and "xpos" in saved[1]
        action = np.zeros(env.action_space.shape)
        before = inner.data.qpos.copy()
        inner.lookahead(action)
        assert inner._ahead == {}  # nothing kept: the executed step is simulated
        np.testing.assert_array_equal(inner.data.qpos, before)
    finally:
        env.close()


def test_too_few_steps_are_refused() -> None:
    with pytest.raises(ValueError, match="steps must be at least 1"):
        robot_bench.teaching_steps(0, reference=False)
