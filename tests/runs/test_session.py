"""The teaching window, headless (SDL's dummy driver), with posted key events."""

from __future__ import annotations

import csv
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pygame
import pytest
from windows import Schedule, ScheduledWindow, key

from tips_gym import presets, runs
from tips_gym.core.credit import ReactionTime
from tips_gym.core.protocol import Control, NoFeedback
from tips_gym.feedback.keyboard import KeyboardFeedback
from tips_gym.feedback.replay import read_log
from tips_gym.runs.window import TRACE, TeachingWindow

pytestmark = pytest.mark.window


def teach_in_window(
    tmp_path: Path, schedule: Schedule, episodes: int = 2, **kwargs: Any
) -> tuple[Path, ScheduledWindow]:
    source = KeyboardFeedback(presets.get("CartPole-v1").space().names)
    window = ScheduledWindow(schedule, source=source, fps=240, countdown=0, **kwargs)
    run = runs.teach(
        "CartPole-v1",
        teacher="keyboard",
        episodes=episodes,
        seed=1,
        out=tmp_path / "run",
        feedback=source,
        window=window,
        quiet=True,
    )
    return run, window


def trace(run: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in (run / TRACE).read_text().splitlines()]


def test_the_window_refuses_sources_it_cannot_drive_and_bad_settings() -> None:
    with pytest.raises(TypeError, match="interactive source"):
        TeachingWindow(NoFeedback(1))
    source = KeyboardFeedback(["x"])
    with pytest.raises(ValueError, match="fps"):
        TeachingWindow(source, fps=0)
    with pytest.raises(ValueError, match="countdown"):
        TeachingWindow(source, countdown=-1)
    with pytest.raises(ValueError, match="window size"):
        TeachingWindow(source, size=(100, 100))


def test_window_keys_pause_evaluate_end_and_quit() -> None:
    source = KeyboardFeedback(["x"])
    window = TeachingWindow(source, countdown=0)
    try:
        window.open()
        pygame.event.post(key(pygame.KEYDOWN, pygame.K_p))
        window.pump()
        assert window.state == "paused"
        pygame.event.post(key(pygame.KEYDOWN, pygame.K_p))
        pygame.event.post(key(pygame.KEYDOWN, pygame.K_SPACE))
        window.pump()
        assert window.state == "teaching"
        assert source.control() is Control.END_EPISODE
        pygame.event.post(key(pygame.KEYDOWN, pygame.K_e))
        window.pump()
        assert window.state == "evaluating"
        assert source.control() is Control.END_EPISODE  # teaching stops at once
        pygame.event.post(key(pygame.KEYDOWN, pygame.K_RIGHT))
        window.pump()
        assert source(None, 0, {}).tolist() == [1]  # other keys reach the source
        pygame.event.post(pygame.event.Event(pygame.QUIT))
        window.pump()
        assert window.quit
        assert source.control() is Control.QUIT
    finally:
        window.close()


def test_the_frame_and_hud_are_drawn_at_the_window_size(tmp_path: Path) -> None:
    window = TeachingWindow(KeyboardFeedback(["x", "z"]), countdown=0, size=(800, 450))
    try:
        frame = np.zeros((40, 60, 3), dtype=np.uint8)
        frame[..., 0] = 255
        window.hud.update(episode="1/3", step=5, episode_return=4.0, feedback_steps=2)
        window.draw(frame)
        shot = window.screenshot(tmp_path / "shot.png")
        image = pygame.image.load(shot)
        assert image.get_size() == (800, 450)
        assert image.get_at((230, 225))[:3] == (255, 0, 0)  # the frame, scaled up
        with pytest.raises(ValueError, match="RGB frame"):
            window.draw(np.zeros((4, 4)))
    finally:
        window.close()


