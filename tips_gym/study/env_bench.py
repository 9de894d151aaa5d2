"""How long an environment's own ``step`` takes, without rendering (``tips-gym bench --envs``)."""

from __future__ import annotations

import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from tips_gym import presets
from tips_gym.core.atomic import write_json
from tips_gym.core.progress import bar as progress_bar

__all__ = ["format_table", "time_env", "time_envs"]

WARMUP_STEPS = 20


def time_env(env_id: str, steps: int = 300, seed: int = 0) -> dict[str, Any]:
    """Time ``steps`` steps of uniform random actions (after a warm-up) and the resets.

    The env is made from its preset when it has one, with ``render_mode=None``.
    """
    if steps < 1:
        raise ValueError(f"steps must be at least 1, got {steps}")
    import gymnasium as gym

    env = presets.get(env_id).make_env() if env_id in presets.names() else gym.make(env_id)
    env.action_space.seed(seed)
    step_s, reset_s = [], []
    try:
        t0 = time.perf_counter()
        env.reset(seed=seed)
        reset_s.append(time.perf_counter() - t0)
        for i in range(WARMUP_STEPS + steps):
            action = env.action_space.sample()
            t0 = time.perf_counter()
            _, _, terminated, truncated, _ = env.step(action)
            if i >= WARMUP_STEPS:
                step_s.append(time.perf_counter() - t0)
            if terminated or truncated:
                t0 = time.perf_counter()
                env.reset()
                reset_s.append(time.perf_counter() - t0)
    finally:
        env.close()
    ms = 1000 * np.asarray(step_s)
    return {
        "env_id": env_id,
        "steps": steps,
        "step_ms": {"median": float(np.median(ms)), "p95": float(np.percentile(ms, 95))},
        "reset_ms": {"median": float(1000 * np.median(reset_s)), "count": len(reset_s)},
    }


def time_envs(
    env_ids: Sequence[str], steps: int = 300, out: str | Path | None = None, progress: bool = True
) -> list[dict[str, Any]]:
    """:func:`time_env` for each id; the records are also written to ``out`` as JSON."""
    records = []
    for env_id in progress_bar(env_ids, desc="env step time", unit="env", enabled=progress):
        records.append(time_env(env_id, steps))
    if out is not None:
        write_json(Path(out), records)
    return records


def format_table(records: Sequence[dict[str, Any]]) -> str:
    """The records of :func:`time_envs` as an aligned table (milliseconds)."""
    width = max([len("env"), *(len(r["env_id"]) for r in records)])
    lines = [
        f"{'env':<{width}}  {'step median':>11}  {'step p95':>9}  {'reset median':>12}",
        "-" * (width + 38),
    ]
    for r in records:
        lines.append(
            f"{r['env_id']:<{width}}  {r['step_ms']['median']:>11.2f}  "
            f"{r['step_ms']['p95']:>9.2f}  {r['reset_ms']['median']:>12.1f}"
        )
    lines.append(
        f"(ms; {records[0]['steps'] if records else 0} random-action steps each, no rendering)"
    )
    return "\n".join(lines)
