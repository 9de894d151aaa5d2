"""End to end: a participant's whole session in headless Chromium (`study run --ui web`).

Consent, instructions, a TIPS block taught with held keys, the result screen and the
questionnaire (the six NASA-TLX ratings, the 15 comparisons, a Likert item, the summary)
answered by keys in the browser, then ``study report`` reads the answers.
"""

from __future__ import annotations

import itertools
import json
import signal
import time
from pathlib import Path
from typing import Any

import browser
import pytest
import x11

from tips_gym.runs import tlx
from tips_gym.study import session, user_report

pytestmark = [
    pytest.mark.browser,
    pytest.mark.skipif(not browser.available(), reason=browser.MISSING),
]

PROTOCOL = """
name = "web"
tasks = ["CartPole-v1"]
consent = "Press Y to agree."

[window]
countdown = 0

[evaluation]
episodes = 1

[questionnaire]
tlx = true
weighting = true
[[questionnaire.likert]]
id = "understood"
text = "I understood what my keys did."
points = 5

[[conditions]]
name = "tips"
method = "tips"
episodes = 1
fps = 5
overrides = { n_exploration_steps = 100 }
"""


def _screen(participant: browser.Session, name: str, after: int = 0, **match: Any) -> None:
    """Wait for the screen ``name``, shown after the trace's first ``after`` entries."""
    end = time.monotonic() + 180
    want = {"event": "screen", "screen": name, **match}
    while not any(want.items() <= e.items() for e in participant.trace()[after:]):
        assert participant.process.poll() is None, f"tips-gym exited before {want}"
        assert time.monotonic() < end, f"no {want} in {participant.run}"
        time.sleep(0.05)


def _answer_questionnaire(
    driver: Any, participant: browser.Session, start: int = 0, after: int = 0
) -> None:
    from selenium.webdriver.common.keys import Keys

    for index, key in enumerate(tlx.KEYS[start:], start):  # 50, 55, ... by Right presses
        _screen(participant, "questionnaire", after, page=f"tlx/{key}")
        browser.tap(driver, *[Keys.ARROW_RIGHT] * (1 + index), Keys.ENTER)
    for n in range(tlx.PAIRS):  # Left, then 1 and 2 in turn
        _screen(participant, "questionnaire", after, page=f"pair/{n}")
        browser.tap(driver, (Keys.ARROW_LEFT, "1", "2")[n % 3])
    _screen(participant, "questionnaire", after, page="likert/understood")
    browser.tap(driver, Keys.END, Keys.HOME, "4", Keys.ENTER)
    _screen(participant, "questionnaire", after, page="summary")
    browser.tap(driver, Keys.ENTER)


def _teach_one_episode(driver: Any, participant: browser.Session) -> None:
    """From the consent to the block's questionnaire, with Right held in the episode."""
    from selenium.webdriver.common.keys import Keys

    run = participant.run / "tips"
    _screen(participant, "consent")
    browser.wait_until(lambda: browser.frames(driver) >= 1, 60, "the consent in the page")
    browser.tap(driver, "y")
    _screen(participant, "instructions")
    browser.tap(driver, Keys.ENTER)
    x11.wait_for(run, participant.process, "episode", timeout=300, episode=0)
    x11.wait_for(run, participant.process, "connection", connected=True)
    browser.hold(driver, Keys.ARROW_RIGHT, 0.5)
    browser.hold(driver, Keys.ARROW_LEFT, 0.5)
    browser.tap(driver, Keys.SPACE)  # the episode ends
    _screen(participant, "result")
    browser.tap(driver, Keys.ENTER)


