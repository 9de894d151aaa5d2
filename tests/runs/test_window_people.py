"""The teaching window for people: pace keys, practice, the overlay, model learning shown."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import numpy as np
import pygame
import pytest
import torch
from fake_joystick import Stick
from windows import Schedule, ScheduledWindow, key

from tips_gym import presets, runs
from tips_gym.core.checkpoint import load_checkpoint
from tips_gym.core.credit import PERSON, ReactionTime
from tips_gym.feedback.gamepad import GamepadFeedback
from tips_gym.feedback.keyboard import KeyboardFeedback
from tips_gym.feedback.replay import ReplayFeedback
from tips_gym.runs.folder import read_metrics
from tips_gym.runs.overlay import ASKED, EXECUTED, LINGER
from tips_gym.runs.person import teaching_window
from tips_gym.runs.window import PACES, TRACE, TeachingWindow, paces
from tips_gym.tasks.scene import Anchor, Cue, Scene

pytestmark = pytest.mark.window

CARTPOLE = "CartPole-v1"


def trace(run: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in (run / TRACE).read_text().splitlines()]


def cartpole_run(tmp_path: Path, schedule: Schedule, name: str, **teach: Any) -> Path:
    source = KeyboardFeedback(presets.get(CARTPOLE).space().names)
    window = ScheduledWindow(
        schedule, source=source, fps=240, countdown=0, scene=presets.get(CARTPOLE).scene
    )
    return runs.teach(
        CARTPOLE, teacher="keyboard", episodes=2, seed=3, out=tmp_path / name,
        feedback=source, window=window, quiet=True, **teach,
    )  # fmt: skip


def test_the_keyboard_and_gamepad_declare_a_persons_reaction_time_and_the_pace() -> None:
    keyboard = KeyboardFeedback(["x"])
    assert keyboard.reaction_time == PERSON
    assert keyboard.step_seconds is None  # until a window paces it
    slow = ReactionTime(mean=0.6, spread=0.05)
    assert KeyboardFeedback(["x"], reaction_time=slow).reaction_time == slow

    assert GamepadFeedback(["x"], joystick=Stick([0.0]), reaction_time=slow).reaction_time == slow
    with pytest.raises(TypeError, match="ReactionTime"):
        KeyboardFeedback(["x"], reaction_time=0.4)  # type: ignore[arg-type]


def test_every_preset_paces_people_so_that_a_reaction_spans_few_steps() -> None:
    for env_id in presets.names():
        preset = presets.get(env_id)
        lags, _ = PERSON.weights(step_seconds=1.0 / preset.people_fps)
        assert preset.people_fps <= preset.fps, env_id
        assert lags.max() <= 6, (env_id, preset.people_fps)  # 0.6 s: at most 6 steps
        assert "people" in preset.notes or preset.people_fps == preset.fps, env_id
        if preset.scene is not None:
            assert len(preset.scene.cues) == len(preset.space().names), env_id


def test_teach_in_a_window_takes_the_presets_pace_for_people_unless_fps_is_given() -> None:
    source = KeyboardFeedback(presets.get(CARTPOLE).space().names)
    window = teaching_window(source, CARTPOLE)
    assert window.fps == presets.get(CARTPOLE).people_fps == 10.0
    assert source.step_seconds == pytest.approx(0.1)
    assert window.scene is presets.get(CARTPOLE).scene
    assert teaching_window(source, CARTPOLE, fps=25).fps == 25
    with pytest.raises(ValueError, match="people_fps"):
        presets.Preset(CARTPOLE, presets.get(CARTPOLE).space, {}, (0, 1), people_fps=-1)


def test_minus_and_equals_change_the_pace_the_source_and_the_trace_follow(tmp_path: Path) -> None:
    faster, slower = key(pygame.KEYDOWN, pygame.K_EQUALS), key(pygame.KEYDOWN, pygame.K_MINUS)
    source = KeyboardFeedback(presets.get(CARTPOLE).space().names)
    window = ScheduledWindow(
        {(0, 2): [faster], (0, 4): [slower, slower]}, source=source, fps=50, countdown=0
    )
    run = runs.teach(
        CARTPOLE, teacher="keyboard", episodes=1, seed=1, out=tmp_path / "run",
        feedback=source, window=window, quiet=True,
    )  # fmt: skip
    rows = paces(trace(run))
    after = PACES[PACES.index(50.0) + 1]
    before = PACES[PACES.index(50.0) - 1]
    assert rows == [(0, 0, 1 / 50), (0, 2, 1 / after), (0, 4, 1 / 50), (0, 4, 1 / before)]
    assert source.step_seconds == pytest.approx(1 / before)
    assert window.fps == before


def test_the_pace_stops_at_the_ends_of_its_ladder() -> None:
    window = TeachingWindow(KeyboardFeedback(["x"]), fps=PACES[0], countdown=0)
    assert window.change_pace(-1) == PACES[0]
    window = TeachingWindow(KeyboardFeedback(["x"]), fps=7.0, countdown=0)  # joins the ladder
    assert window.change_pace(+1) == 8.0 and window.change_pace(-1) == 7.0


def test_pause_stops_the_countdown() -> None:
    window = TeachingWindow(KeyboardFeedback(["x"]), countdown=0.3)
    try:
        window.paused = True
        unpause = time.perf_counter() + 0.5

        def pump() -> None:
            TeachingWindow.pump(window)
            if time.perf_counter() > unpause:
                window.paused = False

        window.pump = pump  # type: ignore[method-assign]
        start = time.perf_counter()
        window.countdown(np.zeros((40, 60, 3), dtype=np.uint8))
        assert time.perf_counter() - start >= 0.5 + 0.3 - 0.05  # paused, then counted
    finally:
        window.close()


def test_practice_episodes_leave_the_run_as_if_they_never_were(tmp_path: Path) -> None:
    teaching = {
        (0, 2): [key(pygame.KEYDOWN, pygame.K_LEFT)],
        (0, 6): [key(pygame.KEYUP, pygame.K_LEFT)],
    }
    plain = cartpole_run(tmp_path, dict(teaching), "plain")
    # Practice episodes come first with their own positions: (i, step) of practice.
    window_schedule = {
        (0, 1): [key(pygame.KEYDOWN, pygame.K_RIGHT)],
        (0, 5): [key(pygame.KEYUP, pygame.K_RIGHT)],
    }

    class Practising(ScheduledWindow):
        def pump(self) -> None:
            if self.practising:
                for event in window_schedule.pop(self._position, []):
                    pygame.event.post(event)
            ScheduledWindow.pump(self)

    source = KeyboardFeedback(presets.get(CARTPOLE).space().names)
    window = Practising(dict(teaching), source=source, fps=240, countdown=0)
    window.schedule = {}  # the teaching keys go in after practice, below
    practised_steps: list[int] = []
    real_practise = window.practise

    def practise(wrapper: Any, episodes: int, *, seed: int) -> None:
        real_practise(wrapper, episodes, seed=seed)
        practised_steps.append(wrapper.total_steps)
        window.schedule = dict(teaching)

    window.practise = practise  # type: ignore[method-assign]
    practised = runs.teach(
        CARTPOLE, teacher="keyboard", episodes=2, seed=3, out=tmp_path / "practised",
        feedback=source, window=window, quiet=True, practice=2,
    )  # fmt: skip
    entries = trace(practised)
    assert sum(1 for e in entries if e["event"] == "episode" and e.get("practice")) == 2
    assert any(e["event"] == "key" and e.get("practice") for e in entries)  # feedback acted
    assert (practised / runs.LOG).read_text() == (plain / runs.LOG).read_text()
    rows = [read_metrics(run / runs.METRICS_FILE)[0] for run in (plain, practised)]
    for row in (*rows[0], *rows[1]):
        row.pop("seconds")
    assert rows[0] == rows[1]
    a, b = (load_checkpoint(run / runs.CHECKPOINT)["policy"]["state"] for run in (plain, practised))
    assert all(torch.equal(a[name], b[name]) for name in a)
    assert len(list((practised / "demonstrations").glob("*.npz"))) == 2


def test_practice_needs_a_window(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="practice"):
        runs.teach(CARTPOLE, episodes=1, out=tmp_path / "run", quiet=True, practice=1)


def test_the_overlay_shows_the_asked_direction_at_the_anchor_and_lingers_after_a_tap(
    tmp_path: Path,
) -> None:
    scene = Scene(
        (Cue("dot", "left", "right"),),
        anchor=lambda env: Anchor((30.0, 20.0), ((1.0, 0.0),), action_pixel=(30.0, 35.0)),
        action=lambda a: "push right" if a else "push left",
        action_direction=lambda a: (1.0, 0.0) if a else (-1.0, 0.0),
    )
    window = TeachingWindow(KeyboardFeedback(["x"]), countdown=0, size=(800, 450), scene=scene)
    frame = np.full((40, 60, 3), 255, dtype=np.uint8)
    try:
        window.overlay.locate(None)
        window.overlay.note({"feedback": np.array([1]), "action": 1, "substituted": True})
        window.draw(frame)
        image = pygame.image.load(window.screenshot(tmp_path / "asked.png"))
        scale = min(460 / 60, 450 / 40)
        left, top = (460 - round(60 * scale)) // 2, (450 - round(40 * scale)) // 2
        arrow = (left + round(30 * scale) + 40, top + round(20 * scale))  # right of the anchor
        push = (left + round(30 * scale) + 40, top + round(35 * scale))
        assert tuple(image.get_at(arrow))[:3] == ASKED
        assert tuple(image.get_at(push))[:3] == EXECUTED
        assert window.overlay.asked() == ["dot right"]
        assert window.overlay.executed() == "push right"
        # The next step has no feedback: the tap's arrow stays, hollow, then goes.
        window.overlay.note({"feedback": np.array([0]), "action": 0, "substituted": False})
        assert window.overlay.showing and not window.overlay.current
        window.overlay.given_at -= LINGER + 0.01
        assert not window.overlay.showing
        assert [row[0] for row in window._legend()] == ["dot"]
        assert window._legend()[0][1:] == ("left", "right")  # the arrow keys say it
    finally:
        window.close()


def test_the_hud_shows_the_keys_in_the_tasks_words_and_hides_the_losses_behind_tab() -> None:
    source = KeyboardFeedback(presets.get(CARTPOLE).space().names)
    window = TeachingWindow(source, countdown=0, scene=presets.get(CARTPOLE).scene)
    try:
        window.hud.update(fdm_loss=0.5, policy_loss=0.2, last_return=42.0)
        text = [line for line, _, _ in window._hud_lines()]
        assert "  pole tip: left / right" in text
        assert "last return 42" in text
        assert not any("loss" in line for line in text)
        window.open()
        pygame.event.post(key(pygame.KEYDOWN, pygame.K_TAB))
        window.pump()
        assert any(line.startswith("FDM loss 0.5") for line, _, _ in window._hud_lines())
    finally:
        window.close()


def test_a_scene_must_have_one_cue_per_coordinate() -> None:
    scene = Scene((Cue("a", "-", "+"),))
    with pytest.raises(ValueError, match="1 cues, the source 2"):
        TeachingWindow(KeyboardFeedback(["x", "y"]), scene=scene)
    with pytest.raises(TypeError, match="Scene"):
        TeachingWindow(KeyboardFeedback(["x"]), scene="pole")  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="Cue"):
        Scene(())
    with pytest.raises(TypeError, match="label"):
        Cue("", "left", "right")


def test_the_window_shows_model_learning_from_the_start(tmp_path: Path) -> None:
    source = KeyboardFeedback(["pole_tip_velocity"])
    wrapper = presets.make_wrapper(CARTPOLE, seed=0, feedback=source, progress=False)
    window = TeachingWindow(wrapper.feedback, countdown=0)
    shots: list[Path] = []
    draw = window._draw_learning

    def drawn(w: Any, seconds: float) -> None:
        draw(w, seconds)
        if not shots:
            shots.append(window.screenshot(tmp_path / "learning.png"))

    window._draw_learning = drawn  # type: ignore[method-assign]
    try:
        window.learn_model(wrapper)
        assert wrapper.model_ready
        image = pygame.surfarray.array3d(pygame.image.load(shots[0]))
        assert (image != (24, 26, 31)).any(axis=2).mean() > 0.01  # not a blank window
    finally:
        window.close()
        wrapper.close()


def test_a_session_whose_pace_changed_replays_exactly(tmp_path: Path) -> None:
    slower = key(pygame.KEYDOWN, pygame.K_MINUS)
    schedule: Schedule = {
        (0, 1): [key(pygame.KEYDOWN, pygame.K_LEFT)],
        (0, 4): [slower],
        (0, 9): [key(pygame.KEYUP, pygame.K_LEFT)],
        (1, 2): [slower, key(pygame.KEYDOWN, pygame.K_RIGHT)],
        (1, 6): [key(pygame.KEYUP, pygame.K_RIGHT)],
    }
    source = KeyboardFeedback(presets.get(CARTPOLE).space().names)
    window = ScheduledWindow(schedule, source=source, fps=120, countdown=0)
    run = runs.teach(
        CARTPOLE, teacher="keyboard", episodes=2, seed=5, out=tmp_path / "run",
        feedback=source, window=window, quiet=True,
    )  # fmt: skip
    assert [fps for _, _, fps in paces(trace(run))] == [1 / 120, 1 / 60, 1 / 50]
    assert '"seconds"' in (run / runs.LOG).read_text()  # the log keeps the pace changes
    _, differences = runs.replay(run, quiet=True)
    assert differences == []


def test_a_persons_labels_are_checked_shown_behind_tab_and_leave_the_run_as_it_was(
    tmp_path: Path,
) -> None:
    schedule: Schedule = {
        (0, 1): [key(pygame.KEYDOWN, pygame.K_LEFT)],
        (0, 6): [key(pygame.KEYUP, pygame.K_LEFT)],
        (1, 2): [key(pygame.KEYDOWN, pygame.K_RIGHT)],
        (1, 5): [key(pygame.KEYUP, pygame.K_RIGHT)],
    }
    small = {"n_exploration_steps": 300, "fdm_initial_updates": 200}
    source = KeyboardFeedback(presets.get(CARTPOLE).space().names)
    window = ScheduledWindow(schedule, source=source, fps=240, countdown=0)
    run = runs.teach(
        CARTPOLE, teacher="keyboard", episodes=2, seed=3, out=tmp_path / "run", feedback=source,
        window=window, quiet=True, overrides=small, label_share=1.0, figure=False,
    )  # fmt: skip
    rows = (run / "labels.csv").read_text().splitlines()
    assert rows[0] == "episode,label_steps,label_agreement,label_excess_error_e"
    steps = [int(row.split(",")[1]) for row in rows[1:]]
    assert len(steps) == 2 and all(n > 0 for n in steps)  # every step a key was held
    window.details = True
    shown = [line for line, _, _ in window._hud_lines() if line.startswith("label agreement")]
    assert len(shown) == 1 and shown[0].endswith(f"% ({steps[-1]} checked)")
    _, differences = runs.replay(run, quiet=True)
    assert differences == []  # the checks changed nothing the run computed
    replayer = ReplayFeedback(run / runs.LOG, first_episode=2)  # episode 2: no keys
    runs.resume(run, episodes=3, feedback=replayer, quiet=True)
    assert len((run / "labels.csv").read_text().splitlines()) == 4  # resumed, still checked


def test_the_hud_has_no_label_line_where_the_run_does_not_check_labels() -> None:
    source = KeyboardFeedback(presets.get(CARTPOLE).space().names)
    window = TeachingWindow(source, countdown=0)
    window.details = True
    window.after_episode(None, {"episode": 0, "return": 9.0}, float, evaluate=False)
    assert not any(line.startswith("label") for line, _, _ in window._hud_lines())
