"""The user study's protocol file: what it accepts and how it refuses."""

from __future__ import annotations

from pathlib import Path

import pytest

from tips_gym.study import protocol

GOOD = """
name = "pilot"
tasks = ["CartPole-v1", "TIPS/ReacherFixedTarget-v0"]
consent = "You may stop at any time."
seed = 4

[order]
scheme = "permutations"
seed = 2

[evaluation]
episodes = 3

[questionnaire]
tlx = true
weighting = false
[[questionnaire.likert]]
id = "confidence"
text = "I was confident."
points = 5

[[conditions]]
name = "tips"
method = "tips"
episodes = 4
practice_episodes = 1
overrides = { n_exploration_steps = 200 }
instructions = "Use the arrows."

[[conditions]]
name = "dcoach"
method = "dcoach"
stop = { patience = 2, max_episodes = 6 }
fps = 20

[simulated]
teacher_model = "oracle"
noise = { feedback_probability = [0.2, 0.9], delay = [0, 2], one_key = true }
"""


def test_a_full_protocol_is_read_into_its_settings(tmp_path: Path) -> None:
    path = tmp_path / "pilot.toml"
    path.write_text(GOOD)
    p = protocol.load(path)
    assert p.name == "pilot" and p.tasks == ("CartPole-v1", "TIPS/ReacherFixedTarget-v0")
    assert (p.order.scheme, p.order.seed, p.seed) == ("permutations", 2, 4)
    assert p.evaluation_episodes == 3 and p.consent.startswith("You may")
    tips, dcoach = p.conditions
    assert (tips.episodes, tips.practice_episodes, tips.stop) == (4, 1, None)
    assert tips.overrides == {"n_exploration_steps": 200}
    assert dcoach.stop == protocol.StopRule(patience=2, min_delta=0.02, max_episodes=6)
    assert dcoach.most_episodes == 6 and dcoach.fps == 20.0
    assert p.questionnaire.tlx and not p.questionnaire.weighting
    assert [i.id for i in p.questionnaire.likert] == ["confidence"]
    assert p.simulated.teacher_model == "oracle" and p.simulated.noise["delay"] == [0, 2]
    assert p.text == GOOD
    assert p.device == "keyboard" and p.countdown == 3.0
    pad = protocol.parse(GOOD + '[window]\ninput = "gamepad"\ncountdown = 0\n')
    assert (pad.device, pad.countdown) == ("gamepad", 0.0)


def _with(old: str, new: str) -> str:
    assert old in GOOD
    return GOOD.replace(old, new)


def test_a_protocol_may_choose_the_intention_teacher_with_a_competence() -> None:
    text = _with('teacher_model = "oracle"', 'teacher_model = "intention-0.5"')
    assert protocol.parse(text).simulated.teacher_model == "intention-0.5"


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("name = [", "not valid TOML"),
        (_with('name = "pilot"', 'name = "my study"'), "names a folder"),
        (_with('name = "pilot"', 'title = "x"'), r"unknown key\(s\) \['title'\]"),
        (_with('tasks = ["CartPole-v1", ', 'tasks = ["Nope-v0", '), "has no preset"),
        (_with('method = "dcoach"', 'method = "coach"'), "method must be one of"),
        (_with("episodes = 4\n", ""), "either episodes = N or a stop rule"),
        (_with("fps = 20", "episodes = 3"), "not both or neither"),
        (_with("n_exploration_steps", "n_explore"), r"unknown setting\(s\) \['n_explore'\]"),
        (_with('scheme = "permutations"', 'scheme = "random"'), "order.scheme must be one of"),
        (_with("episodes = 3\n", "episodes = -1\n"), "evaluation.episodes must be an integer"),
        (_with("patience = 2, max_episodes = 6", "patience = 6, max_episodes = 6"), "exceed"),
        (_with('name = "dcoach"', 'name = "tips"'), "condition names must differ"),
        (_with("points = 5", "points = 1"), r"likert\[0\]"),
        (_with('teacher_model = "oracle"', 'teacher_model = "human"'), "teacher_model"),
        (_with('teacher_model = "oracle"', 'teacher_model = "intention-2"'), "teacher_model"),
        (_with("delay = [0, 2]", "delay = [2, 0]"), "delay must be"),
        (_with("delay = [0, 2]", "lag = 1"), "unknown field 'lag'"),
        (_with("[0.2, 0.9]", "[0.2, 1.5]"), "probability"),
        (_with("weighting = false", "weighting = 1"), "true or false"),
        (GOOD + '[window]\ninput = "mouse"\n', "window.input must be one of"),
    ],
)
def test_bad_protocols_are_refused_naming_the_entry(text: str, message: str) -> None:
    with pytest.raises(protocol.ProtocolError, match=message):
        protocol.parse(text)


def test_an_unreadable_file_names_its_path(tmp_path: Path) -> None:
    with pytest.raises(protocol.ProtocolError, match="cannot read the protocol"):
        protocol.load(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("name = 3\ntasks = []\nconditions = []\n")
    with pytest.raises(protocol.ProtocolError, match=r"bad\.toml: name must be"):
        protocol.load(bad)


def test_simulated_participants_can_answer_a_reaction_time_late() -> None:
    from tips_gym.study import session

    text = GOOD.replace("delay = [0, 2]", "reaction_time = [0.2, 0.4], reaction_spread = 0.05")
    p = protocol.parse(text)
    drawn = [session.participant_noise(p, index) for index in range(5)]
    assert all(0.2 <= n.reaction_time <= 0.4 and n.reaction_spread == 0.05 for n in drawn)
    assert len({n.reaction_time for n in drawn}) == 5  # each participant its own
    both = GOOD.replace("delay = [0, 2]", "delay = 1, reaction_time = 0.3")
    with pytest.raises(protocol.ProtocolError, match="not both"):
        protocol.parse(both)
