"""A participant's session: orders, phases, run folders, stopping and resuming."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from tips_gym.runs.folder import MetricsFile
from tips_gym.study import counterbalance, protocol, session

PROTOCOL = """
name = "sim"
tasks = ["CartPole-v1"]
seed = 3

[evaluation]
episodes = 2

[[conditions]]
name = "tips"
method = "tips"
episodes = 2
practice_episodes = 1
overrides = { n_exploration_steps = 100 }

[[conditions]]
name = "teleop"
method = "teleop-action"
episodes = 2

[simulated]
teacher_model = "fair"
noise = { feedback_probability = [0.3, 0.9], wrong_sign_probability = [0.0, 0.2], delay = [0, 2] }
"""


@pytest.fixture
def protocol_file(tmp_path: Path) -> Path:
    path = tmp_path / "sim.toml"
    path.write_text(PROTOCOL)
    return path


def state(folder: Path) -> dict[str, Any]:
    return json.loads((folder / session.PARTICIPANT).read_text())


def test_simulated_participants_follow_their_orders_into_run_folders(
    protocol_file: Path, tmp_path: Path
) -> None:
    root = tmp_path / "studies"
    folders = session.simulate(protocol_file, 2, root=root)
    assert [f.name for f in folders] == ["S01", "S02"]
    expected = counterbalance.orders("latin-square", ["tips", "teleop"], seed=0, participants=2)
    noises = []
    for folder, order in zip(folders, expected, strict=True):
        s = state(folder)
        assert s["order"] == order and s["simulated"] is True
        assert [b["condition"] for b in s["blocks"]] == order
        assert all(b["phase"] == "done" for b in s["blocks"])
        noises.append(s["noise"])
        tips = json.loads((folder / "tips" / "config.json").read_text())
        assert tips["noise"] == s["noise"] and tips["teacher_model"] == "fair"
        assert json.loads((folder / "teleop" / "config.json").read_text())["teacher_model"] == (
            "oracle"
        )  # the action demonstrator has only the oracle
        assert len(MetricsFile.read(folder / "tips" / "metrics.csv")) == 2
        assert len(MetricsFile.read(folder / "practice" / "tips" / "metrics.csv")) == 1
        evaluation = json.loads((folder / "tips" / session.EVALUATION).read_text())
        assert evaluation["source"] == "policy" and evaluation["episodes"] == 2
        teleop = json.loads((folder / "teleop" / session.EVALUATION).read_text())
        rows = MetricsFile.read(folder / "teleop" / "metrics.csv")
        assert teleop["source"] == "teleoperation"
        assert teleop["returns"] == [float(r["return"]) for r in rows]
        assert not (folder / "tips" / session.QUESTIONNAIRE).exists()
    assert noises[0] != noises[1]  # each participant draws its own noise
    assert 0.3 <= noises[0]["feedback_probability"] <= 0.9
    assert (root / "sim" / "protocol.toml").read_text() == PROTOCOL


def test_a_session_stopped_mid_way_resumes_without_teaching_again(
    protocol_file: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    root = tmp_path / "studies"
    real = session.evaluation
    calls = []

    def crash(*args: Any, **kwargs: Any) -> dict[str, Any]:
        calls.append(args[0])
        if len(calls) == 2:
            raise KeyboardInterrupt  # the power goes in the second block's evaluation
        return real(*args, **kwargs)

    monkeypatch.setattr(session, "evaluation", crash)
    with pytest.raises(KeyboardInterrupt):
        session.run_participant(protocol_file, "S01", root=root, simulated=True, quiet=True)
    folder = root / "sim" / "S01"
    first, second = state(folder)["blocks"]
    assert (first["phase"], second["phase"]) == ("done", "evaluation")
    taught = (folder / second["path"] / "metrics.csv").read_text()
    with pytest.raises(ValueError, match=r"already has a session.*--resume"):
        session.run_participant(protocol_file, "S01", root=root, simulated=True)
    with pytest.raises(ValueError, match="is simulated"):
        session.run_participant(protocol_file, "S01", root=root, resume=True)
    session.run_participant(protocol_file, "S01", root=root, simulated=True, resume=True)
    assert [b["phase"] for b in state(folder)["blocks"]] == ["done", "done"]
    assert (folder / second["path"] / "metrics.csv").read_text() == taught  # not taught again
    assert (folder / second["path"] / session.EVALUATION).exists()


def test_refusals_name_the_problem(protocol_file: Path, tmp_path: Path) -> None:
    root = tmp_path / "studies"
    with pytest.raises(ValueError, match="never a name"):
        session.assign(protocol.load(protocol_file), root, "Jane Doe")
    with pytest.raises(ValueError, match=r"no session .* to resume"):
        session.run_participant(protocol_file, "S09", root=root, simulated=True, resume=True)
    session.assign(protocol.load(protocol_file), root, "S01")
    changed = tmp_path / "changed.toml"
    changed.write_text(PROTOCOL.replace("episodes = 2\npractice", "episodes = 3\npractice"))
    with pytest.raises(ValueError, match="started with another protocol"):
        session.assign(protocol.load(changed), root, "S02")
    (root / "sim" / session.ASSIGNMENTS).write_text("{")
    with pytest.raises(ValueError, match=r"assignments\.json cannot be read as JSON"):
        session.assign(protocol.load(protocol_file), root, "S02")


def test_the_stop_rule_stops_after_patience_episodes_without_a_new_best() -> None:
    rule = protocol.StopRule(patience=2, min_delta=0.05, max_episodes=10)
    stop = session.NoImprovement(rule)
    answers = [stop.on_episode(None, {"normalised_return": r}) for r in (0.2, 0.5, 0.52, 0.6)]
    assert answers == [True, True, True, True]  # 0.52 is within min_delta, 0.6 is a new best
    assert stop.on_episode(None, {"normalised_return": 0.61}) is True
    assert stop.on_episode(None, {"normalised_return": 0.3}) is False
    again = session.NoImprovement(rule, [{"normalised_return": r} for r in (0.2, 0.2, 0.2)])
    assert again.stopped  # a resumed run continues the count


def test_participant_noise_is_drawn_within_the_ranges_and_seeded(protocol_file: Path) -> None:
    p = protocol.load(protocol_file)
    drawn = [session.participant_noise(p, i) for i in range(20)]
    assert drawn[3] == session.participant_noise(p, 3)
    assert {n.delay for n in drawn} == {0, 1, 2}
    assert all(0.0 <= n.wrong_sign_probability <= 0.2 for n in drawn)
