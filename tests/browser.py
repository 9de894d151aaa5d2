"""Teach through the web page in a real headless Chromium, driven by Selenium.

Used by ``tests/runs/test_web_browser.py`` and ``tests/study/test_user_study_web.py``;
also a measuring tool::

    python tests/browser.py CartPole-v1 --fps 50
    python tests/browser.py CartPole-v1 --fps 10 --screenshot docs/images/web-page.png
    python tests/browser.py --questionnaire docs/images/web-questionnaire.png

prints the key-to-action latency that ``session.jsonl`` recorded for keys pressed in
the browser (from the browser's key event, the network included); ``--screenshot``
also saves the page while a key is held, ``--questionnaire`` only saves the page
showing a questionnaire.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import queue
import shutil
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import x11

from tips_gym.study.protocol import load

TIPS_GYM = str(Path(sys.executable).with_name("tips-gym"))
CHROMIUM = "/usr/bin/chromium"
CHROMEDRIVER = "/usr/bin/chromedriver"
#: What tips-gym prints before the page's URL.
_URL = " in a browser at "
#: Why browser tests skip where the browser is absent.
MISSING = "needs the Debian packages chromium and chromium-driver (apt-get install)"
#: Without these Chromium waits on network look-ups on a machine without internet.
FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--window-size=1000,720",
)


def available() -> bool:
    """Whether Chromium, its driver and Selenium are installed."""
    try:
        import selenium  # noqa: F401
    except ImportError:
        return False
    driver = shutil.which("chromedriver") or os.path.exists(CHROMEDRIVER)
    return os.path.exists(CHROMIUM) and bool(driver)


@contextlib.contextmanager
def chromium() -> Iterator[Any]:
    """A headless Chromium with a fresh profile, as a Selenium driver."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    with tempfile.TemporaryDirectory(prefix="tips-chromium-") as profile:
        options = webdriver.ChromeOptions()
        options.binary_location = CHROMIUM
        for flag in (*FLAGS, f"--user-data-dir={profile}"):
            options.add_argument(flag)
        options.set_capability("goog:loggingPrefs", {"browser": "ALL"})  # for console()
        driver = webdriver.Chrome(service=Service(shutil.which("chromedriver") or CHROMEDRIVER),
                                  options=options)  # fmt: skip
        try:
            yield driver
        finally:
            driver.quit()


@dataclass
class Session:
    """A ``tips-gym teach --ui web`` (or ``study run --ui web``) process, its URL and its
    output so far; ``run`` is the folder whose ``session.jsonl`` it writes."""

    run: Path
    process: subprocess.Popen[str]
    url: str = ""
    lines: list[str] = field(default_factory=list)
    _queue: queue.Queue[str] = field(default_factory=queue.Queue)

    def read(self, timeout: float) -> None:
        """Collect the process's output lines for up to ``timeout`` seconds (until the URL)."""
        end = time.monotonic() + timeout
        while time.monotonic() < end and not self.url:
            try:
                line = self._queue.get(timeout=0.1)
            except queue.Empty:
                if self.process.poll() is not None:
                    break
                continue
            self.lines.append(line)
            if _URL in line:
                self.url = line.split(_URL, 1)[1].strip()
        if not self.url:
            raise RuntimeError("tips-gym printed no URL:\n" + "".join(self.lines))

    def output(self, timeout: float = 120.0) -> str:
        """Wait for the process to end; all it printed."""
        self.process.wait(timeout=timeout)
        time.sleep(0.2)
        while not self._queue.empty():
            self.lines.append(self._queue.get())
        return "".join(self.lines)

    def trace(self) -> list[dict[str, Any]]:
        return x11.read_trace(self.run)

    def wait_for(self, event: str, timeout: float = 120.0, **match: Any) -> dict[str, Any]:
        return x11.wait_for(self.run, self.process, event, timeout, **match)


def start(run: Path, env_id: str, *extra: str) -> Session:
    """Run ``tips-gym teach ENV_ID --ui web`` into ``run``; return once it printed its URL."""
    return _launch(run, ["teach", env_id, "--ui", "web", "--out", str(run), "--quiet", *extra])


def start_study(protocol: Path, root: Path, participant: str, *extra: str) -> Session:
    """Run ``tips-gym study run PROTOCOL --participant ID --ui web``; once it printed its URL.

    The session's ``run`` is the participant's folder, ``ROOT/<study name>/<ID>``.
    """
    argv = ["study", "run", str(protocol), "--participant", participant, "--root", str(root),
            "--ui", "web", "--quiet", *extra]  # fmt: skip
    study = load(protocol).name
    return _launch(root / study / participant, argv)


def _launch(run: Path, arguments: list[str]) -> Session:
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONUNBUFFERED": "1"}
    env.pop("DISPLAY", None)
    argv = [TIPS_GYM, *arguments]
    process = subprocess.Popen(
        argv, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )
    session = Session(run, process)
    assert process.stdout is not None
    stdout = process.stdout

    def pump() -> None:
        for line in stdout:
            session._queue.put(line)

    threading.Thread(target=pump, daemon=True).start()
    session.read(timeout=120)
    return session


def frames(driver: Any) -> int:
    """How many frames the page has shown."""
    return int(driver.find_element("id", "frame").get_attribute("data-frames") or 0)


def page_state(driver: Any) -> str:
    """The page's state: connecting, connected, busy, lost, stalled, refused or ended."""
    return str(driver.find_element("id", "status").get_attribute("data-state"))