def test_a_participant_passes_consent_teaches_and_answers_the_questionnaire_in_chromium(
    tmp_path: Path,
) -> None:
    from selenium.webdriver.common.keys import Keys

    protocol, root = tmp_path / "web.toml", tmp_path / "studies"
    protocol.write_text(PROTOCOL)
    participant = browser.start_study(protocol, root, "P01")
    run = participant.run / "tips"
    with browser.chromium() as driver:
        driver.get(participant.url)
        _teach_one_episode(driver, participant)
        _answer_questionnaire(driver, participant)
        _screen(participant, "end")
        browser.tap(driver, Keys.ENTER)
        output = participant.output(timeout=120)
        browser.wait_until(lambda: browser.page_state(driver) == "ended", 10, "the end")
        assert browser.policy_violations(driver) == []  # from the consent to the end
    assert participant.process.returncode == 0, output

    traced = x11.read_trace(participant.run)  # the participant's own trace: the screens'
    assert [e["ui"] for e in traced if e["event"] == "window"] == ["web"]
    connected = [e["connected"] for e in traced if e["event"] == "connection"]
    assert True in connected  # the first screen may come before the page connects
    assert all(a != b for a, b in itertools.pairwise(connected))  # changes only
    shown = [e["screen"] for e in traced if e["event"] == "screen"]
    assert shown[:2] == ["consent", "instructions"] and shown[-1] == "end"
    taught = [e for e in x11.read_trace(run) if e["event"] == "key"]
    assert ("right", True) in [(e["key"], e["down"]) for e in taught]  # held in the page
    state = json.loads((participant.run / session.PARTICIPANT).read_text())
    assert state["consent"] is not None and state["blocks"][0]["phase"] == "done"
    answers = json.loads((run / session.QUESTIONNAIRE).read_text())
    assert tlx.check_answers(answers, [tlx.LikertItem.from_dict(ITEM)]) == answers
    assert answers["complete"] and answers["finished"]
    assert answers["tlx"]["ratings"] == {k: 50 + 5 * i for i, k in enumerate(tlx.KEYS)}
    assert len(answers["tlx"]["pairs"]) == tlx.PAIRS
    assert sum(answers["tlx"]["weights"].values()) == tlx.PAIRS
    assert answers["likert"] == {"understood": 4}

    built = user_report.build(root / "web")
    assert built["participants"] == 1 and built["incomplete"] == 0
    page = Path(built["page"]).read_text()
    assert f"{sum(50 + 5 * i for i in range(6)) / 6:.1f}" in page  # the raw TLX


ITEM = {"id": "understood", "text": "I understood what my keys did.", "points": 5}


def test_a_web_session_killed_on_the_questionnaire_resumes_at_its_first_unanswered_page(
    tmp_path: Path,
) -> None:
    from selenium.webdriver.common.keys import Keys

    protocol, root = tmp_path / "web.toml", tmp_path / "studies"
    protocol.write_text(PROTOCOL)
    first = browser.start_study(protocol, root, "P01")
    answers = first.run / "tips" / session.QUESTIONNAIRE
    with browser.chromium() as driver:
        driver.get(first.url)
        _teach_one_episode(driver, first)
        for index, key in enumerate(tlx.KEYS[:2]):  # two answers, then the session is killed
            _screen(first, "questionnaire", page=f"tlx/{key}")
            browser.tap(driver, *[Keys.ARROW_RIGHT] * (1 + index), Keys.ENTER)
        _screen(first, "questionnaire", page=f"tlx/{tlx.KEYS[2]}")
        first.process.send_signal(signal.SIGTERM)
        first.process.wait(timeout=30)
        browser.wait_until(lambda: browser.page_state(driver) == "lost", 10, "the page lost")
    assert json.loads(answers.read_text())["tlx"]["ratings"] == {"mental": 50, "physical": 55}

    before = len(first.trace())
    again = browser.start_study(protocol, root, "P01", "--resume")
    assert again.url != first.url  # a new token
    with browser.chromium() as driver:
        driver.get(again.url)
        _answer_questionnaire(driver, again, start=2, after=before)
        _screen(again, "end", before)
        browser.tap(driver, Keys.ENTER)
        output = again.output(timeout=120)
    assert again.process.returncode == 0, output

    resumed = again.trace()[before:]
    shown = [(e["screen"], e.get("page")) for e in resumed if e["event"] == "screen"]
    assert shown[0] == ("questionnaire", "tlx/temporal")  # no consent, no teaching again
    assert ("instructions", None) not in shown and ("consent", None) not in shown
    assert [e["ui"] for e in resumed if e["event"] == "window"] == ["web"]
    saved = json.loads(answers.read_text())
    assert saved["complete"] and saved["finished"]
    assert saved["tlx"]["ratings"] == {k: 50 + 5 * i for i, k in enumerate(tlx.KEYS)}
    state = json.loads((again.run / session.PARTICIPANT).read_text())
    assert state["blocks"][0]["phase"] == "done"
    episodes = [e for e in x11.read_trace(again.run / "tips") if e["event"] == "episode"]
    assert [e["episode"] for e in episodes] == [0]  # the block was not taught twice
