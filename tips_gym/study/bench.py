"""Benchmark of the TIPSWrapper's own cost per step (``tips-gym bench``).

The wrapper runs on :class:`PointMassEnv`, a tiny env whose own step costs a few
microseconds, so what is measured is the wrapper: asking the feedback source, choosing
the realising action with the forward dynamics model (FDM), training the policy, filling
the buffers, and re-training the FDM at the end of every episode.
"""

from __future__ import annotations

import datetime
import functools
import os
import platform
import sys
import time
from collections.abc import Sequence
from itertools import product
from pathlib import Path
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces

from tips_gym import presets
from tips_gym.core import atomic
from tips_gym.core.progress import bar as progress_bar
from tips_gym.core.protocol import NoFeedback
from tips_gym.core.spaces import FeedbackSpace
from tips_gym.core.wrapper import TIPSWrapper
from tips_gym.study.latency import (
    cartpole_wrapper,
    key_wait,
    teaching_latency,
    thread_comparison,
)

__all__ = ["PointMassEnv", "format_table", "run_benchmark"]

WARMUP_STEPS = 50
"""Steps at the start of each run that are not measured."""

FEEDBACK_INDICES, FEEDBACK_NAMES = (2, 3), ("vx", "vy")
"""Feedback on the velocity: one step moves it by up to 0.05 per unit of force."""

WRAPPER_SETTINGS: dict[str, Any] = {
    "error_constant": 0.02,
    "fdm_hidden": (64, 64),
    "policy_hidden": (32, 32),
    "batch_size": 32,
    "n_exploration_steps": 1000,
    "fdm_initial_updates": 200,
    "seed": 0,
    "progress": False,
}
"""The TIPSWrapper settings of every point-mass run (besides ``n_action_samples``)."""

NOTES = {
    "wrapper_ms": "duration of TIPSWrapper.step(...) minus the inner env's step in that call",
    "predict_ms": "duration of TIPSWrapper.predict(obs)",
    "inner_env_ms": "duration of PointMassEnv.step(...), timed by the TimedEnv wrapper",
    "ratio": "wrapper_ms median / inner_env_ms median",
    "episode_end_ms": (
        "wrapper time of the steps that end an episode; they include the FDM re-training "
        "(fdm_updates_per_episode updates) and are also part of wrapper_ms"
    ),
    "without_feedback": "NoFeedback(2), measured at each N_a (it should not depend on N_a)",
    "with_feedback": "a random non-zero h in {-1, 0, 1}^2 at every step",
    "latency": (
        "wall time of every predict, step and loop iteration of a whole teaching run after "
        "the first reset, episode ends included; overlap off is the paper's loop (learning "
        "inside step); both give the same numbers"
    ),
    "key_wait": (
        "a CartPole teaching run in the teaching window (headless) while a thread posts key "
        "presses: from a press's posting (or the end of a countdown) to the step whose "
        "feedback it produced, episode ends (FDM update, files, reset) included"
    ),
    "threads": (
        "the README's CartPole example with one torch thread per core (torch's default) and "
        "with the wrapper's default of one thread for its own torch work"
    ),
}

LATENCY_SAMPLES = (1000, 10000)
"""The point mass's ``N_a`` values whose teaching runs are timed whole."""

PACED_PERIOD, PACED_STEPS = 0.02, 500
"""The paced runs (point mass, CartPole): a step every 20 ms (50 Hz, CartPole's rate)."""

SPREAD = 4
"""``fdm_updates_per_step`` of the latency rows with the FDM update spread over steps."""

KEY_EPISODES = 6
"""Episodes of each key-wait run in the teaching window (CartPole, posted key events)."""

KEY_SETTINGS = {"fdm_initial_updates": 300}
"""The key-wait runs' CartPole preset overrides (a shorter model-learning phase)."""


