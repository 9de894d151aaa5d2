"""Runs side by side: learning curves banded over seeds, feedback rate, model error, a table.

Runs that differ only in their seed form one group (the same env, method, teacher and
wrapper settings); each group is one curve, its mean over the seeds with a band of one
standard deviation. :func:`compare_runs` draws the figure and writes the table beside
it; ``tips-gym plot RUN...`` is the same.
"""

from __future__ import annotations

import csv
import io
import json
import os
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from tips_gym.core import atomic
from tips_gym.runs.folder import METRICS_FILE, MODEL, MetricsFile, read_config

__all__ = [
    "TABLE_COLUMNS",
    "Comparison",
    "RunGroup",
    "compare_runs",
    "format_table",
    "group_runs",
    "summary_table",
]

#: The columns of the table, one row per group.
TABLE_COLUMNS = (
    "group", "env_id", "runs", "seeds", "episodes", "final_return_mean", "final_return_std",
    "final_eval_return_mean", "final_eval_return_std", "feedback_rate_mean",
    "feedback_steps_mean", "final_model_error_e",
)  # fmt: skip
#: What sets runs apart beyond their seed (entries of config.json).
_SAME = ("env_id", "method", "teacher", "teacher_model", "noise", "overrides", "preset")


@dataclass
class RunGroup:
    """Runs that differ only in their seed: per run, its metrics columns and model error."""

    label: str
    env_id: str
    runs: list[Path] = field(default_factory=list)
    seeds: list[int] = field(default_factory=list)
    columns: list[dict[str, np.ndarray]] = field(default_factory=list)

    def stacked(self, column: str) -> np.ndarray:
        """``column`` of every run, one row per run, NaN past a run's last episode."""
        found = [c[column] for c in self.columns if column in c]
        if not found:
            return np.empty((0, 0))
        out = np.full((len(found), max(len(f) for f in found)), np.nan)
        for row, values in zip(out, found, strict=True):
            row[: len(values)] = values
        return out


def group_runs(runs: Sequence[str | os.PathLike[str]]) -> list[RunGroup]:
    """The runs grouped by everything but their seed, in the order they were given.

    Raises:
        ValueError: No runs, a folder that is not a run, or a run without finished episodes.

    """
    if not runs:
        raise ValueError("compare needs at least one run folder")
    groups: dict[str, RunGroup] = {}
    for given in runs:
        run = Path(given)
        config = read_config(run)
        columns = _columns(run)
        key = json.dumps({k: config.get(k) for k in _SAME}, sort_keys=True)
        if key not in groups:
            groups[key] = RunGroup(_label(config), str(config["env_id"]))
        group = groups[key]
        group.runs.append(run)
        group.seeds.append(int(config["seed"]))
        group.columns.append(columns)
    _disambiguate(list(groups.values()))
    return list(groups.values())


def _columns(run: Path) -> dict[str, np.ndarray]:
    """A run's per-episode numbers: metrics.csv's columns and ``model_error_e``."""
    rows = MetricsFile.read(run / METRICS_FILE)
    if not rows:
        raise ValueError(f"{run} has no finished episodes in {METRICS_FILE}")
    columns = {
        name: np.array([float(r[name]) if r.get(name) else np.nan for r in rows])
        for name in ("return", "normalised_return", "feedback_rate", "feedback_steps",
                     "eval_return_mean", "eval_normalised_return")
    }  # fmt: skip
    error = _model_error(run, len(rows))
    if error is not None:
        columns["model_error_e"] = error
    return columns


def _model_error(run: Path, episodes: int) -> np.ndarray | None:
    """The FDM's held-out error per episode in units of ``e`` (largest coordinate)."""
    path = run / MODEL
    if not path.is_file():
        return None
    try:
        model = json.loads(path.read_text())
        e = np.asarray(model["error_constant"], dtype=float)
        out = np.full(episodes, np.nan)
        for entry in model["episodes"]:
            if 0 <= int(entry["episode"]) < episodes:
                out[int(entry["episode"])] = np.max(np.asarray(entry["error"]) / e)
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"{path} is not a model report: {exc}") from exc
    return out


