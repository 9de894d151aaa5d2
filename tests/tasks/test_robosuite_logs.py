"""Making a robot task prints none of robosuite's start-up messages; its other logs pass."""

from __future__ import annotations

import logging
import os
import subprocess
import sys
from pathlib import Path

import pytest

from tips_gym.tasks import robosuite_logs

ROOT = Path(__file__).resolve().parents[2]


def test_only_the_start_up_messages_are_dropped(caplog: pytest.LogCaptureFixture) -> None:
    robosuite_logs.quiet()
    robosuite_logs.quiet()  # once is enough: one filter
    logger = logging.getLogger(robosuite_logs.LOGGER)
    assert sum(isinstance(f, robosuite_logs._Unrelated) for f in logger.filters) == 1
    with caplog.at_level(logging.INFO, logger=robosuite_logs.LOGGER):
        logger.warning("No private macro file found!")
        logger.info("Loading controller configuration from: /x/default_iiwa.json")
        logger.warning("the joint limits were hit")
    assert [r.getMessage() for r in caplog.records] == ["the joint limits were hit"]


@pytest.mark.simulator
def test_making_a_robot_task_prints_no_robosuite_start_up_messages() -> None:
    pytest.importorskip("robosuite")
    env = {
        **os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
    }  # fmt: skip
    code = "import gymnasium as gym, tips_gym; gym.make('TIPS/IiwaReach-v0').reset(seed=0)"
    done = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, done.stderr[-2000:]
    assert "[robosuite" not in done.stdout + done.stderr, done.stdout + done.stderr
