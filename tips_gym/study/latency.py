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
import time
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from tips_gym.core.spaces import FeedbackSpace
from tips_gym.core.wrapper import TIPSWrapper
from tips_gym.feedback import StateTeacher
from tips_gym.tasks.experts import CartPoleExpert

__all__ = ["cartpole_wrapper", "teaching_latency", "thread_comparison", "timing_stats"]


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


def cartpole_wrapper(seed: int = 0) -> TIPSWrapper:
    """The README's example: CartPole, a non-expert state teacher, ``N_a = 10``."""
    env = gym.make("CartPole-v1")
    space = FeedbackSpace.from_indices([3], names=["pole_angular_velocity"])
    teacher = StateTeacher(
        env, CartPoleExpert(env), space, threshold=0.01, noise="non_expert", seed=seed
    )
    return TIPSWrapper(
        env, teacher, space, error_constant=0.1, n_action_samples=10, seed=seed, progress=False
    )


def teaching_latency(
    make: Callable[[], TIPSWrapper],
    steps: int,
    *,
    overlap: bool,
    threads: int | None = 1,
) -> dict[str, Any]:
    """Time every ``predict``, ``step`` and loop iteration of a ``steps``-step teaching run.

    The first reset (model learning) is timed on its own (``first_reset_s``).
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
    wrapper.close()
    return {
        "overlap": overlap,
        "torch_threads": threads,
        "steps": steps,
        "episodes": episodes,
        "feedback_steps": int(feedback.sum()),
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
