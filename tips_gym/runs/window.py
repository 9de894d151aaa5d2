"""The pygame teaching window: the env's frames, a HUD, pacing, and the keys around them.

A :class:`TeachingWindow` runs teaching episodes of a :class:`~tips_gym.TIPSWrapper`
whose feedback source is a person's input (:class:`~tips_gym.feedback.keyboard.KeyboardFeedback`,
:class:`~tips_gym.feedback.gamepad.GamepadFeedback`). Before every step it waits for the
next control period, hands pygame's events to the source, then steps the wrapper and
draws the frame, so a key press reaches the executed action within one period.

Keys of the window itself: Space ends the episode, P pauses (the countdown too), E
switches between teaching and evaluating the policy alone (no feedback, no learning),
- and = slow the pace down and speed it up, Backspace takes back the last seconds of
feedback (``Control.UNDO``), Tab shows the model's readings, Esc or
closing the window quits (the run is saved). Over the frame an
:class:`~tips_gym.runs.overlay.Overlay` shows the direction asked and the action
executed. The run folder gets ``session.jsonl``: the key events with the step they
reached, every change of pace, and a summary with the frame rate held and the
key-to-action latency.
"""

from __future__ import annotations

import copy
import csv
import json
import math
import os
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tips_gym.core.model_check import TOO_LARGE
from tips_gym.core.protocol import Control
from tips_gym.runs.overlay import Frame, Overlay
from tips_gym.tasks.scene import Scene

__all__ = ["PACES", "TRACE", "TeachingWindow", "WindowStats", "paces", "summary_line"]

TRACE = "session.jsonl"
EVALUATIONS = "evaluations.csv"
_HUD_WIDTH = 340
#: The colours of the window and of the screens around it (RGB).
PALETTE = (
    (24, 26, 31),
    (235, 235, 235),
    (150, 155, 165),
    (90, 200, 120),
    (240, 180, 60),
)
_BACKGROUND, _TEXT, _DIM, _ACCENT, _WARN = PALETTE
#: The paces (steps per second) that - and = step through; the window's own pace joins them.
PACES = (1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0, 12.5, 15.0, 20.0, 25.0, 30.0, 40.0, 50.0, 60.0)


@dataclass
class WindowStats:
    """What the window measured: frame periods and key-to-action latencies (seconds)."""

    periods: list[float] = field(default_factory=list)
    latencies: list[float] = field(default_factory=list)

    def summary(self, fps: float) -> dict[str, Any]:
        """Target and held frame rate, latency median and maximum, as plain numbers."""
        periods = np.asarray(self.periods[1:] or [math.nan])
        latencies = np.asarray(self.latencies, dtype=float)
        pressed = latencies.size > 0  # no key pressed: no latency to report (None, not NaN)
        return {
            "target_fps": fps,
            "held_fps": float(1.0 / np.median(periods)),
            "frames": len(self.periods),
            "late_frames": int(np.sum(periods > 1.5 / fps)),
            "latency_median_ms": float(1000 * np.median(latencies)) if pressed else None,
            "latency_max_ms": float(1000 * np.max(latencies)) if pressed else None,
            "presses": len(self.latencies),
        }


def summary_line(summary: dict[str, Any]) -> str:
    """One sentence for a window's :meth:`WindowStats.summary`: frame rate and latency."""
    line = (
        f"window: held {summary['held_fps']:.1f} fps (target {summary['target_fps']:g}, "
        f"{summary['late_frames']} late of {summary['frames']} frames); "
    )
    if summary["latency_median_ms"] is None:
        return line + "no key was pressed, so no key-to-action latency was measured"
    return line + (
        f"key-to-action latency median {summary['latency_median_ms']:.1f} ms, max "
        f"{summary['latency_max_ms']:.1f} ms over {summary['presses']} presses"
    )