class PointMassEnv(gym.Env[np.ndarray, np.ndarray]):
    """A 2-D point mass pushed by a force, rewarded for staying near the origin.

    Observation ``(x, y, vx, vy)`` (float32), action a force in ``[-1, 1]^2``. Each step
    integrates ``v += (a - damping * v) * dt`` and then ``p += v * dt`` (Euler, with the
    position taking the updated velocity so that it responds to the action within one
    step). The reward is minus the distance to the origin; episodes are truncated after
    ``max_steps`` steps and never terminate. The observation bounds are what the point
    can reach: the terminal speed ``1 / damping`` per axis, and that speed for
    ``max_steps`` steps from the start in ``[-1, 1]^2``.

    Args:
        max_steps: Steps before truncation.
        dt: The integration time step.
        damping: Velocity damping coefficient.

    Example:
        >>> env = PointMassEnv()
        >>> obs, info = env.reset(seed=0)
        >>> obs.shape, obs.dtype
        ((4,), dtype('float32'))

    """

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(self, max_steps: int = 200, dt: float = 0.05, damping: float = 0.5) -> None:
        if not damping > 0:
            raise ValueError(f"damping must be positive (it bounds the speed), got {damping!r}")
        self.max_steps = int(max_steps)
        self.dt = float(dt)
        self.damping = float(damping)
        speed = 1.0 / self.damping  # the terminal speed under a unit force
        reach = 1.0 + self.max_steps * self.dt * speed
        high = np.array([reach, reach, speed, speed], dtype=np.float32)
        self.observation_space = spaces.Box(-high, high, dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self._state = np.zeros(4, dtype=np.float64)
        self._steps = 0

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start at a uniform position in ``[-1, 1]^2``, at rest."""
        super().reset(seed=seed)
        self._state = np.concatenate([self.np_random.uniform(-1.0, 1.0, 2), np.zeros(2)])
        self._steps = 0
        return self._state.astype(np.float32), {}

    def step(
        self, action: np.ndarray
    ) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        """Apply the force for one time step."""
        force = np.clip(np.asarray(action, dtype=np.float64).reshape(2), -1.0, 1.0)
        pos, vel = self._state[:2], self._state[2:]
        vel = vel + (force - self.damping * vel) * self.dt
        pos = pos + vel * self.dt
        self._state = np.concatenate([pos, vel])
        self._steps += 1
        reward = -float(np.hypot(pos[0], pos[1]))
        truncated = self._steps >= self.max_steps
        return self._state.astype(np.float32), reward, False, truncated, {}


class TimedEnv(gym.Wrapper[Any, Any, Any, Any]):
    """Records the ``time.perf_counter()`` duration of every ``step`` of the env it wraps.

    Attributes:
        durations: Seconds of each inner step, in order (exploration steps included).

    """

    def __init__(self, env: gym.Env[Any, Any]) -> None:
        super().__init__(env)
        self.durations: list[float] = []

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """Step the inner env and record how long it took."""
        start = time.perf_counter()
        out = self.env.step(action)
        self.durations.append(time.perf_counter() - start)
        return out


class _RandomFeedback:
    """Feedback source that gives a uniformly drawn non-zero ``h`` at every step."""

    def __init__(self, k: int, seed: int) -> None:
        grid = np.array(list(product((-1, 0, 1), repeat=k)), dtype=np.int8)
        self._choices = grid[np.any(grid != 0, axis=1)]
        self._rng = np.random.default_rng(seed)

    def reset(self, obs: Any, info: dict[str, Any]) -> None:
        """Nothing to prepare."""

    def __call__(self, obs: Any, action: Any, info: dict[str, Any]) -> np.ndarray:
        """A random non-zero ``h``."""
        return self._choices[self._rng.integers(len(self._choices))]

    def close(self) -> None:
        """Nothing to release."""


def _make(n_samples: int, with_feedback: bool) -> tuple[TIPSWrapper, TimedEnv]:
    """The benchmarked wrapper on a timed point mass."""
    timed = TimedEnv(PointMassEnv())
    source = _RandomFeedback(2, seed=12345) if with_feedback else NoFeedback(2)
    space = FeedbackSpace.from_indices(FEEDBACK_INDICES, names=FEEDBACK_NAMES)
    wrapper = TIPSWrapper(timed, source, space, n_action_samples=n_samples, **WRAPPER_SETTINGS)
    return wrapper, timed


def _run_steps(wrapper: TIPSWrapper, timed: TimedEnv, steps: int) -> dict[str, np.ndarray]:
    """Act with ``predict`` then ``step`` for ``steps`` steps; per-step times in seconds."""
    keys = ("predict", "step", "inner")
    times = {key: np.zeros(steps) for key in keys}
    ends = np.zeros(steps, dtype=bool)
    obs, _ = wrapper.reset(seed=0)
    for i in range(steps):
        start = time.perf_counter()
        action, _ = wrapper.predict(obs)
        middle = time.perf_counter()
        before = len(timed.durations)
        obs, _, terminated, truncated, _ = wrapper.step(action)
        times["step"][i] = time.perf_counter() - middle
        times["predict"][i] = middle - start
        times["inner"][i] = sum(timed.durations[before:])
        ends[i] = terminated or truncated
        if ends[i]:
            obs, _ = wrapper.reset()
    return {**times, "own": times["step"] - times["inner"], "end": ends}


def _stats_ms(seconds: np.ndarray) -> dict[str, float | None]:
    """Median, 95th percentile and mean in milliseconds (``None`` when empty)."""
    if not len(seconds):
        return {"median": None, "p95": None, "mean": None}
    ms = seconds * 1e3
    return {
        "median": float(np.median(ms)),
        "p95": float(np.percentile(ms, 95)),
        "mean": float(np.mean(ms)),
    }


def _measure(n_samples: int, with_feedback: bool, steps: int) -> dict[str, Any]:
    """Benchmark one configuration; statistics of the steps after the warm-up."""
    wrapper, timed = _make(n_samples, with_feedback)
    start = time.perf_counter()
    wrapper.reset(seed=0)
    initial = time.perf_counter() - start
    raw = _run_steps(wrapper, timed, steps)
    wrapper.close()
    kept = {key: value[min(WARMUP_STEPS, steps - 1) :] for key, value in raw.items()}
    own, inner, end = kept["own"], kept["inner"], kept["end"]
    inner_median = float(np.median(inner))
    return {
        "n_action_samples": int(n_samples),
        "feedback": bool(with_feedback),
        "steps_measured": len(own),
        "wrapper_ms": _stats_ms(own),
        "predict_ms": _stats_ms(kept["predict"]),
        "inner_env_ms": _stats_ms(inner),
        "ratio": float(np.median(own)) / inner_median if inner_median > 0 else None,
        "episode_end_ms": {**_stats_ms(own[end]), "count": int(end.sum())},
        "initial_training_s": initial,
    }


def _cartpole_training() -> dict[str, Any]:
    """Time the CartPole preset's model-learning phase (its first ``reset``)."""
    wrapper = presets.make_wrapper("CartPole-v1", teacher="expert", seed=0, progress=False)
    start = time.perf_counter()
    wrapper.reset(seed=0)
    elapsed = time.perf_counter() - start
    cfg = wrapper.config
    wrapper.close()
    return {
        "env_id": "CartPole-v1",
        "initial_training_s": elapsed,
        "n_exploration_steps": cfg["n_exploration_steps"],
        "fdm_initial_updates": cfg["fdm_initial_updates"],
        "fdm_hidden": cfg["fdm_hidden"],
        "fdm_batch_size": cfg["fdm_batch_size"],
    }


def _machine() -> dict[str, Any]:
    """Where the benchmark ran."""
    return {
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "python": sys.version.split()[0],
        "torch": torch.__version__,
        "numpy": np.__version__,
        "gymnasium": gym.__version__,
        "torch_threads": torch.get_num_threads(),
        "cpu_count": os.cpu_count(),
        "load_average": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
    }


def _wrapper(n_samples: int) -> TIPSWrapper:
    """The benchmarked wrapper with feedback at every step."""
    return _make(n_samples, True)[0]


def _latency(steps: int, thread_steps: int, samples: Sequence[int]) -> dict[str, Any]:
    """Whole teaching runs with and without overlap; the thread comparison."""
    rows = []
    for n in samples:
        for overlap in (True, False):
            row = teaching_latency(functools.partial(_wrapper, n), steps, overlap=overlap)
            rows.append({"config": f"point mass N_a={n}", **row})
    for n in samples:
        make = functools.partial(_wrapper, n)
        row = teaching_latency(make, min(steps, PACED_STEPS), overlap=True, period=PACED_PERIOD)
        rows.append({"config": f"point mass N_a={n} 50 Hz", **row})
    for spread in (0, SPREAD):
        make = functools.partial(cartpole_wrapper, fdm_updates_per_step=spread)
        label = "CartPole README" + (f" m={spread}" if spread else "")
        for overlap in (True, False):
            row = teaching_latency(make, steps, overlap=overlap)
            rows.append({"config": label, "fdm_updates_per_step": spread, **row})
        paced = min(steps, PACED_STEPS)
        row = teaching_latency(make, paced, overlap=True, period=PACED_PERIOD)
        rows.append({"config": f"{label} 50 Hz", "fdm_updates_per_step": spread, **row})
    schedules: list[tuple[str, float, dict[str, Any]]] = [("paper", 0.0, {}), ("paper", 1.0, {})]
    schedules.append((f"m={SPREAD}", 0.0, {"fdm_updates_per_step": SPREAD}))
    keys = [
        {"schedule": name, **key_wait(KEY_EPISODES, countdown=c, overrides={**KEY_SETTINGS, **x})}
        for name, c, x in schedules
    ]
    return {
        "runs": rows,
        "threads": thread_comparison(thread_steps) if thread_steps else [],
        "key_wait": keys,
    }


def run_benchmark(
    steps: int = 2000,
    out: str | Path | None = "bench.json",
    n_samples: Sequence[int] = (10, 100, 1000, 10000),
    progress: bool = True,
    *,
    latency: bool = True,
    thread_steps: int | None = None,
    latency_samples: Sequence[int] = LATENCY_SAMPLES,
) -> dict[str, Any]:
    """Measure the wrapper's own time per step on :class:`PointMassEnv`.

    For each ``N_a`` in ``n_samples`` the wrapper runs ``steps`` steps with a feedback
    source that speaks at every step and ``steps`` steps with :class:`NoFeedback`; the
    first ``WARMUP_STEPS`` of each run are not measured. Then the CartPole preset's
    initial FDM training is timed.

    Args:
        steps: Steps per configuration (warm-up included); more than ``WARMUP_STEPS``.
        out: Where to write the result as JSON; ``None`` writes nothing.
        n_samples: The ``N_a`` values to measure.
        progress: Show a progress bar over the configurations.
        latency: Also time whole teaching runs (``latency``, see
            :mod:`tips_gym.study.latency`): the point mass at each of ``latency_samples``
            and the README's CartPole example, each with and without overlap, ``steps``
            steps each; and that example with torch's default threads and one thread.
        thread_steps: Steps of each thread-comparison run (default ``steps``; 0 skips it).
        latency_samples: The point mass's ``N_a`` values of the latency runs.

    Returns:
        A JSON-able dict: ``machine``, ``settings``, ``notes``, ``point_mass`` (one record
        per ``N_a`` and feedback mode), ``cartpole`` and (with ``latency``) ``latency``.

    """
    if steps <= WARMUP_STEPS:
        raise ValueError(f"steps must exceed the {WARMUP_STEPS} warm-up steps, got {steps}")
    configs = [(int(n), fb) for n in n_samples for fb in (True, False)]
    result: dict[str, Any] = {
        "machine": _machine(),
        "settings": _settings(steps),
        "notes": NOTES,
        "point_mass": [],
    }
    with progress_bar(total=len(configs) + 1, desc="bench", enabled=progress) as bar:
        for n, with_feedback in configs:
            bar.set_postfix_str(f"N_a={n} {'with' if with_feedback else 'without'} feedback")
            result["point_mass"].append(_measure(n, with_feedback, steps))
            bar.update()
        bar.set_postfix_str("CartPole initial training")
        result["cartpole"] = _cartpole_training()
        bar.update()
        if latency:
            bar.set_postfix_str("teaching runs: latency and threads")
            result["latency"] = _latency(
                steps, steps if thread_steps is None else thread_steps, latency_samples
            )
    if out is not None:
        atomic.write_json(out, result)
    return result


def _settings(steps: int) -> dict[str, Any]:
    """The benchmark's settings, for the JSON."""
    wrapper = {k: list(v) if isinstance(v, tuple) else v for k, v in WRAPPER_SETTINGS.items()}
    return {
        "env": "PointMassEnv",
        "steps": steps,
        "warmup_steps": WARMUP_STEPS,
        "feedback_space": list(FEEDBACK_NAMES),
        "wrapper": wrapper,
    }


def _fmt(value: float | None, width: int = 9) -> str:
    """A number right-aligned in ``width`` characters, ``-`` when missing."""
    if value is None or not np.isfinite(value):
        return "-".rjust(width)
    return f"{value:{width}.3f}" if abs(value) < 1000 else f"{value:{width}.0f}"


def _by_mode(result: dict[str, Any]) -> dict[tuple[int, bool], dict[str, Any]]:
    """The point-mass records keyed by ``(N_a, feedback)``."""
    return {(r["n_action_samples"], r["feedback"]): r for r in result.get("point_mass", [])}


def _row(n: int, fb: dict[str, Any], nofb: dict[str, Any]) -> str:
    """One table row: N_a and its numbers."""
    cells = [
        fb.get("wrapper_ms", {}).get("median"),
        fb.get("wrapper_ms", {}).get("p95"),
        nofb.get("wrapper_ms", {}).get("median"),
        nofb.get("wrapper_ms", {}).get("p95"),
        fb.get("predict_ms", {}).get("median"),
        fb.get("inner_env_ms", {}).get("median"),
        fb.get("ratio"),
        nofb.get("ratio"),
        fb.get("episode_end_ms", {}).get("median"),
    ]
    return f"{n:>6} " + " ".join(_fmt(c) for c in cells)


def _header(result: dict[str, Any]) -> list[str]:
    """The title lines and column headings."""
    settings, machine = result.get("settings", {}), result.get("machine", {})
    measured = settings.get("steps", 0) - settings.get("warmup_steps", 0)
    title = (
        f"TIPSWrapper's own time per step in ms: {settings.get('env', 'PointMassEnv')}, "
        f"{measured} steps after {settings.get('warmup_steps', 0)} warm-up"
    )
    where = (
        f"torch {machine.get('torch', '?')}, {machine.get('torch_threads', '?')} torch threads, "
        f"{machine.get('cpu_count', '?')} cpus, {machine.get('date', '?')}"
    )
    groups = (
        f"{'':6} {'with feedback':^19} {'without feedback':^19} {'predict':>9} "
        f"{'inner env':>9} {'ratio to env':^19} {'ep. end':>9}"
    )
    names = ["median", "p95", "median", "p95", "median", "median", "with", "without", "median"]
    columns = f"{'N_a':>6} " + " ".join(f"{c:>9}" for c in names)
    return [title, where, "", groups, columns, "-" * len(columns)]


def format_table(result: dict[str, Any]) -> str:
    """The result of :func:`run_benchmark` as an aligned plain-text table."""
    records = _by_mode(result)
    lines = _header(result)
    for n in sorted({n for n, _ in records}):
        lines.append(_row(n, records.get((n, True), {}), records.get((n, False), {})))
    lines += [
        "",
        "predict and inner env: median of the with-feedback run; ratio: wrapper median / inner",
        "env median. Without feedback was measured at each N_a (it does not depend on N_a).",
        "ep. end: median wrapper time of the with-feedback steps that end an episode (FDM",
        "re-training); those steps are included in the median and p95 columns too.",
    ]
    cart = result.get("cartpole")
    if cart:
        lines += [
            "",
            f"{cart['env_id']} preset, initial training (first reset): "
            f"{cart['initial_training_s']:.2f} s",
            f"  = {cart['n_exploration_steps']} exploration steps + "
            f"{cart['fdm_initial_updates']} FDM updates",
        ]
    if result.get("latency"):
        lines += ["", *_latency_table(result["latency"])]
    return "\n".join(lines)


def _latency_table(latency: dict[str, Any]) -> list[str]:
    """The whole-run timings and the thread comparison as table lines."""
    names = ["median", "p99", "max", "fb med", "end max", "median", "median", "max"]
    lines = [
        "Teaching runs, wall time in ms (episode ends included, after the first reset)",
        f"{'':31} {'step':^39} {'predict':>7} {'loop':^15}",
        f"{'configuration':26} {'ovl':>3} " + " ".join(f"{c:>7}" for c in names) + " ahead",
    ]
    lines.append("-" * len(lines[-1]))
    for row in latency.get("runs", []):
        step, loop = row["step_ms"], row["loop_ms"]
        cells = [
            step["median"], step["p99"], step["max"], row["step_feedback_ms"]["median"],
            row["step_episode_end_ms"]["max"], row["predict_ms"]["median"],
            loop["median"], loop["max"],
        ]  # fmt: skip
        mode = "on" if row["overlap"] else "off"
        label = str(row["config"])[:26]
        ahead = _share(row.get("prepared_ahead"), row["feedback_steps"])
        share = "-".rjust(6) if ahead is None else f"{ahead:6.2f}"
        lines.append(f"{label:26} {mode:>3} " + " ".join(_fmt(c, 7) for c in cells) + share)
    lines += [
        "ovl off: the paper's loop, learning inside step (the reference rows). m=4: the FDM",
        f"update spread over the next episode's steps, {SPREAD} gradient steps a step. fb med: the",
        "median step with feedback; end max: the slowest step ending an episode; loop:",
        "predict + step (+ reset), predict waiting for the policy's updates when overlapping.",
        "50 Hz: a step every 20 ms, as a person teaches. ahead: the share of feedback steps",
        "whose FDM predictions were made beside the loop after the step before.",
    ]
    lines += _key_wait_lines(latency.get("key_wait") or [])
    threads = latency.get("threads") or []
    if threads:
        lines += ["", "Default threads vs one thread (the README's example, whole run):"]
        for row in threads:
            label = (
                f"torch's default, {row['threads_used']} threads"
                if row["torch_threads"] is None
                else "one thread (the wrapper's)"
            )
            lines.append(
                f"  {label:27} {row['steps']} steps {row['run_s']:7.2f} s, first reset "
                f"{row['first_reset_s']:6.2f} s, loop median {_fmt(row['loop_ms']['median'], 6)} ms"
            )
    return lines


def _share(part: int | None, whole: int) -> float | None:
    """``part / whole``, or ``None`` when unknown or ``whole`` is 0."""
    return None if part is None or not whole else part / whole


def _key_wait_lines(rows: list[dict[str, Any]]) -> list[str]:
    """The key-to-action waits in the teaching window as table lines."""
    if not rows:
        return []
    lines = ["", "Key press to executed action in the teaching window, ms (posted key events):"]
    for row in rows:
        wait = row["wait_ms"]
        lines.append(
            f"  FDM update {row['schedule']:6} {row['presses']:4} presses over {row['episodes']} "
            f"episodes at {row['fps']:g} fps, countdown {row['countdown_s']:g} s: median "
            f"{_fmt(wait['median'], 7)}, p99 {_fmt(wait['p99'], 7)}, max {_fmt(wait['max'], 7)} "
            f"(target <= {row['period_ms'] + 5:g})"
        )
    return lines
