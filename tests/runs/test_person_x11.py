"""A person who sees only the screen teaches CartPole through `tips-gym teach --feedback keyboard`.

The scripted person (``tests/person_x11.py``) reads the pole from screenshots of the
window on a real X server (Xvfb), never from the env, and sends real key events with
xdotool 300 ms after the frame it judged, at the window's default pace for people.
"""

from __future__ import annotations

import json
import statistics
from pathlib import Path

import person_x11
import pytest
import x11

from tips_gym import presets, runs
from tips_gym.runs.window import TRACE

pytestmark = [
    pytest.mark.window,
    pytest.mark.slow,
    pytest.mark.skipif(
        not x11.available(), reason="needs the Debian packages xvfb and xdotool (apt-get install)"
    ),
]

#: Teaching episodes, each run to its end (500 steps, 50 s at the pace for people, once
#: the pole stays up): the policy alone is judged over 500 steps, so it is taught over
#: 500. With episodes ended at 30 s (Space, 305 steps), a clean-clone run of the suite
#: balanced every taught episode and the policy alone then scored 314.
EPISODES = 8
EPISODE_SECONDS = None


def test_a_person_who_sees_only_pixels_teaches_cartpole_to_balance(tmp_path: Path) -> None:
    run = tmp_path / "person"
    with x11.xvfb() as display:
        lesson = person_x11.teach(
            run, display, EPISODES, "--countdown", "1",
            episode_seconds=EPISODE_SECONDS, timeout=600,
        )  # fmt: skip
    assert lesson.returncode == 0, lesson.output
    trace = [json.loads(line) for line in (run / TRACE).read_text().splitlines()]
    paces = [e["fps"] for e in trace if e["event"] == "pace"]
    assert paces == [presets.get("CartPole-v1").people_fps]  # the default pace, kept
    assert lesson.frames_judged > 100
    reaction = statistics.median(lesson.reaction_ms)
    assert 300 <= reaction < 400, lesson.reaction_ms  # keys 300 ms after the frame seen
    result = runs.evaluate(run, episodes=10)
    print(
        f"taught {EPISODES} episodes in {lesson.seconds:.0f} s, {lesson.frames_judged} frames "
        f"judged, {len(lesson.keys)} key events, reaction median {reaction:.0f} ms; the policy "
        f"alone: {result['return_mean']:.1f} ± {result['return_std']:.1f}"
    )
    assert result["return_mean"] >= 475, lesson.output
