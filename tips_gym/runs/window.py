"""The pygame teaching window: the env's frames, a HUD, pacing, and the keys around them.

A :class:`TeachingWindow` runs teaching episodes of a :class:`~tips_gym.TIPSWrapper`
whose feedback source is a person's input (:class:`~tips_gym.feedback.keyboard.KeyboardFeedback`,
:class:`~tips_gym.feedback.gamepad.GamepadFeedback`). Before every step it waits for the
next control period, hands pygame's events to the source, then steps the wrapper and
draws the frame, so a key press reaches the executed action within one period.

Keys of the window itself: Space ends the episode, P pauses, E switches between
teaching and evaluating the policy alone (no feedback, no learning), Esc or closing the
window quits (the run is saved). The run folder gets ``session.jsonl``: the key events
with the step they reached, and a summary with the frame rate held and the key-to-action
latency.
"""

from __future__ import annotations

import csv
import json
import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tips_gym.core.model_check import TOO_LARGE
from tips_gym.core.protocol import Control

__all__ = ["TRACE", "TeachingWindow", "WindowStats", "summary_line"]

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
            sources have them).
        fps: Control rate: steps (and frames) per second.
        countdown: Seconds of countdown before each episode (0 skips it).
        size: Window size in pixels; the frame is scaled into the part left of the HUD.
        title: Window title.
        run: The run folder, for ``session.jsonl`` and ``evaluations.csv``.
        eval_seed: Seed of the first evaluation episode.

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
        self.source = source
        self.fps = float(fps)
        self.countdown_seconds = float(countdown)
        self.size = (int(width), int(height))
        self.title = title
        self.run = Path(run) if run is not None else None
        self.stats = WindowStats()
        self.paused = False
        self.evaluating = False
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
        self.hud: dict[str, Any] = {}

    # ------------------------------------------------------------------ window
    @property
    def state(self) -> str:
        """``teaching``, ``paused``, ``evaluating`` or ``counting down``."""
        if self.paused:
            return "paused"
        if self._counting:
            return "counting down"
        return "evaluating" if self.evaluating else "teaching"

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
        import pygame

        self.open()
        for event in pygame.event.get():
            if event.type == pygame.QUIT:
                self._quit()
            elif event.type == pygame.KEYDOWN and event.key == pygame.K_ESCAPE:
                self._quit()
            elif event.type == pygame.KEYDOWN and event.key == pygame.K_SPACE:
                self.source.request(Control.END_EPISODE)
            elif event.type == pygame.KEYDOWN and event.key == pygame.K_p:
                self.paused = not self.paused
            elif event.type == pygame.KEYDOWN and event.key == pygame.K_e:
                self.evaluating = not self.evaluating
                if self.evaluating:
                    self.source.request(Control.END_EPISODE)
            elif self.source.handle(event) and event.type in (pygame.KEYDOWN, pygame.KEYUP):
                self._write(
                    {
                        "event": "key",
                        "key": pygame.key.name(event.key),
                        "down": event.type == pygame.KEYDOWN,
                        "episode": self._position[0],
                        "step": self._position[1],
                    }
                )

    def _quit(self) -> None:
        self.quit = True
        self.source.request(Control.QUIT)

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
        self._deadline = time.perf_counter()
        self._last_flip = None
        restart = getattr(self.source, "restart_clock", None)
        if callable(restart):
            restart()

    def countdown(self, frame: Any) -> None:
        """Show the episode's first frame with a countdown (Esc still quits)."""
        end = time.perf_counter() + self.countdown_seconds
        self._counting = True
        try:
            while not self.quit and (left := end - time.perf_counter()) > 0:
                self.pump()
                self.draw(frame, banner=str(math.ceil(left)))
                time.sleep(min(left, 1.0 / 30))
        finally:
            self._counting = False
        self._deadline = time.perf_counter()
        self._last_flip = None
        restart = getattr(self.source, "restart_clock", None)
        if callable(restart):
            restart()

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
        self._write({"event": "episode", "episode": episode})
        frame = wrapper.render()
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
            log.record(episode, step, tips)
            step += 1
            self._position = (episode, step)
            self.hud["step"] = step
            self.hud["episode_return"] += float(reward)
            self.hud["feedback_steps"] += bool(tips["substituted"])
            frame = wrapper.render()
            self.draw(frame)
            done = terminated or truncated
        return True

    def _note_step(self, episode: int, step: int, tips: dict[str, Any]) -> None:
        latencies = getattr(self.source, "latencies", [])
        if len(latencies) > len(self.stats.latencies):
            self.stats.latencies.extend(latencies[len(self.stats.latencies) :])
            self._write(
                {
                    "event": "feedback",
                    "episode": episode,
                    "step": step,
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
        )
        while evaluate and self.evaluating and not self.quit:
            self._evaluate_once(wrapper, row["episode"], normalise)

    def _evaluate_once(self, wrapper: Any, after: int, normalise: Any) -> None:
        env = wrapper.env
        seed = self._eval_seed + self._eval_count
        obs, _ = env.reset(seed=seed)
        self.hud.update(step=0, episode_return=0.0, feedback_steps=0)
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
            self.draw(env.render())
            done = terminated or truncated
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
        """Draw the frame (scaled) and the HUD, and show them."""
        import pygame

        self.open()
        screen = self._screen
        screen.fill(_BACKGROUND)
        area = (self.size[0] - _HUD_WIDTH, self.size[1])
        if frame is not None:
            self._blit_frame(np.asarray(frame), area)
        self._draw_hud(area[0] + 16)
        if banner is not None:
            text = self._font(120).render(banner, True, _WARN)
            screen.blit(text, text.get_rect(center=(area[0] // 2, area[1] // 2)))
        pygame.display.flip()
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
        self._screen.blit(surface, ((area[0] - size[0]) // 2, (area[1] - size[1]) // 2))

    def _draw_hud(self, x: int) -> None:
        hud = self.hud
        steps = max(int(hud.get("step", 0)), 1)
        state = self.state
        lines: list[tuple[str, tuple[int, int, int], int]] = [
            (state.upper(), _ACCENT if state == "teaching" else _WARN, 30),
            (f"episode {hud.get('episode', '-')}   step {hud.get('step', 0)}", _TEXT, 22),
            (f"return so far {hud.get('episode_return', 0.0):.1f}", _TEXT, 22),
            (f"feedback rate {100 * hud.get('feedback_steps', 0) / steps:.0f}%", _TEXT, 22),
            (f"last return {_number(hud.get('last_return'))}", _DIM, 20),
            (f"FDM loss {_number(hud.get('fdm_loss'))}", _DIM, 20),
            (_model_line(hud), _model_colour(hud), 20),
            (f"policy loss {_number(hud.get('policy_loss'))}", _DIM, 20),
            (f"{self._held_fps():.0f} / {self.fps:g} fps", _DIM, 20),
            ("", _TEXT, 12),
            ("active keys", _TEXT, 22),
            *((f"  {name}", _ACCENT, 22) for name in self.source.active() or ["-"]),
            ("", _TEXT, 12),
            ("keys", _TEXT, 22),
        ]
        for name, minus, plus in self.source.legend():
            lines.append((f"  {name}: {minus} / {plus}".rstrip(" /"), _TEXT, 20))
        for key, what in (("space", "end episode"), ("p", "pause"), ("e", "evaluate"),
                          ("esc", "quit and save")):  # fmt: skip
            lines.append((f"  {key}: {what}", _DIM, 20))
        y, width = 14, _HUD_WIDTH - 24
        for text, colour, size in lines:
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
