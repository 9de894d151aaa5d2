"""Teach in a real window on a real X server (Xvfb) with real key events (xdotool).

Used by ``test_keyboard_x11.py``; also a measuring tool::

    python tests/x11.py CartPole-v1 --fps 50
    python tests/x11.py TIPS/IiwaFishing-v0 --fps 10

prints the frame rate the window held and the latency from each key event sent by
xdotool to the step that executed the substituted action.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import random
import shutil
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

TIPS_GYM = str(Path(sys.executable).with_name("tips-gym"))


def available() -> bool:
    """Whether Xvfb and xdotool are installed."""
    return bool(shutil.which("Xvfb") and shutil.which("xdotool"))


@contextlib.contextmanager
def xvfb() -> Iterator[str]:
    """Start Xvfb on a free display; yield its name (``:N``)."""
    read, write = os.pipe()
    server = subprocess.Popen(
        ["Xvfb", "-displayfd", str(write), "-screen", "0", "1280x800x24", "-nolisten", "tcp"],
        pass_fds=(write,),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    os.close(write)
    try:
        with os.fdopen(read) as handle:
            number = handle.readline().strip()
        if not number:
            raise RuntimeError("Xvfb did not start")
        yield f":{number}"
    finally:
        server.terminate()
        try:
            server.wait(timeout=10)
        except subprocess.TimeoutExpired:
            server.kill()
            server.wait()


@dataclass
class Session:
    """A ``tips-gym teach --feedback keyboard`` process and what was sent to it."""

    run: Path
    process: subprocess.Popen[str]
    display: str
    sent: list[tuple[float, str, bool]] = field(default_factory=list)
    delivered: list[float] = field(default_factory=list)

    def trace(self) -> list[dict[str, Any]]:
        return read_trace(self.run)

    def wait_for(self, event: str, timeout: float = 120.0, **match: Any) -> dict[str, Any]:
        return wait_for(self.run, self.process, event, timeout, **match)

    def xdotool(self, *args: str) -> None:
        subprocess.run(["xdotool", *args], check=True, env=self._env(), timeout=30)

    def press(self, key: str, seconds: float) -> None:
        """Hold ``key`` (an X keysym such as ``Right``) for ``seconds``.

        ``sent`` gets the time each event was sent (before xdotool started) and
        ``delivered`` the time xdotool returned, when the X server has it.
        """
        for down in (True, False):
            self.sent.append((time.time(), key.lower(), down))
            self.xdotool("keydown" if down else "keyup", key)
            self.delivered.append(time.time())
            if down:
                time.sleep(seconds)

    def _env(self) -> dict[str, str]:
        return {**os.environ, "DISPLAY": self.display}


def read_trace(run: Path) -> list[dict[str, Any]]:
    """The entries of ``run``'s ``session.jsonl`` so far."""
    path = run / "session.jsonl"
    if not path.exists():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def wait_for(
    run: Path, process: subprocess.Popen[str], event: str, timeout: float = 120.0, **match: Any
) -> dict[str, Any]:
    """The first ``event`` entry of ``run``'s trace with the ``match`` fields, once written."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        for entry in read_trace(run):
            if entry["event"] == event and all(entry.get(k) == v for k, v in match.items()):
                return entry
        if process.poll() is not None:
            raise RuntimeError(f"tips-gym exited ({process.returncode}) before {event}")
        time.sleep(0.05)
    raise TimeoutError(f"no {event} {match} in {run / 'session.jsonl'}")


def start(run: Path, display: str, env_id: str, *extra: str) -> Session:
    """Run ``tips-gym teach ENV_ID --feedback keyboard`` into ``run`` on ``display``."""
    env = {**os.environ, "DISPLAY": display, "OMP_NUM_THREADS": "1"}
    env.pop("SDL_VIDEODRIVER", None)
    argv = [TIPS_GYM, "teach", env_id, "--feedback", "keyboard", "--out", str(run), "--quiet"]
    process = subprocess.Popen(
        [*argv, *extra], env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )
    session = Session(run, process, display)
    window = session.wait_for("window")
    session.xdotool("mousemove", "--window", str(window["id"]), "100", "100")
    return session


def expected_feedback(trace: list[dict[str, Any]], lengths: dict[int, int]) -> dict[int, dict]:
    """Per episode and step, the sign the held arrow keys ask for, from the window's trace.

    A key event reached the step the trace names: pumped before that step ran. A key
    pressed and released before the same step counts for that step (a tap).
    """
    sign = {"right": 1, "left": -1}
    events = [e for e in trace if e["event"] == "key" and e["key"] in sign]
    out: dict[int, dict[int, int]] = {}
    held: set[str] = set()
    index = 0
    for episode in sorted(lengths):
        for step in range(lengths[episode]):
            tapped: list[str] = []
            while index < len(events) and (events[index]["episode"], events[index]["step"]) <= (
                episode,
                step,
            ):
                event = events[index]
                if event["down"]:
                    held.add(event["key"])
                    tapped.append(event["key"])
                else:
                    held.discard(event["key"])
                index += 1
            value = sum(sign[k] for k in held) if held else (sign[tapped[-1]] if tapped else 0)
            if value:
                out.setdefault(episode, {})[step] = value
    return out


def latencies(session: Session) -> dict[str, list[float]]:
    """Milliseconds from sending each key-down to the window seeing it, and to the action.

    Measured from the moment xdotool was started, so each value includes xdotool's own
    start-up: an upper bound. The action is the step that executed the press's first
    substituted action; presses that arrived between episodes (while the model trains
    and the countdown runs) have no step to reach and are left out of that column.
    """
    trace = session.trace()
    keys = [e for e in trace if e["event"] == "key"]
    seen, acted = [], []
    for event, (sent, _, _) in zip(keys, session.sent, strict=False):
        if not event["down"]:
            continue
        seen.append(1000 * (event["t"] - sent))
        reached = [
            e for e in trace
            if e["event"] == "feedback" and e["t"] >= event["t"]
            and (e["episode"], e["step"]) == (event["episode"], event["step"])
        ]  # fmt: skip
        if reached and event["step"] > 0:
            acted.append(1000 * (reached[0]["t"] - sent))
    return {"to_window": seen, "to_action": acted}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("env_id")
    parser.add_argument("--fps", type=float, default=None)
    parser.add_argument("--presses", type=int, default=10)
    parser.add_argument("--out", default="runs/x11-latency")
    args = parser.parse_args()
    run = Path(args.out)
    if run.exists():
        shutil.rmtree(run)
    extra = ["--episodes", "1000", "--no-countdown"]
    if args.fps is not None:
        extra += ["--fps", str(args.fps)]
    with xvfb() as display:
        session = start(run, display, args.env_id, *extra)
        session.wait_for("episode", episode=0)
        rng = random.Random(0)
        for i in range(args.presses):
            time.sleep(rng.uniform(0.05, 0.3))
            session.press("Right" if i % 2 else "Left", rng.uniform(0.1, 0.3))
        session.xdotool("key", "Escape")
        output, _ = session.process.communicate(timeout=120)
    print(output)
    measured = latencies(session)
    for name, values in measured.items():
        values = sorted(values)
        if values:
            print(
                f"key-down {name.replace('_', ' ')}: median {values[len(values) // 2]:.1f} ms, "
                f"max {values[-1]:.1f} ms over {len(values)} presses"
            )


if __name__ == "__main__":
    main()