def test_held_keys_reach_the_log_on_the_steps_they_were_held(tmp_path: Path) -> None:
    schedule: Schedule = {
        (0, 2): [key(pygame.KEYDOWN, pygame.K_RIGHT)],
        (0, 5): [key(pygame.KEYUP, pygame.K_RIGHT), key(pygame.KEYDOWN, pygame.K_LEFT)],
        (0, 7): [key(pygame.KEYUP, pygame.K_LEFT)],
    }
    run, window = teach_in_window(tmp_path, schedule)
    log = read_log(run / runs.LOG)
    episode0 = {step: int(h[0]) for step, (h, _) in log["episodes"][0].items()}
    assert episode0 == {2: 1, 3: 1, 4: 1, 5: -1, 6: -1}
    rows = list(csv.DictReader((run / runs.METRICS_FILE).open()))
    assert int(rows[0]["feedback_steps"]) == 5  # every feedback step was substituted
    keys = [(e["key"], e["down"], e["step"]) for e in trace(run) if e["event"] == "key"]
    assert keys == [("right", True, 2), ("right", False, 5), ("left", True, 5), ("left", False, 7)]
    summary = trace(run)[-1]
    assert summary["event"] == "summary"
    assert summary["presses"] == 2
    assert summary["frames"] > 10


def test_space_ends_the_episode_and_escape_quits_with_the_run_saved(tmp_path: Path) -> None:
    schedule: Schedule = {
        (0, 3): [key(pygame.KEYDOWN, pygame.K_SPACE)],
        (1, 2): [key(pygame.KEYDOWN, pygame.K_ESCAPE)],
    }
    run, _ = teach_in_window(tmp_path, schedule, episodes=5)
    rows = list(csv.DictReader((run / runs.METRICS_FILE).open()))
    assert [int(r["steps"]) for r in rows] == [4, 3]
    log = read_log(run / runs.LOG)
    assert log["episodes"][0][3][1] == Control.END_EPISODE.value
    assert log["episodes"][1][2][1] == Control.QUIT.value
    wrapper, _ = runs.load_run(run)
    assert wrapper.episodes == 2


def test_quitting_before_the_first_step_writes_no_empty_episode(tmp_path: Path) -> None:
    run, _ = teach_in_window(tmp_path, {(1, 0): [key(pygame.KEYDOWN, pygame.K_ESCAPE)]})
    assert len(list(csv.DictReader((run / runs.METRICS_FILE).open()))) == 1


def test_evaluation_runs_the_policy_alone_and_records_it(tmp_path: Path) -> None:
    toggled: list[int] = []

    class Evaluating(ScheduledWindow):
        def _evaluate_once(self, wrapper: Any, after: int, normalise: Callable[..., Any]) -> None:
            toggled.append(after)
            super()._evaluate_once(wrapper, after, normalise)
            if len(toggled) == 2:
                self.evaluating = False  # the person presses E again

    source = KeyboardFeedback(["pole_tip_velocity"])
    window = Evaluating(
        {(0, 1): [key(pygame.KEYDOWN, pygame.K_e)]}, source=source, fps=240, countdown=0
    )
    run = runs.teach(
        "CartPole-v1", teacher="keyboard", episodes=2, seed=2, out=tmp_path / "run",
        feedback=source, window=window, quiet=True,
    )  # fmt: skip
    rows = list(csv.DictReader((run / runs.METRICS_FILE).open()))
    assert int(rows[0]["steps"]) == 2  # E ended the teaching episode
    assert len(rows) == 2  # evaluation episodes are not teaching episodes
    evaluations = list(csv.DictReader((run / "evaluations.csv").open()))
    assert [int(r["after_episode"]) for r in evaluations] == [0, 0]
    assert all(int(r["steps"]) > 0 for r in evaluations)
    assert toggled == [0, 0]


