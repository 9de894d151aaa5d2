"""End to end: `tips-gym teach --ui web` in a real headless Chromium, real key events."""

from __future__ import annotations

import json
import signal
import statistics
import subprocess
import time
from pathlib import Path

import browser
import pytest
import x11

from tips_gym import runs
from tips_gym.feedback.replay import read_log

pytestmark = [
    pytest.mark.browser,
    pytest.mark.skipif(not browser.available(), reason=browser.MISSING),
]


def test_held_arrow_keys_in_chromium_teach_cartpole_and_the_run_replays(tmp_path: Path) -> None:
    from selenium.webdriver.common.keys import Keys

    run = tmp_path / "web"
    session = browser.start(run, "CartPole-v1", "--episodes", "3", "--fps", "10",
                            "--countdown", "1")  # fmt: skip
    with browser.chromium() as driver:
        driver.get(session.url)
        browser.wait_until(lambda: browser.frames(driver) > 3, 120, "frames in the page")
        assert browser.policy_violations(driver) == []  # no inline style or script
        background = "return getComputedStyle(document.body).backgroundColor"
        assert driver.execute_script(background) == "rgb(24, 26, 31)"  # teach.css applied
        session.wait_for("episode", episode=0, timeout=300)
        session.wait_for("connection", connected=True)
        time.sleep(1.2)  # the countdown
        browser.hold(driver, Keys.ARROW_RIGHT, 0.35)
        time.sleep(0.25)
        browser.hold(driver, Keys.ARROW_LEFT, 0.35)
        browser.hold(driver, Keys.ESCAPE, 0.05)
        output = session.output()
        browser.wait_until(lambda: browser.page_state(driver) == "ended", 10, "the end")
    assert session.process.returncode == 0, output
    assert "key-to-action latency" in output

    trace = session.trace()
    keys = [(e["key"], e["down"]) for e in trace if e["event"] == "key"]
    assert keys == [("right", True), ("right", False), ("left", True), ("left", False)]
    log = read_log(run / runs.LOG)
    logged = {
        episode: {step: int(h[0]) for step, (h, _) in steps.items() if h.any()}
        for episode, steps in log["episodes"].items()
    }
    logged = {episode: steps for episode, steps in logged.items() if steps}
    assert logged == x11.expected_feedback(trace, log["ended"])  # as a window would record
    assert 1 in logged.get(0, {}).values()  # Right, held while episode 0 ran
    assert max(map(len, logged.values())) >= 2  # held: feedback on several steps

    replay = subprocess.run(
        [browser.TIPS_GYM, "replay", str(run), "--quiet"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert replay.returncode == 0, replay.stdout + replay.stderr
    assert "reproduces every metric" in replay.stdout


def test_a_lost_page_pauses_the_session_and_the_token_holder_resumes_it(tmp_path: Path) -> None:
    from selenium.webdriver.common.keys import Keys

    run = tmp_path / "web"
    session = browser.start(run, "CartPole-v1", "--episodes", "1000", "--fps", "5",
                            "--no-countdown")  # fmt: skip
    try:
        with browser.chromium() as driver, browser.chromium() as other:
            driver.get(session.url)
            session.wait_for("episode", episode=0, timeout=300)
            browser.wait_until(lambda: browser.page_state(driver) == "connected", 30)

            # A second browser: without the token no page, and no socket; with it, busy.
            other.get(session.url.split("?")[0])
            assert "needs its token" in other.find_element("tag name", "body").text
            opened = other.execute_async_script(
                "const done = arguments[0];"
                "const s = new WebSocket(location.href.replace('http', 'ws') + 'socket');"
                "s.onopen = () => done('opened'); s.onclose = () => done('refused');"
            )
            assert opened == "refused"
            other.get(session.url)
            browser.wait_until(lambda: browser.page_state(other) == "busy", 30)
            assert "Another teacher" in other.find_element("id", "status").text
            other.get("about:blank")  # it would take the session over once the first leaves

            # The server stops answering (SIGSTOP): the page says the session is paused.
            session.process.send_signal(signal.SIGSTOP)
            try:
                browser.wait_until(lambda: browser.page_state(driver) == "stalled", 10)
            finally:
                session.process.send_signal(signal.SIGCONT)
            browser.wait_until(lambda: browser.page_state(driver) == "connected", 10)
            # The session notes a stall, and the recovery, at its next look at the link,
            # which may come after the page hears the server again: wait past its stall
            # time until its last word is "connected".
            time.sleep(1.5)
            browser.wait_until(lambda: _connected(session), 10, "the session to see the page")

            # The page goes away mid-episode: the session waits where it was.
            left = time.time()
            driver.get("about:blank")
            lost = _connection(session, False, after=left)
            time.sleep(2.0)  # 10 steps at 5 a second, were it not paused
            driver.get(session.url)
            back = _connection(session, True, after=lost["t"])
            assert (back["episode"], back["step"]) == (lost["episode"], lost["step"])
            browser.wait_until(lambda: browser.page_state(driver) == "connected", 30)
            browser.wait_until(lambda: browser.frames(driver) > 0, 30, "frames again")
            # ... and teaches on: the next episode starts.
            session.wait_for("episode", episode=back["episode"] + 1, timeout=60)
            browser.hold(driver, Keys.ESCAPE, 0.05)
            output = session.output()
        assert session.process.returncode == 0, output
    finally:
        if session.process.poll() is None:
            session.process.kill()
            session.process.wait(timeout=60)


def test_key_to_action_latency_through_the_browser_is_within_one_period(tmp_path: Path) -> None:
    from selenium.webdriver.common.keys import Keys

    fps = 20.0
    run = tmp_path / "web"
    session = browser.start(run, "CartPole-v1", "--episodes", "1000", "--fps", str(fps),
                            "--no-countdown")  # fmt: skip
    with browser.chromium() as driver:
        driver.get(session.url)
        session.wait_for("episode", episode=0, timeout=300)
        browser.wait_until(lambda: browser.page_state(driver) == "connected", 30)
        for i in range(16):
            time.sleep(0.2)
            browser.hold(driver, Keys.ARROW_RIGHT if i % 2 else Keys.ARROW_LEFT, 0.12)
        browser.hold(driver, Keys.ESCAPE, 0.05)
        output = session.output()
    assert session.process.returncode == 0, output
    trace = session.trace()
    # Presses during an episode; one made while an episode ends waits for the next.
    during = [e["latency_ms"] for e in trace if e["event"] == "feedback" and e["step"] > 0]
    summary = next(e for e in trace if e["event"] == "summary")
    median = statistics.median(during)
    # The control period the session held: the target one unless the machine is too busy
    # to keep the pace (then a pygame window falls behind the same way).
    period = 1000 / min(fps, summary["held_fps"])
    print(
        f"browser key-to-action latency (network included): median {median:.1f} ms over "
        f"{len(during)} presses (max {max(during):.1f}); control period {period:.1f} ms "
        f"(target {1000 / fps:.0f}); round trip {summary['round_trip_ms']:.1f} ms"
    )
    assert len(during) >= 5
    assert summary["round_trip_ms"] is not None
    assert median <= period + 10


def _connected(session: browser.Session) -> bool:
    """Whether the session's last ``connection`` entry says the page is connected."""
    entries = [e for e in session.trace() if e["event"] == "connection"]
    return bool(entries) and entries[-1]["connected"]


def _connection(session: browser.Session, connected: bool, *, after: float) -> dict:
    """The first ``connection`` entry of ``session.jsonl`` after time ``after``."""
    end = time.monotonic() + 30
    while time.monotonic() < end:
        for entry in session.trace():
            if entry["event"] == "connection" and entry["connected"] == connected:
                if entry["t"] > after:
                    return entry
        time.sleep(0.05)
    raise TimeoutError(f"no connection entry with connected={connected} after {after}")


def test_a_key_held_on_the_questionnaire_in_chromium_moves_the_scale_on(tmp_path: Path) -> None:
    from selenium.webdriver.common.keys import Keys

    answers = tmp_path / "questionnaire.json"
    with browser.questionnaire(answers) as url, browser.chromium() as driver:
        driver.get(url)
        browser.wait_until(lambda: browser.page_state(driver) == "connected", 30, "connected")
        browser.hold(driver, Keys.ARROW_RIGHT, 0.6)  # the press and its repeats
        browser.tap(driver, Keys.ENTER, Keys.ARROW_RIGHT, Keys.ESCAPE)  # a press: one step
        assert browser.policy_violations(driver) == []
    ratings = json.loads(answers.read_text())["tlx"]["ratings"]
    assert ratings["physical"] == 50  # a tap sets the middle, no repeat
    assert 50 + 5 * 4 <= ratings["mental"] <= 100  # 0.4 s, then a step every 0.05 s


#: A gamepad for the page's Gamepad API: its left stick's x axis is set from the test.
_FAKE_PAD = """
window.fakePad = {connected: true, axes: [0, 0], buttons: []};
Object.defineProperty(navigator, "getGamepads", {value: () => [window.fakePad]});
"""


def test_a_gamepad_stick_at_the_browser_presses_the_coordinate_s_keys(tmp_path: Path) -> None:
    from selenium.webdriver.common.keys import Keys

    run = tmp_path / "web"
    session = browser.start(run, "CartPole-v1", "--episodes", "1000", "--fps", "10",
                            "--no-countdown")  # fmt: skip
    with browser.chromium() as driver:
        driver.get(session.url)
        driver.execute_script(_FAKE_PAD)
        session.wait_for("episode", episode=0, timeout=300)
        browser.wait_until(lambda: browser.page_state(driver) == "connected", 30)
        for x in (0.9, 0.0, 0.1, -0.9, 0.0):  # right, let go, inside the dead zone, left
            driver.execute_script(f"window.fakePad.axes = [{x}, 0];")
            time.sleep(0.5)
        browser.hold(driver, Keys.ESCAPE, 0.05)
        output = session.output()
    assert session.process.returncode == 0, output
    keys = [(e["key"], e["down"]) for e in session.trace() if e["event"] == "key"]
    assert keys == [("right", True), ("right", False), ("left", True), ("left", False)]
    log = read_log(run / runs.LOG)
    given = [int(h[0]) for steps in log["episodes"].values() for h, _ in steps.values() if h.any()]
    assert 1 in given and -1 in given  # both ways reached the feedback log
