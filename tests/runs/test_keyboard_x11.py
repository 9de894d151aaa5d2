"""End to end: `tips-gym teach --feedback keyboard` in a real X window, real key presses."""

from __future__ import annotations

import csv
import subprocess
import time
from pathlib import Path

import pytest
import torch
import x11

from tips_gym import presets, runs
from tips_gym.core.checkpoint import load_checkpoint
from tips_gym.core.protocol import NoFeedback
from tips_gym.feedback.replay import read_log

pytestmark = [
    pytest.mark.window,
    pytest.mark.skipif(not x11.available(), reason="needs Xvfb and xdotool"),
]


def test_arrow_keys_in_a_real_window_teach_and_the_run_replays(tmp_path: Path) -> None:
    run = tmp_path / "keyboard"
    # 10 steps a second, so that each press spans a few steps of an episode.
    with x11.xvfb() as display:
        session = x11.start(
            run, display, "CartPole-v1", "--episodes", "3", "--fps", "10", "--countdown", "1"
        )
        session.wait_for("episode", episode=0)
        time.sleep(1.2)  # the countdown
        session.press("Right", 0.35)
        time.sleep(0.25)
        session.press("Left", 0.35)
        session.xdotool("key", "Escape")
        output, _ = session.process.communicate(timeout=120)
    assert session.process.returncode == 0, output
    assert "key-to-action latency" in output

    trace = session.trace()
    keys = [(e["key"], e["down"]) for e in trace if e["event"] == "key"]
    assert keys == [(key, down) for _, key, down in session.sent]  # every press arrived
    arrivals = [e["t"] for e in trace if e["event"] == "key"]
    assert all(seen >= sent for seen, (sent, _, _) in zip(arrivals, session.sent, strict=True))

    log = read_log(run / runs.LOG)
    logged = {
        episode: {step: int(h[0]) for step, (h, _) in steps.items() if h.any()}
        for episode, steps in log["episodes"].items()
    }
    logged = {episode: steps for episode, steps in logged.items() if steps}
    assert logged == x11.expected_feedback(trace, log["ended"])
    assert 1 in logged.get(0, {}).values()  # Right, held while episode 0 ran

    with (run / runs.METRICS_FILE).open(newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert sum(int(r["feedback_steps"]) for r in rows) == sum(map(len, logged.values()))
    assert any(e["event"] == "feedback" and e["substituted"] for e in trace)

    # The policy learnt: its parameters moved away from their seeded initial values.
    untaught = presets.make_wrapper("CartPole-v1", seed=0, feedback=NoFeedback(1), progress=False)
    taught = load_checkpoint(run / runs.CHECKPOINT)["policy"]["state"]
    changed = [
        name
        for name, value in untaught.policy.state_dict().items()
        if "normaliser" not in name and not torch.equal(value, taught[name])
    ]
    assert changed

    replay = subprocess.run(
        [x11.TIPS_GYM, "replay", str(run), "--quiet"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert replay.returncode == 0, replay.stdout + replay.stderr
    assert "reproduces every metric" in replay.stdout