class TeachingWindow:
    """A window that shows teaching episodes and passes a person's input to the source.

    Args:
        source: The person's input: a feedback source with ``handle(event)``,
            ``request(control)``, ``active()`` and ``legend()`` (the keyboard and gamepad
            sources have them). Its ``step_seconds``, when it has one, follows the pace.
        fps: The pace: steps (and frames) per second at the start; - and = change it.
        countdown: Seconds of countdown before each episode (0 skips it).
        size: Window size in pixels; the frame is scaled into the part left of the HUD.
        title: Window title.
        run: The run folder, for ``session.jsonl`` and ``evaluations.csv``.
        eval_seed: Seed of the first evaluation episode.
        scene: The task's :class:`~tips_gym.tasks.scene.Scene`: the keys' words and
            where the arrows go (``None``: coordinate names, arrows in the corner).

    Example:
        >>> import os
        >>> os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
        'dummy'
        >>> from tips_gym.feedback.keyboard import KeyboardFeedback
        >>> window = TeachingWindow(KeyboardFeedback(["x"]), fps=50, countdown=0)
        >>> window.state
        'teaching'
        >>> window.close()

    """

    def __init__(
        self,
        source: Any,
        *,
        fps: float = 30.0,
        countdown: float = 3.0,
        size: tuple[int, int] = (960, 560),
        title: str = "tips_gym",
        run: str | os.PathLike[str] | None = None,
        eval_seed: int = 20_000,
        scene: Scene | None = None,
    ) -> None:
        for name in ("handle", "request", "active", "legend"):
            if not callable(getattr(source, name, None)):
                raise TypeError(
                    f"the teaching window needs an interactive source (keyboard, gamepad) "
                    f"with {name}(); {type(source).__name__} has none"
                )
        if not (isinstance(fps, int | float) and 0 < fps <= 240):
            raise ValueError(f"fps must be a number in (0, 240], got {fps!r}")
        if not (isinstance(countdown, int | float) and 0 <= countdown <= 30):
            raise ValueError(f"countdown must be 0 to 30 seconds, got {countdown!r}")
        width, height = size
        if width < _HUD_WIDTH + 160 or height < 360:
            raise ValueError(f"window size must be at least {_HUD_WIDTH + 160}x360, got {size}")
        if scene is not None and not isinstance(scene, Scene):
            raise TypeError(f"scene must be a tips_gym.tasks.scene.Scene or None, got {scene!r}")
        names = tuple(row[0] for row in source.legend())
        if scene is not None:
            scene.legend(names)  # one cue per coordinate, or a ValueError naming both
        self.source = source
        self.scene = scene
        self.overlay = Overlay(scene, names)
        self.fps = float(fps)
        self._paces = tuple(sorted({*PACES, self.fps}))
        self._set_step_seconds()
        self.countdown_seconds = float(countdown)
        self.size = (int(width), int(height))
        self.title = title
        self.run = Path(run) if run is not None else None
        self.stats = WindowStats()
        self.paused = False
        self.evaluating = False
        self.details = False  # Tab: the model's readings in the HUD
        self.practising = False
        self.quit = False
        self._counting = False
        self._eval_seed = eval_seed
        self._eval_count = 0
        self._deadline = 0.0
        self._last_flip: float | None = None
        self._screen: Any = None
        self._owns_display = True
        self._fonts: dict[int, Any] = {}
        self._trace: Any = None
        self._position = (0, 0)
        self._frame = Frame(0, 0, 1.0, 1, 1)
        self.hud: dict[str, Any] = {}

    # ------------------------------------------------------------------ window
    @property
    def state(self) -> str:
        """``teaching``, ``practice``, ``paused``, ``evaluating`` or ``counting down``."""
        if self.paused:
            return "paused"
        if self._counting:
            return "counting down"
        if self.evaluating:
            return "evaluating"
        return "practice" if self.practising else "teaching"

    def open(self) -> None:
        """Open the window (the first draw does it too)."""
        if self._screen is not None:
            return
        # The window is a software surface. SDL would otherwise present it through
        # OpenGL, which crashes beside MuJoCo's OSMesa context (MUJOCO_GL=osmesa).
        os.environ.setdefault("SDL_FRAMEBUFFER_ACCELERATION", "0")
        import pygame

        pygame.display.init()
        pygame.font.init()
        current = pygame.display.get_surface()  # a session's screens may have one open
        self._owns_display = current is None or current.get_size() != self.size
        self._screen = pygame.display.set_mode(self.size) if self._owns_display else current
        pygame.display.set_caption(self.title)
        if self.run is not None:
            self._trace = (self.run / TRACE).open("a", buffering=1)
            window_id = pygame.display.get_wm_info().get("window")
            self._write({"event": "window", "id": window_id, "size": list(self.size)})
            self._write_pace()

    def close(self) -> None:
        """Write the summary to the trace and close the window."""
        if self._trace is not None:
            self._write({"event": "summary", **self.summary()})
            self._trace.close()
            self._trace = None
        if self._screen is not None:
            import pygame

            if self._owns_display:  # a display it found open stays open for its owner
                pygame.display.quit()
            self._screen = None

    def summary(self) -> dict[str, Any]:
        """Frame rate held and key-to-action latency so far."""
        return self.stats.summary(self.fps)

    def screenshot(self, path: str | os.PathLike[str]) -> Path:
        """Save what the window shows now as PNG."""
        import pygame

        if self._screen is None:
            raise RuntimeError("the window is not open yet")
        pygame.image.save(self._screen, os.fspath(path))
        return Path(path)

    # ------------------------------------------------------------------ input and pacing
    def pump(self) -> None:
        """Handle pygame's pending events: window keys here, the rest to the source."""
        self._pump(teaching=True)

    def _pump(self, *, teaching: bool) -> None:
        """Pygame's events; ``teaching=False`` (model learning): the window's keys only.

        The source's keys are dropped then, so that nothing pressed counts as feedback.
        """
        import pygame

        self.open()
        for event in self._events():
            if event.type == pygame.QUIT:
                self._quit()
            elif event.type == pygame.KEYDOWN and event.key in self._window_keys():
                self._window_keys()[event.key]()
            elif not teaching:
                continue
            elif self.source.handle(event) and event.type in (pygame.KEYDOWN, pygame.KEYUP):
                self._write(
                    {
                        "event": "key",
                        "key": pygame.key.name(event.key),
                        "down": event.type == pygame.KEYDOWN,
                        **self._where(),
                    }
                )

    def _events(self) -> list[Any]:
        """The pygame events that arrived since the last pump (a web page's: its keys)."""
        import pygame

        return list(pygame.event.get())

    def _present(self) -> None:
        """Show what was drawn on the screen surface."""
        import pygame

        pygame.display.flip()

    def _window_keys(self) -> dict[int, Callable[[], object]]:
        import pygame

        return {
            pygame.K_ESCAPE: self._quit,
            pygame.K_SPACE: lambda: self.source.request(Control.END_EPISODE),
            pygame.K_p: self._toggle_pause,
            pygame.K_e: self._toggle_evaluation,
            pygame.K_MINUS: lambda: self.change_pace(-1),
            pygame.K_KP_MINUS: lambda: self.change_pace(-1),
            pygame.K_EQUALS: lambda: self.change_pace(+1),
            pygame.K_KP_PLUS: lambda: self.change_pace(+1),
            pygame.K_TAB: self._toggle_details,
            pygame.K_BACKSPACE: lambda: self.source.request(Control.UNDO),
        }

    def _toggle_pause(self) -> None:
        self.paused = not self.paused

    def _toggle_evaluation(self) -> None:
        self.evaluating = not self.evaluating
        if self.evaluating:
            self.source.request(Control.END_EPISODE)

    def _toggle_details(self) -> None:
        self.details = not self.details

    def _quit(self) -> None:
        self.quit = True
        self.source.request(Control.QUIT)

    def change_pace(self, by: int) -> float:
        """Move ``by`` places along :data:`PACES` (-1: slower); the new steps per second.

        The change applies from the next step, is written to ``session.jsonl``
        (``{"event": "pace", "fps", "step_seconds", "episode", "step"}``: from that step
        on) and sets the source's ``step_seconds``.
        """
        index = self._paces.index(self.fps) if self.fps in self._paces else 0
        fps = self._paces[min(max(index + by, 0), len(self._paces) - 1)]
        if fps != self.fps:
            self.fps = fps
            self._set_step_seconds()
            self._write_pace()
        return self.fps

    def _set_step_seconds(self) -> None:
        if hasattr(self.source, "step_seconds"):
            self.source.step_seconds = 1.0 / self.fps

    def _write_pace(self) -> None:
        self._write({"event": "pace", "fps": self.fps, "step_seconds": 1.0 / self.fps,
                     **self._where()})  # fmt: skip

    def _where(self) -> dict[str, Any]:
        episode, step = self._position
        return {"episode": episode, "step": step, **({"practice": True} if self.practising else {})}

    def wait(self) -> None:
        """Sleep until the next control period starts."""
        now = time.perf_counter()
        if self._deadline - now > 0:
            time.sleep(self._deadline - now)
        now = time.perf_counter()
        period = 1.0 / self.fps
        self._deadline = max(self._deadline + period, now + 0.5 * period)

    def hold_while_paused(self, frame: Any) -> None:
        """While paused, keep the window alive and the last frame shown."""
        if not self.paused:
            return
        while self.paused and not self.quit:
            self.pump()
            self.draw(frame)
            time.sleep(1.0 / 30)
        self._restart_clocks()

    def countdown(self, frame: Any) -> None:
        """Show the episode's first frame with a countdown; P pauses it, Esc quits."""
        left = self.countdown_seconds
        self._counting = True
        try:
            last = time.perf_counter()
            while not self.quit and left > 0:
                self.pump()
                now = time.perf_counter()
                if not self.paused:
                    left -= now - last
                last = now
                self.draw(frame, banner="paused" if self.paused else str(math.ceil(max(left, 0))))
                time.sleep(min(max(left, 0), 1.0 / 30))
        finally:
            self._counting = False
        self._restart_clocks()

    def _restart_clocks(self) -> None:
        self._deadline = time.perf_counter()
        self._last_flip = None
        restart = getattr(self.source, "restart_clock", None)
        if callable(restart):
            restart()

    # ------------------------------------------------------------------ model learning
    def learn_model(self, wrapper: Any) -> None:
        """Run ``wrapper.learn_model()`` while the window shows its progress.

        The learning runs on a thread; the window keeps drawing and reading its own
        keys (Esc quits once the model is learnt). Arrow keys pressed meanwhile are no
        feedback.
        """
        failure: list[BaseException] = []

        def learn() -> None:
            try:
                wrapper.learn_model()
            except BaseException as exc:  # handed to the caller below
                failure.append(exc)

        thread = threading.Thread(target=learn, name="tips-gym model learning", daemon=True)
        start = time.perf_counter()
        thread.start()
        while thread.is_alive():
            self._pump(teaching=False)
            self._draw_learning(wrapper, time.perf_counter() - start)
            thread.join(0.1)
        if failure:
            raise failure[0]

    def _draw_learning(self, wrapper: Any, seconds: float) -> None:
        import pygame

        self.open()
        screen = self._screen
        screen.fill(_BACKGROUND)
        target = int(getattr(wrapper, "config", {}).get("n_exploration_steps", 0) or 0)
        explored = len(getattr(wrapper, "experience", ()) or ()) if target else 0
        done = min(explored / target, 1.0) if target else 0.0
        stage = "exploring: random actions" if done < 1 else "training the forward model"
        lines = [
            ("Model learning", _ACCENT, 44),
            ("The agent tries random actions to learn how its actions move the state;", _TEXT, 24),
            ("then teaching starts. Keys pressed now are no feedback.", _TEXT, 24),
            (f"{stage}   {explored} / {target} steps   {seconds:.0f} s", _WARN, 26),
        ]
        y = 60
        for text, colour, size in lines:
            screen.blit(self._font(size).render(text, True, colour), (40, y))
            y += size + 16
        width = self.size[0] - 80
        pygame.draw.rect(screen, _DIM, (40, y + 10, width, 24), 2)
        pygame.draw.rect(screen, _ACCENT, (42, y + 12, int((width - 4) * done), 20))
        if self.quit:
            screen.blit(self._font(24).render("quitting once the model is learnt", True, _WARN),
                        (40, y + 50))  # fmt: skip
        self._present()

    # ------------------------------------------------------------------ episodes
    def run_episode(
        self,
        wrapper: Any,
        log: Any,
        episode: int,
        *,
        seed: int,
        before: Callable[[], bool] | None = None,
    ) -> bool:
        """One teaching episode in the window; False when quit before its first step.

        ``before()`` runs after the reset and the countdown, before the first step
        (a teaching run hands the last episode's files to its writer there, so that the
        learning after that episode overlaps the reset and the countdown); ``False``
        from it stops the episode before its first step.
        """
        self.open()
        obs, _ = wrapper.reset(seed=seed)
        self._position = (episode, 0)
        self._write({"event": "episode", **self._where()})
        self.overlay.clear()
        frame = self._render(wrapper)
        self.hud.update(step=0, episode_return=0.0, feedback_steps=0)
        if self.countdown_seconds:
            self.countdown(frame)
        if before is not None and not before():
            return False
        done, step = False, 0
        while not done:
            self.wait()
            self.pump()
            self.hold_while_paused(frame)
            if self.quit and step == 0:
                return False
            obs, reward, terminated, truncated, info = wrapper.step(wrapper.predict(obs)[0])
            tips = info["tips"]
            self._note_step(episode, step, tips)
            self.overlay.note(tips)
            log.record(episode, step, tips)
            step += 1
            self._position = (episode, step)
            self.hud["step"] = step
            self.hud["episode_return"] += float(reward)
            self.hud["feedback_steps"] += bool(tips["substituted"])
            frame = self._render(wrapper)
            done = terminated or truncated
            self.draw(frame, banner=f"return {self.hud['episode_return']:.0f}" if done else None)
        self.hud["last_return"] = self.hud["episode_return"]
        return True

    def _render(self, wrapper: Any) -> Any:
        """The env's frame, and where the scene's anchor sits in it."""
        frame = wrapper.render()
        self.overlay.locate(wrapper)
        return frame

    def practise(self, wrapper: Any, episodes: int, *, seed: int) -> None:
        """``episodes`` practice episodes that leave the wrapper as they found it.

        The person's feedback acts as in teaching (the overlay shows what it does); at
        the end the wrapper's state (models, buffers, counters, random generators) is
        put back, so nothing learnt or recorded in practice reaches the run. Call it
        with the run's demonstration recording off.
        """
        if episodes <= 0:
            return
        saved = copy.deepcopy(wrapper.state_dict())
        self.practising = True
        try:
            for i in range(episodes):
                self.hud["episode"] = f"practice {i + 1}/{episodes}"
                entropy = np.random.SeedSequence([seed, 0x9A7C, i]).generate_state(1)[0]
                if not self.run_episode(wrapper, _NO_LOG, i, seed=int(entropy)) or self.quit:
                    break
            wrapper.last_episode  # noqa: B018  # waits for the learning still running
        finally:
            self.practising = False
            wrapper.load_state_dict(saved)
            wrapper.last_episode = {}
            self.source.control()  # a request made in practice is not the run's

    def _note_step(self, episode: int, step: int, tips: dict[str, Any]) -> None:
        latencies = getattr(self.source, "latencies", [])
        if len(latencies) > len(self.stats.latencies):
            self.stats.latencies.extend(latencies[len(self.stats.latencies) :])
            self._write(
                {
                    "event": "feedback",
                    **self._where(),
                    "substituted": bool(tips["substituted"]),
                    "latency_ms": 1000 * self.stats.latencies[-1],
                }
            )

    def after_episode(
        self, wrapper: Any, row: dict[str, Any], normalise: Any, *, evaluate: bool = True
    ) -> None:
        """Show the finished episode's losses; run evaluation episodes while E is on.

        ``evaluate=False``: only the losses (the next episode has reset the env; E also
        ends that episode, and the evaluation runs after it).
        """
        self.hud.update(
            fdm_loss=row.get("fdm_loss"),
            model_error_e=row.get("model_error_e"),
            policy_loss=row.get("policy_loss"),
            last_return=row.get("return"),
            label_agreement=row.get("label_agreement"),
            label_steps=row.get("label_steps"),
        )
        while evaluate and self.evaluating and not self.quit:
            self._evaluate_once(wrapper, row["episode"], normalise)

    def _evaluate_once(self, wrapper: Any, after: int, normalise: Any) -> None:
        env = wrapper.env
        seed = self._eval_seed + self._eval_count
        obs, _ = env.reset(seed=seed)
        self.hud.update(step=0, episode_return=0.0, feedback_steps=0)
        self.overlay.clear()
        done, total, steps = False, 0.0, 0
        while not done and self.evaluating and not self.quit:
            self.wait()
            self.pump()
            frame = env.render()
            self.hold_while_paused(frame)
            obs, reward, terminated, truncated, _ = env.step(wrapper.predict(obs)[0])
            total += float(reward)
            steps += 1
            self.hud.update(step=steps, episode_return=total)
            self.overlay.locate(env)
            done = terminated or truncated
            self.draw(env.render(), banner=f"return {total:.0f}" if done else None)
        self.source.control()  # requests made while evaluating are not the next episode's
        if done and self.run is not None:
            self._eval_count += 1
            self._append_evaluation(after, seed, total, steps, normalise(total))

    def _append_evaluation(
        self, after: int, seed: int, total: float, steps: int, normalised: float
    ) -> None:
        assert self.run is not None
        path = self.run / EVALUATIONS
        new = not path.exists()
        with path.open("a", newline="") as handle:
            writer = csv.writer(handle)
            if new:
                writer.writerow(["after_episode", "seed", "return", "normalised_return", "steps"])
            writer.writerow([after, seed, f"{total:.6g}", f"{normalised:.6g}", steps])

    def _write(self, entry: dict[str, Any]) -> None:
        if self._trace is not None:
            self._trace.write(json.dumps({"t": time.time(), **entry}) + "\n")

    # ------------------------------------------------------------------ drawing
    def draw(self, frame: Any, banner: str | None = None) -> None:
        """Draw the frame (scaled), the feedback over it and the HUD, and show them."""
        import pygame

        self.open()
        screen = self._screen
        screen.fill(_BACKGROUND)
        area = (self.size[0] - _HUD_WIDTH, self.size[1])
        if frame is not None:
            self._blit_frame(np.asarray(frame), area)
            self.overlay.draw(screen, self._frame, self._font(24))
        self._draw_hud(area[0] + 16)
        if banner is not None:
            size = 120 if len(banner) <= 2 else 72
            text = self._font(size).render(banner, True, _WARN)
            box = text.get_rect(center=(area[0] // 2, area[1] // 2))
            pygame.draw.rect(screen, _BACKGROUND, box.inflate(30, 14))
            screen.blit(text, box)
        self._present()
        now = time.perf_counter()
        if self._last_flip is not None and not (self.paused or self._counting):
            self.stats.periods.append(now - self._last_flip)
        self._last_flip = now

    def _blit_frame(self, frame: np.ndarray, area: tuple[int, int]) -> None:
        import pygame

        if frame.ndim != 3 or frame.shape[2] < 3:
            raise ValueError(f"render() must return an (H, W, 3) RGB frame, got {frame.shape}")
        rgb = np.ascontiguousarray(frame[..., :3], dtype=np.uint8)
        surface = pygame.image.frombuffer(rgb.tobytes(), (rgb.shape[1], rgb.shape[0]), "RGB")
        scale = min(area[0] / frame.shape[1], area[1] / frame.shape[0])
        size = (max(1, int(frame.shape[1] * scale)), max(1, int(frame.shape[0] * scale)))
        if size != surface.get_size():
            surface = pygame.transform.scale(surface, size)
        left, top = (area[0] - size[0]) // 2, (area[1] - size[1]) // 2
        self._screen.blit(surface, (left, top))
        self._frame = Frame(left, top, scale, frame.shape[1], frame.shape[0])

    def _hud_lines(self) -> list[tuple[str, tuple[int, int, int], int]]:
        hud = self.hud
        steps = max(int(hud.get("step", 0)), 1)
        state = self.state
        lines: list[tuple[str, tuple[int, int, int], int]] = [
            (state.upper(), _ACCENT if state == "teaching" else _WARN, 30),
            (f"episode {hud.get('episode', '-')}   step {hud.get('step', 0)}", _TEXT, 22),
            (f"return so far {hud.get('episode_return', 0.0):.1f}", _TEXT, 22),
            (f"last return {_number(hud.get('last_return'))}", _TEXT, 22),
            (f"feedback rate {100 * hud.get('feedback_steps', 0) / steps:.0f}%", _TEXT, 22),
            (f"pace {self.fps:g} steps/s   (- slower, = faster)", _TEXT, 22),
        ]
        if self.details:
            lines += [
                (f"FDM loss {_number(hud.get('fdm_loss'))}", _DIM, 20),
                (_model_line(hud), _model_colour(hud), 20),
                (f"policy loss {_number(hud.get('policy_loss'))}", _DIM, 20),
                *_label_lines(hud),
                (f"held {self._held_fps():.0f} frames/s", _DIM, 20),
            ]
        asked = self.overlay.asked() if self.overlay.showing else []
        lines += [("", _TEXT, 8), ("you ask", _TEXT, 22)]
        lines += [(f"  {words}", _ACCENT, 22) for words in asked or ["-"]]
        lines += [("", _TEXT, 8), ("keys", _TEXT, 22)]
        for name, minus, plus in self._legend():
            lines.append((f"  {name}: {minus} / {plus}".rstrip(" /"), _TEXT, 20))
        window_keys = (("space", "end episode"), ("p", "pause"), ("e", "evaluate"),
                       ("backspace", "undo the last 3 s"), ("tab", "model readings"),
                       ("esc", "quit and save"))  # fmt: skip
        lines += [(f"  {key}: {what}", _DIM, 20) for key, what in window_keys]
        return lines

    def _legend(self) -> list[tuple[str, str, str]]:
        """The keys in the task's words: ``("pole tip", "left", "right")`` per row.

        Without a scene: the coordinate's name and its keys.
        """
        rows = self.source.legend()
        if self.scene is None:
            return [tuple(row) for row in rows]
        words = self.scene.legend([row[0] for row in rows])
        return [
            (label, _key_words(minus, row[1]), _key_words(plus, row[2]))
            for (label, minus, plus), row in zip(words, rows, strict=True)
        ]

    def _draw_hud(self, x: int) -> None:
        y, width = 14, _HUD_WIDTH - 24
        for text, colour, size in self._hud_lines():
            if text:
                font = self._font(size)
                while len(text) > 4 and font.size(text)[0] > width:
                    text = text[:-2] + "…"[: len(text)]
                self._screen.blit(font.render(text, True, colour), (x, y))
            y += size + 6

    def _held_fps(self) -> float:
        recent: Sequence[float] = self.stats.periods[-30:]
        return 1.0 / float(np.median(recent)) if recent else 0.0

    def _font(self, size: int) -> Any:
        if size not in self._fonts:
            import pygame

            self._fonts[size] = pygame.font.Font(None, size)
        return self._fonts[size]


class _NoLog:
    """A feedback log that keeps nothing: practice episodes are not the run's."""

    def record(self, episode: int, step: int, tips: Any) -> None:
        """Keep nothing."""


_NO_LOG = _NoLog()


def paces(trace: Sequence[dict[str, Any]]) -> list[tuple[int, int, float]]:
    """The teaching paces in a ``session.jsonl``: ``(episode, step, step_seconds)`` rows.

    Each row holds from that step of that episode on, until the next row; practice
    episodes' changes count from the teaching step where they were made.
    """
    return [
        (int(e["episode"]), int(e["step"]), float(e["step_seconds"]))
        for e in trace
        if e.get("event") == "pace"
    ]


def _key_words(words: str, key: str) -> str:
    """``"up [w]"``; just ``"left"`` when the key is the word (the arrow keys)."""
    return words if words == key else f"{words} [{key}]"


def _label_lines(hud: dict[str, Any]) -> list[tuple[str, tuple[int, int, int], int]]:
    """The last episode's label quality, where the run checks it (``teach --labels``)."""
    steps, agreement = hud.get("label_steps"), hud.get("label_agreement")
    if steps is None:
        return []
    if agreement is None:
        return [(f"label agreement - ({steps} checked)", _DIM, 20)]
    return [(f"label agreement {100 * agreement:.0f}% ({steps} checked)", _DIM, 20)]


def _model_line(hud: dict[str, Any]) -> str:
    """The FDM's held-out miss on the last episode, in units of ``e`` (``-``: none)."""
    value = hud.get("model_error_e")
    return "model error -" if value is None else f"model error {value:.2f} e"


def _model_colour(hud: dict[str, Any]) -> tuple[int, int, int]:
    """The model-error line: the warning colour when the FDM misses by more than e / 2."""
    value = hud.get("model_error_e")
    return _WARN if value is not None and value > TOO_LARGE else _DIM


def _number(value: Any) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)) or value == "":
        return "-"
    return f"{float(value):.4g}"