def _label(config: dict[str, Any]) -> str:
    """``method teacher`` with the teacher model and the changed settings, if any."""
    parts = [str(config.get("method", "tips")), str(config["teacher"])]
    if config.get("teacher_model", "oracle") != "oracle":
        parts.append(str(config["teacher_model"]))
    overrides = config.get("overrides") or {}
    parts += [f"{k}={json.dumps(v)}" for k, v in sorted(overrides.items())]
    return " ".join(parts)


def _disambiguate(groups: list[RunGroup]) -> None:
    """Name the env in the labels when the groups span several; number equal labels."""
    if len({g.env_id for g in groups}) > 1:
        for g in groups:
            g.label = f"{g.env_id} {g.label}"
    seen: dict[str, int] = {}
    for g in groups:
        seen[g.label] = seen.get(g.label, 0) + 1
        if seen[g.label] > 1:
            g.label = f"{g.label} ({seen[g.label]})"


class Comparison(NamedTuple):
    """What :func:`compare_runs` wrote: the figure, the table file and the table's rows."""

    figure: Path
    table: Path
    rows: list[dict[str, Any]]


def compare_runs(
    runs: Sequence[str | os.PathLike[str]], out: str | os.PathLike[str] = "compare.png"
) -> Comparison:
    """Draw the runs side by side into ``out`` and write the table beside it as ``.csv``.

    The figure has the return per episode (the normalised return when the runs are of
    several envs; the policy alone, dashed, where the runs of a group evaluated it),
    the feedback rate, and the FDM's held-out error in units of ``e`` (methods with an
    FDM); each group is its mean over seeds with a band of ± one standard deviation.
    The table has a row per group (:data:`TABLE_COLUMNS`, :func:`summary_table`).

    Raises:
        ValueError: See :func:`group_runs`; an ``out`` whose folder does not exist.

    """
    groups = group_runs(runs)
    figure = Path(out)
    if not figure.parent.is_dir():
        raise ValueError(f"the folder of {figure} does not exist")
    table, rows = figure.with_suffix(".csv"), summary_table(groups)
    atomic.save_figure(_figure(groups), figure, dpi=100)
    atomic.write_text(table, _csv(rows))
    return Comparison(figure, table, rows)


def _figure(groups: list[RunGroup]) -> Figure:
    normalised = len({g.env_id for g in groups}) > 1
    panels = ["return", "feedback"] + (["model"] if _any(groups, "model_error_e") else [])
    fig = Figure(figsize=(7.0, 2.6 * len(panels) + 0.6))  # no pyplot: the backend stays
    axes = fig.subplots(len(panels), 1, sharex=True, squeeze=False)[:, 0]
    prefix = "normalised_" if normalised else ""
    for i, group in enumerate(groups):
        colour = f"C{i % 10}"
        _band(axes[0], group.stacked(f"{prefix}return"), colour, f"{group.label} (teaching)")
        evaluated = group.stacked("eval_normalised_return" if normalised else "eval_return_mean")
        if evaluated.size and not np.isnan(evaluated).all():
            _band(axes[0], evaluated, colour, f"{group.label} (policy alone)", "--")
        _band(axes[1], 100 * group.stacked("feedback_rate"), colour, group.label)
        if "model" in panels:
            _band(axes[2], group.stacked("model_error_e"), colour, group.label)
    axes[0].set_ylabel("normalised return" if normalised else "return")
    axes[0].legend(loc="best", fontsize="small")
    axes[1].set_ylabel("feedback rate (% of steps)")
    axes[1].set_ylim(bottom=0)
    if "model" in panels:
        axes[2].set_ylabel("model error (× e)")
        axes[2].set_ylim(bottom=0)
    axes[-1].set_xlabel("episode")
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[-1].xaxis.set_major_locator(MaxNLocator(integer=True))
    fig.suptitle("runs side by side: the mean over seeds, a band of ± one std")
    fig.tight_layout()
    return fig