@contextlib.contextmanager
def questionnaire(answers: Path) -> Iterator[str]:
    """A questionnaire (the TLX and one Likert item) asked in a page this process serves.

    Yields the page's URL; the questionnaire saves to ``answers``. Esc on the page stops
    it; leaving the block waits for that.
    """
    from tips_gym.runs import tlx
    from tips_gym.runs.questionnaire import Questionnaire
    from tips_gym.runs.web.display import WebDisplay

    item = tlx.LikertItem("understood", "I understood what my keys did.", points=5)
    with WebDisplay(announce=lambda url: None, title="tips_gym: questionnaire") as display:
        asking = Questionnaire([item], display=display)
        thread = threading.Thread(target=asking.ask, args=(answers,), daemon=True)
        thread.start()
        yield display.url
        thread.join(timeout=30)
        assert not thread.is_alive(), "the questionnaire did not stop"


def questionnaire_screenshot(path: Path) -> None:
    """Save the page showing the questionnaire's first rating, moved on by a held Right."""
    from selenium.webdriver.common.keys import Keys

    with tempfile.TemporaryDirectory(prefix="tips-questionnaire-") as folder:
        with questionnaire(Path(folder) / "questionnaire.json") as url, chromium() as driver:
            driver.set_window_size(1000, 860)  # the whole frame and the help below it
            driver.get(url)
            wait_until(lambda: page_state(driver) == "connected", 30, "the connection")
            hold(driver, Keys.ARROW_RIGHT, 0.5)
            shown = frames(driver)
            time.sleep(1.0)  # the last rating's frame, and a ping with the round trip
            wait_until(lambda: frames(driver) >= shown, 10, "the rating's frame")
            path.parent.mkdir(parents=True, exist_ok=True)
            driver.save_screenshot(str(path))
            tap(driver, Keys.ESCAPE)


def console(driver: Any) -> list[str]:
    """The messages the page's console got since the last call (CSP violations among them)."""
    return [str(entry["message"]) for entry in driver.get_log("browser")]


def policy_violations(driver: Any) -> list[str]:
    """The console's messages since the last call that say the page broke its CSP."""
    return [message for message in console(driver) if "Content Security Policy" in message]


def wait_until(condition: Any, timeout: float = 30.0, what: str = "") -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if condition():
            return
        time.sleep(0.05)
    raise TimeoutError(f"timed out waiting for {what or condition}")


def tap(driver: Any, *keys: str) -> None:
    """Press and release each key (a Selenium ``Keys`` value or a character) on the page."""
    from selenium.webdriver.common.action_chains import ActionChains

    for key in keys:
        ActionChains(driver).key_down(key).key_up(key).perform()


def hold(driver: Any, key: str, seconds: float) -> None:
    """Hold ``key`` (a Selenium ``Keys`` value) for ``seconds`` on the page."""
    from selenium.webdriver.common.action_chains import ActionChains

    ActionChains(driver).key_down(key).perform()
    time.sleep(seconds)
    ActionChains(driver).key_up(key).perform()


def screenshot(driver: Any, key: str, path: Path) -> None:
    """Save the page as PNG while ``key`` is held (the overlay shows what it asks)."""
    from selenium.webdriver.common.action_chains import ActionChains

    wait_until(lambda: page_state(driver) == "connected", 30, "the connection")
    ActionChains(driver).key_down(key).perform()
    shown = frames(driver)
    wait_until(lambda: frames(driver) >= shown + 3, 30, "frames with the key held")
    path.parent.mkdir(parents=True, exist_ok=True)
    driver.save_screenshot(str(path))
    ActionChains(driver).key_up(key).perform()


def key_latencies(trace: list[dict[str, Any]]) -> list[float]:
    """Milliseconds from each browser key-down to the action it changed (``session.jsonl``)."""
    return [e["latency_ms"] for e in trace if e["event"] == "feedback"]


def main() -> None:
    from selenium.webdriver.common.keys import Keys

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("env_id", nargs="?", default="CartPole-v1")
    parser.add_argument("--fps", type=float, default=50.0)
    parser.add_argument("--presses", type=int, default=12)
    parser.add_argument("--out", default="runs/web-latency")
    parser.add_argument("--screenshot", metavar="PNG", help="save the page with a key held")
    parser.add_argument("--questionnaire", metavar="PNG",
                        help="only save the page showing the questionnaire")  # fmt: skip
    args = parser.parse_args()
    if args.questionnaire:
        questionnaire_screenshot(Path(args.questionnaire))
        return
    run = Path(args.out)
    if run.exists():
        shutil.rmtree(run)
    session = start(run, args.env_id, "--episodes", "1000", "--no-countdown", "--fps",
                    str(args.fps))  # fmt: skip
    with chromium() as driver:
        driver.get(session.url)
        session.wait_for("episode", episode=0, timeout=300)
        if args.screenshot:
            screenshot(driver, Keys.ARROW_RIGHT, Path(args.screenshot))
        for i in range(args.presses):
            time.sleep(0.15)
            hold(driver, Keys.ARROW_RIGHT if i % 2 else Keys.ARROW_LEFT, 0.1)
        hold(driver, Keys.ESCAPE, 0.05)
        print(session.output())
    values = key_latencies(session.trace())
    period = 1000 / args.fps
    print(
        f"key-to-action latency (network included) median {statistics.median(values):.1f} ms, "
        f"max {max(values):.1f} ms over {len(values)} presses; one period {period:.1f} ms"
    )


if __name__ == "__main__":
    main()
