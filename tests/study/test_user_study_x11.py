"""End to end: a two-condition, two-participant user study in real X windows, real keys.

Each participant goes through consent, instructions, practice, teaching, the result
screen and the questionnaire (NASA-TLX with the pairwise weighting and one Likert item)
with key events from xdotool. The first participant's session is killed in the middle
of a questionnaire and resumed; then ``tips-gym study report`` writes the page.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path
from typing import Any

import pytest
import x11

from tips_gym.runs import tlx
from tips_gym.study import counterbalance, session

pytestmark = [
    pytest.mark.window,
    pytest.mark.skipif(
        not x11.available(), reason="needs Xvfb and xdotool (apt-get install xvfb xdotool)"
    ),
]

PROTOCOL = """
name = "x11"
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
name = "teleop"
method = "teleop-action"
episodes = 1
practice_episodes = 1

[[conditions]]
name = "tips"
method = "tips"
episodes = 1
overrides = { n_exploration_steps = 100 }
"""


class Participant:
    """A ``tips-gym study run`` process on an X display, driven by xdotool."""

    def __init__(self, protocol: Path, root: Path, pid: str, display: str, *extra: str) -> None:
        self.folder = root / "x11" / pid
        self.display = display
        env = {**os.environ, "DISPLAY": display, "OMP_NUM_THREADS": "1"}
        env.pop("SDL_VIDEODRIVER", None)
        argv = [x11.TIPS_GYM, "study", "run", str(protocol), "--participant", pid,
                "--root", str(root), "--quiet", *extra]  # fmt: skip
        self.process = subprocess.Popen(
            argv, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
        )
        self.seen = 0  # trace lines already matched
        self.windows: set[Any] = set()

    def entries(self, path: Path) -> list[dict[str, Any]]:
        if not path.exists():
            return []
        return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]

    def wait(self, path: Path | None = None, timeout: float = 180, **match: Any) -> None:
        """Wait for a new trace entry of ``path`` (the participant's trace) with ``match``."""
        own = path is None
        path = path or self.folder / session.TRACE
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            entries = self.entries(path)
            self._focus(entries)
            start = self.seen if own else 0
            for i, entry in enumerate(entries[start:], start):
                if all(entry.get(k) == v for k, v in match.items()):
                    if own:
                        self.seen = i + 1
                    return
            if self.process.poll() is not None:
                output = self.process.stdout.read() if self.process.stdout else ""
                raise RuntimeError(f"exited ({self.process.returncode}) before {match}: {output}")
            time.sleep(0.05)
        raise TimeoutError(f"no {match} in {path}")

    def _focus(self, entries: list[dict[str, Any]]) -> None:
        """Move the pointer into the newest window (without a window manager, X gives
        the keyboard to the window under the pointer); closed ones are gone."""
        windows = [e["id"] for e in entries if e["event"] == "window"]
        if windows and windows[-1] not in self.windows:
            self.windows.add(windows[-1])
            env = {**os.environ, "DISPLAY": self.display}
            move = ["xdotool", "mousemove", "--window", str(windows[-1]), "100", "100"]
            subprocess.run(move, env=env, timeout=30, capture_output=True, check=False)

    def keys(self, *names: str) -> None:
        """Tap each key: press and release with no pause between them. With xdotool's
        default pause the window can read the press alone, then stall (a loaded
        machine) past its key-repeat delay before it reads the release: the key counts
        as held, and on a scale a held key moves on."""
        for name in names:
            env = {**os.environ, "DISPLAY": self.display}
            tap = ["xdotool", "key", "--delay", "0", name]
            subprocess.run(tap, check=True, env=env, timeout=30)
            time.sleep(0.05)

    def episode(self, run: Path) -> None:
        """End the run's next episode with Space once the window runs it."""
        self.wait(run / "session.jsonl", event="episode")
        self._focus(self.entries(run / "session.jsonl"))
        time.sleep(0.3)
        self.keys("space")

    def screen(self, name: str, **match: Any) -> None:
        """Wait for the screen, then for a visible window, and move the pointer into it."""
        self.wait(event="screen", screen=name, **match)
        env = {**os.environ, "DISPLAY": self.display}
        found = subprocess.run(
            ["xdotool", "search", "--sync", "--onlyvisible", "--class", "."],
            env=env, timeout=60, capture_output=True, text=True, check=True,
        )  # fmt: skip
        newest = found.stdout.split()[-1]
        move = ["xdotool", "mousemove", "--window", newest, "100", "100"]
        subprocess.run(move, env=env, timeout=30, capture_output=True, check=False)
        time.sleep(0.2)

    def go_on(self, key: str) -> None:
        """Press ``key`` on a screen until the session moves on (a press can land before
        the window takes the keyboard on a loaded machine); at most three times."""
        for _ in range(3):
            before = len(self.entries(self.folder / session.TRACE))
            self.keys(key)
            end = time.monotonic() + 10
            while time.monotonic() < end:
                if len(self.entries(self.folder / session.TRACE)) > before:
                    return
                time.sleep(0.05)
        raise TimeoutError(f"{key} did not move the session on")


def ratings_keys(value_steps: int) -> list[str]:
    """Keys that rate one TLX page 50 + 5 * value_steps and go on."""
    return ["Right"] * (1 + value_steps) + ["Return"]


def answer_questionnaire(p: Participant, block: str, start: int = 0) -> None:
    for index, key in enumerate(tlx.KEYS[start:], start):
        p.screen("questionnaire", block=block, page=f"tlx/{key}")
        p.keys(*ratings_keys(index))
    for n in range(tlx.PAIRS):
        p.screen("questionnaire", block=block, page=f"pair/{n}")
        p.keys("Left")
    p.screen("questionnaire", block=block, page="likert/understood")
    p.keys("Right", "Return")
    p.screen("questionnaire", block=block, page="summary")
    p.keys("Return")


def run_block(p: Participant, block: str, practice: bool) -> None:
    p.screen("instructions", block=block)
    p.go_on("Return")
    if practice:
        p.episode(p.folder / "practice" / block)
    p.episode(p.folder / block)
    p.screen("result", block=block)
    p.go_on("Return")


def test_a_user_study_runs_is_killed_resumes_and_is_reported(tmp_path: Path) -> None:
    protocol, root = tmp_path / "x11.toml", tmp_path / "studies"
    protocol.write_text(PROTOCOL)
    orders = counterbalance.orders("latin-square", ["teleop", "tips"], seed=0, participants=2)
    with x11.xvfb() as display:
        first = Participant(protocol, root, "P01", display)
        first.screen("consent")
        first.go_on("y")
        block = orders[0][0]
        run_block(first, block, practice=block == "teleop")
        for index, key in enumerate(tlx.KEYS[:3]):  # three answers, then the power goes
            first.screen("questionnaire", block=block, page=f"tlx/{key}")
            first.keys(*ratings_keys(index))
        first.screen("questionnaire", block=block, page=f"tlx/{tlx.KEYS[3]}")
        first.process.send_signal(signal.SIGKILL)
        first.process.wait(timeout=30)
        saved = json.loads((first.folder / block / session.QUESTIONNAIRE).read_text())
        assert saved["tlx"]["ratings"] == {"mental": 50, "physical": 55, "temporal": 60}

        again = Participant(protocol, root, "P01", display, "--resume")
        again.seen = first.seen
        answer_questionnaire(again, block, start=3)  # it starts at the first unanswered page
        second = orders[0][1]
        run_block(again, second, practice=second == "teleop")
        answer_questionnaire(again, second)
        again.screen("end")
        again.keys("Return")
        assert again.process.wait(timeout=60) == 0

        other = Participant(protocol, root, "P02", display)
        other.screen("consent")
        other.go_on("y")
        for block in orders[1]:
            run_block(other, block, practice=block == "teleop")
            answer_questionnaire(other, block)
        other.screen("end")
        other.keys("Return")
        assert other.process.wait(timeout=60) == 0

    assignments = json.loads((root / "x11" / session.ASSIGNMENTS).read_text())["participants"]
    assert [assignments[p]["order"] for p in ("P01", "P02")] == orders
    for pid in ("P01", "P02"):
        state = json.loads((root / "x11" / pid / session.PARTICIPANT).read_text())
        assert state["consent"] is not None
        assert [b["phase"] for b in state["blocks"]] == ["done", "done"]
        for block in ("teleop", "tips"):
            answers = json.loads((root / "x11" / pid / block / session.QUESTIONNAIRE).read_text())
            assert answers["complete"] and answers["finished"]
            assert answers["tlx"]["ratings"] == {k: 50 + 5 * i for i, k in enumerate(tlx.KEYS)}
            assert sum(answers["tlx"]["weights"].values()) == 15
            assert answers["likert"] == {"understood": 3}
    report = subprocess.run(
        [x11.TIPS_GYM, "study", "report", str(root / "x11")],
        capture_output=True, text=True, timeout=300,
        env={**os.environ, "MPLBACKEND": "Agg"},
    )  # fmt: skip
    assert report.returncode == 0, report.stdout + report.stderr
    page = (root / "x11" / "report" / "report.md").read_text()
    assert "P01" in page and "P02" in page and "teleop" in page and "tips" in page
    raw = sum(50 + 5 * i for i in range(6)) / 6
    assert f"{raw:.1f}" in page
