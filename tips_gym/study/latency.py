"""How long a teaching loop waits on the wrapper: ``step`` times over whole teaching runs.

Part of ``tips-gym bench``. A teaching run here is the README's loop (``predict``, then
``step``, ``reset`` at an episode's end) after the first reset's model learning; every
``step`` is timed, the steps that end an episode (and start the FDM's update) included.
Each configuration runs with the learning beside the env (``overlap=True``, the
default) and inline, as in the paper's loop (``overlap=False``); both give the same
numbers. With overlap the policy's updates are joined by the next ``predict`` and the
FDM's by the next step with feedback, so those calls carry what ``step`` no longer
does: ``loop`` is the time of the whole iteration.
"""

from __future__ import annotations

import os
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from tips_gym import presets, runs
from tips_gym.core.spaces import FeedbackSpace
from tips_gym.core.wrapper import TIPSWrapper
from tips_gym.feedback import StateTeacher
from tips_gym.feedback.keyboard import KeyboardFeedback
from tips_gym.runs.folder import METRICS_FILE, MetricsFile
from tips_gym.runs.window import TeachingWindow
from tips_gym.tasks.experts import CartPoleExpert

__all__ = ["cartpole_wrapper", "key_wait", "teaching_latency", "thread_comparison", "timing_stats"]


def timing_stats(seconds: np.ndarray) -> dict[str, float | None]:
    """Median, 99th percentile and maximum in milliseconds (``None`` when empty)."""
    if not len(seconds):
        return {"median": None, "p99": None, "max": None}
    ms = np.asarray(seconds) * 1e3
    return {
        "median": float(np.median(ms)),
        "p99": float(np.percentile(ms, 99)),
        "max": float(np.max(ms)),
    }


def cartpole_wrapper(seed: int = 0, **settings: Any) -> TIPSWrapper:
    """The README's example: CartPole, a non-expert state teacher, ``N_a = 10``.

    ``settings``: more TIPSWrapper settings (e.g. ``fdm_updates_per_step``).
    """
    env = gym.make("CartPole-v1")
    space = FeedbackSpace.from_indices([3], names=["pole_angular_velocity"])
    teacher = StateTeacher(
        env, CartPoleExpert(env), space, threshold=0.01, noise="non_expert", seed=seed
    )
    return TIPSWrapper(
        env, teacher, space, error_constant=0.1, n_action_samples=10, seed=seed, progress=False,
        **settings,
    )  # fmt: skip


def teaching_latency(
    make: Callable[[], TIPSWrapper],
    steps: int,
    *,
    overlap: bool,
    threads: int | None = 1,
    period: float | None = None,
) -> dict[str, Any]:
    """Time every ``predict``, ``step`` and loop iteration of a ``steps``-step teaching run.

    The first reset (model learning) is timed on its own (``first_reset_s``). With
    ``period`` (seconds) each iteration starts a period after the one before, as at a
    control rate (a person teaching at 50 Hz: 0.02); without, at once.
    """
    wrapper = make()
    wrapper.overlap = overlap
    wrapper.torch_threads = threads
    start = time.perf_counter()
    obs, _ = wrapper.reset(seed=0)
    first_reset = time.perf_counter() - start
    step_s, predict_s, loop_s = np.zeros(steps), np.zeros(steps), np.zeros(steps)
    ends = np.zeros(steps, dtype=bool)
    feedback = np.zeros(steps, dtype=bool)
    run_start = time.perf_counter()
    for i in range(steps):
        if period is not None and i:
            time.sleep(max(0.0, run_start + i * period - time.perf_counter()))
        t0 = time.perf_counter()
        action, _ = wrapper.predict(obs)
        t1 = time.perf_counter()
        obs, _, terminated, truncated, info = wrapper.step(action)
        t2 = time.perf_counter()
        ends[i] = terminated or truncated
        feedback[i] = bool(info["tips"]["substituted"])
        if ends[i]:
            obs, _ = wrapper.reset()
        loop_s[i], step_s[i], predict_s[i] = time.perf_counter() - t0, t2 - t1, t1 - t0
    run = time.perf_counter() - run_start
    episodes = wrapper.episodes
    ahead = wrapper.models.realiser.prepared_ahead
    wrapper.close()
    return {
        "overlap": overlap,
        "torch_threads": threads,
        "period_s": period,
        "steps": steps,
        "episodes": episodes,
        "feedback_steps": int(feedback.sum()),
        "prepared_ahead": ahead,
        "first_reset_s": first_reset,
        "run_s": run,
        "step_ms": timing_stats(step_s),
        "step_feedback_ms": timing_stats(step_s[feedback]),
        "step_episode_end_ms": timing_stats(step_s[ends]),
        "predict_ms": timing_stats(predict_s),
        "loop_ms": timing_stats(loop_s),
    }