def _any(groups: list[RunGroup], column: str) -> bool:
    return any(column in c for g in groups for c in g.columns)


def _band(ax: Axes, values: np.ndarray, colour: str, label: str, style: str = "-") -> None:
    """The mean over rows (episodes from 1) and, with two rows or more, ± one std."""
    if not values.size or np.isnan(values).all():
        return
    episodes = np.arange(1, values.shape[1] + 1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # an episode no run reached: NaN
        mean = np.nanmean(values, axis=0)
        std = np.nanstd(values, axis=0)
    ax.plot(episodes, mean, style, color=colour, label=label)
    if values.shape[0] > 1:
        ax.fill_between(episodes, mean - std, mean + std, color=colour, alpha=0.2, linewidth=0)


def summary_table(groups: list[RunGroup]) -> list[dict[str, Any]]:
    """One row per group (:data:`TABLE_COLUMNS`): final values are each run's last episode."""
    table = []
    for g in groups:
        final = _finals(g, "return")
        evals = _finals(g, "eval_return_mean")
        errors = _finals(g, "model_error_e")
        row = {
            "group": g.label, "env_id": g.env_id, "runs": len(g.runs),
            "seeds": " ".join(map(str, g.seeds)),
            "episodes": " ".join(str(len(c["return"])) for c in g.columns),
            "final_return_mean": _mean(final), "final_return_std": _std(final),
            "final_eval_return_mean": _mean(evals), "final_eval_return_std": _std(evals),
            "feedback_rate_mean": _mean(np.concatenate([c["feedback_rate"] for c in g.columns])),
            "feedback_steps_mean": _mean(np.array([np.nansum(c["feedback_steps"])
                                                   for c in g.columns])),
            "final_model_error_e": _mean(errors),
        }  # fmt: skip
        table.append(row)
    return table


def _finals(group: RunGroup, column: str) -> np.ndarray:
    """Each run's last finite value of ``column`` (none where it has none)."""
    out = []
    for columns in group.columns:
        values = columns.get(column)
        if values is not None and np.isfinite(values).any():
            out.append(values[np.isfinite(values)][-1])
    return np.array(out)


def _mean(values: np.ndarray) -> float | None:
    finite = values[np.isfinite(values)]
    return round(float(finite.mean()), 6) if finite.size else None


def _std(values: np.ndarray) -> float | None:
    finite = values[np.isfinite(values)]
    return round(float(finite.std()), 6) if finite.size else None


def _csv(table: list[dict[str, Any]]) -> str:
    text = io.StringIO()
    writer = csv.DictWriter(text, TABLE_COLUMNS, lineterminator="\n")
    writer.writeheader()
    writer.writerows({k: "" if v is None else v for k, v in row.items()} for row in table)
    return text.getvalue()


def format_table(table: list[dict[str, Any]]) -> str:
    """The table as aligned text lines: group, runs, final return, feedback, model error."""
    lines = [f"{'group':<40} {'runs':>4} {'final return':>18} {'policy alone':>18} "
             f"{'feedback':>9} {'model error':>11}"]  # fmt: skip
    for row in table:
        lines.append(
            f"{row['group'][:40]:<40} {row['runs']:>4} "
            f"{_pm(row['final_return_mean'], row['final_return_std']):>18} "
            f"{_pm(row['final_eval_return_mean'], row['final_eval_return_std']):>18} "
            f"{_percent(row['feedback_rate_mean']):>9} {_e(row['final_model_error_e']):>11}"
        )
    return "\n".join(lines)


def _pm(mean: float | None, std: float | None) -> str:
    return "-" if mean is None else f"{mean:.1f} ± {std or 0.0:.1f}"


def _percent(value: float | None) -> str:
    return "-" if value is None else f"{100 * value:.1f}%"


def _e(value: float | None) -> str:
    return "-" if value is None else f"{value:.2f} e"
