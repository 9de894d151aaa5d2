"""The run's learning-curve figure: return and feedback rate per episode."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from tips_gym.core import atomic
from tips_gym.runs.folder import CONFIG, FIGURE, METRICS_FILE, MetricsFile

__all__ = ["plot_learning_curve"]


def plot_learning_curve(run: str | os.PathLike[str]) -> Path | None:
    """Draw return and feedback rate per episode from ``metrics.csv`` into the run folder.

    The teaching episodes' returns include the teacher's corrections; where the run
    evaluated its policy alone (``eval_episodes``), those returns are drawn beside them
    (mean ± std), and the title says which curve shows what was learnt.
    """
    run = Path(run)
    rows = MetricsFile.read(run / METRICS_FILE)
    if not rows:
        return None
    episodes = [int(r["episode"]) + 1 for r in rows]
    fig = Figure(figsize=(6.4, 5.2))  # no pyplot: the user's backend stays as it is
    top, bottom = fig.subplots(2, 1, sharex=True)
    top.plot(
        episodes, [float(r["return"]) for r in rows], "o-", label="teaching episode (teacher helps)"
    )
    evals = [(e, float(r["eval_return_mean"]), float(r["eval_return_std"]))
             for e, r in zip(episodes, rows, strict=True) if r.get("eval_return_mean")]  # fmt: skip
    if evals:
        x, mean, std = (np.array(v) for v in zip(*evals, strict=True))
        top.errorbar(
            x, mean, yerr=std, fmt="s--", capsize=3, label="policy alone (evaluation, mean ± std)"
        )
    top.set_ylabel("return")
    config_path = run / CONFIG
    if config_path.exists():
        low, high = json.loads(config_path.read_text()).get("return_range", (None, None))
        if low is not None and high is not None:
            margin = 0.05 * (high - low)
            top.set_ylim(
                min(low, top.get_ylim()[0]) - margin, max(high, top.get_ylim()[1]) + margin
            )
    top.legend(loc="best")
    top.grid(alpha=0.3)
    bottom.plot(episodes, [100 * float(r["feedback_rate"]) for r in rows], "o-", color="C2")
    bottom.set_ylabel("feedback rate (% of steps)")
    bottom.set_ylim(bottom=0)
    bottom.set_xlabel("episode")
    bottom.grid(alpha=0.3)
    fig.suptitle(_title(run.name, bool(evals)))
    fig.tight_layout()
    atomic.save_figure(fig, run / FIGURE, dpi=100)
    return run / FIGURE


def _title(name: str, evaluated: bool) -> str:
    if evaluated:
        return f"{name}: the policy alone shows what was learnt"
    return f"{name}: teaching returns include the teacher's help (no evaluation episodes)"