def thread_comparison(
    steps: int, make: Callable[[], TIPSWrapper] = cartpole_wrapper
) -> list[dict[str, Any]]:
    """A teaching run (the README's example) with torch's default threads and with one.

    "Default" is one torch thread per core, set for the run and restored afterwards;
    one thread is the wrapper's default for its own torch work.
    """
    before = torch.get_num_threads()
    default = os.cpu_count() or before
    rows = []
    try:
        torch.set_num_threads(default)
        for threads in (None, 1):
            row = teaching_latency(make, steps, overlap=True, threads=threads)
            row["threads_used"] = default if threads is None else threads
            rows.append(row)
    finally:
        torch.set_num_threads(before)
    return rows


class _PostedKeys(KeyboardFeedback):
    """Keyboard feedback that counts a press's wait from when its event was posted."""

    def handle(self, event: Any) -> bool:
        pending = self._pressed_at is not None
        taken = super().handle(event)
        posted = getattr(event, "posted", None)
        if taken and not pending and self._pressed_at is not None and posted is not None:
            self._pressed_at = posted  # the wait in pygame's queue counts too
        return taken


def key_wait(
    episodes: int = 8,
    *,
    fps: float = 50.0,
    countdown: float = 0.0,
    overrides: dict[str, Any] | None = None,
    seed: int = 0,
) -> dict[str, Any]:
    """How long a key press waits in the teaching window until an executed action carries it.

    A CartPole teaching run (``runs.teach`` with a :class:`TeachingWindow`, headless on
    SDL's dummy video driver, episode ends, writes and resets included) while a thread
    posts key presses (``pygame.event.post``) at random moments, 40 to 160 ms apart.
    A press's wait runs from its posting (or from the end of a countdown) to the step
    whose feedback it produced; the target is one control period plus 5 ms.
    """
    import pygame

    before = os.environ.get("SDL_VIDEODRIVER")
    os.environ["SDL_VIDEODRIVER"] = "dummy"
    keys = _PostedKeys(presets.get("CartPole-v1").space().names)
    window = TeachingWindow(keys, fps=fps, countdown=countdown)
    stop = threading.Event()

    def press() -> None:
        rng = np.random.default_rng(seed)
        while not stop.wait(rng.uniform(0.04, 0.16)):
            if pygame.display.get_init():
                for kind in (pygame.KEYDOWN, pygame.KEYUP):
                    pygame.event.post(
                        pygame.event.Event(kind, key=pygame.K_RIGHT, posted=time.perf_counter())
                    )

    poster = threading.Thread(target=press, name="tips-keys", daemon=True)
    try:
        with tempfile.TemporaryDirectory() as folder:
            poster.start()
            run = runs.teach(
                "CartPole-v1", episodes=episodes, seed=seed, out=Path(folder) / "run",
                feedback=keys, window=window, quiet=True, echo=lambda line: None,
                overrides=overrides, figure=False,
            )  # fmt: skip
            rows = MetricsFile.read(run / METRICS_FILE)
    finally:
        stop.set()
        poster.join()
        if before is None:
            os.environ.pop("SDL_VIDEODRIVER", None)
        else:
            os.environ["SDL_VIDEODRIVER"] = before
    waits = np.asarray(keys.latencies)
    return {
        "fps": fps,
        "period_ms": 1000.0 / fps,
        "countdown_s": countdown,
        "overrides": overrides or {},
        "episodes": len(rows),
        "presses": len(waits),
        "wait_ms": timing_stats(waits),
    }