def test_replay_reproduces_a_window_run_exactly(tmp_path: Path) -> None:
    schedule: Schedule = {
        (0, 1): [key(pygame.KEYDOWN, pygame.K_LEFT)],
        (0, 4): [key(pygame.KEYUP, pygame.K_LEFT)],
        (1, 0): [key(pygame.KEYDOWN, pygame.K_RIGHT)],
        (1, 3): [key(pygame.KEYUP, pygame.K_RIGHT), key(pygame.KEYDOWN, pygame.K_SPACE)],
    }
    run, _ = teach_in_window(tmp_path, schedule)
    replayed, differences = runs.replay(run, quiet=True)
    assert replayed == run.with_name("run-replay")
    assert differences == []
    rows = list(csv.DictReader((replayed / runs.METRICS_FILE).open()))
    assert int(rows[1]["steps"]) == 4  # the recorded Space ended episode 1 again


def test_replay_reports_a_run_it_does_not_reproduce(taught_run: Path, tmp_path: Path) -> None:
    copy = tmp_path / "copy"
    copy.mkdir()
    for name in (runs.CONFIG, runs.METRICS_FILE, runs.LOG):
        (copy / name).write_bytes((taught_run / name).read_bytes())
    rows = (copy / runs.METRICS_FILE).read_text().splitlines()
    fields = rows[1].split(",")
    fields[1] = "12345"  # the first episode's return
    rows[1] = ",".join(fields)
    (copy / runs.METRICS_FILE).write_text("\n".join(rows) + "\n")
    _, differences = runs.replay(copy, quiet=True)
    assert any("episode 0: return was '12345'" in d for d in differences)


def test_a_simulated_teachers_run_replays_exactly(taught_run: Path, tmp_path: Path) -> None:
    _, differences = runs.replay(taught_run, out=tmp_path / "replay", quiet=True)
    assert differences == []


def test_a_window_session_resumes_with_the_same_input(tmp_path: Path) -> None:
    run, _ = teach_in_window(tmp_path, {(0, 1): [key(pygame.KEYDOWN, pygame.K_RIGHT)]})
    with pytest.raises(ValueError, match="pass that feedback source"):
        runs.resume(run, episodes=3, quiet=True)
    source = KeyboardFeedback(presets.get("CartPole-v1").space().names)
    window = ScheduledWindow({}, source=source, fps=240, countdown=0)
    runs.resume(run, episodes=3, feedback=source, window=window, quiet=True)
    rows = list(csv.DictReader((run / runs.METRICS_FILE).open()))
    assert [int(r["episode"]) for r in rows] == [0, 1, 2]
    assert sum(1 for e in trace(run) if e["event"] == "summary") == 2  # one per session


def test_backspace_takes_back_the_last_seconds_and_the_replay_repeats_it(
    tmp_path: Path,
) -> None:
    def schedule(undo: bool) -> Schedule:
        release = [key(pygame.KEYUP, pygame.K_RIGHT)]
        return {
            (0, 1): [key(pygame.KEYDOWN, pygame.K_RIGHT)],
            (0, 5): release + ([key(pygame.KEYDOWN, pygame.K_BACKSPACE)] if undo else []),
            (0, 6): [key(pygame.KEYDOWN, pygame.K_SPACE)],
        }

    names = presets.get("CartPole-v1").space().names
    quick = ReactionTime(mean=2 / 240)  # two steps at the test's pace
    demonstrations = []
    for undo in (True, False):
        source = KeyboardFeedback(names, reaction_time=quick)
        window = ScheduledWindow(schedule(undo), source=source, fps=240, countdown=0)
        run = runs.teach(
            "CartPole-v1", teacher="keyboard", episodes=1, seed=1, out=tmp_path / f"{undo}",
            feedback=source, window=window, quiet=True,
        )  # fmt: skip
        rows = list(csv.DictReader((run / runs.METRICS_FILE).open()))
        assert int(rows[0]["feedback_steps"]) == 4  # what was executed stays executed
        demonstrations.append(int(rows[0]["demonstrations"]))
        if undo:
            log = read_log(run / runs.LOG)
            assert log["episodes"][0][5][1] == Control.UNDO.value
            _, differences = runs.replay(run, quiet=True)
            assert differences == []
    assert demonstrations == [0, 3]  # without the undo: steps 0-2, from the presses at 2-4
