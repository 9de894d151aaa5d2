"""Tables, figures and the results page of a ``tips-gym reproduce`` study folder.

Everything here is computed from the job folders (``<out>/jobs/*/*/``): their
``result.json`` and, for the methods with teaching episodes, ``run/metrics.csv``.

* ``episodes.csv``: one row per teacher model, method, task, seed and teaching (or
  demonstration) episode; ``summary.csv``: one row per job; ``claims.csv``: the paper's
  claims, checked per teacher model and task; ``paired.csv``: TIPS minus D-COACH, seed
  by seed, with 95 % intervals (:mod:`tips_gym.study.paired`); ``effort.csv``: the
  teacher's effort per method (``tips_gym.study.effort``).
* ``figures/final-normalised-return.png``: normalised final return per method and
  task (mean ± standard error over seeds); ``figures/learning-curves.png``: TIPS's and
  D-COACH's policy-alone normalised return per teaching episode, and their feedback
  rates below. A study with the fair teachers adds the same two figures with ``-fair``
  in their names.

``tips_gym.study.page`` writes the results page from these files.
"""

from __future__ import annotations

import csv
import json
import math
import os
from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from tips_gym.core import atomic
from tips_gym.study import effort as teacher_effort
from tips_gym.study import reproduce as rp
from tips_gym.study.paired import paired_difference

__all__ = [
    "CLAIM_COLUMNS",
    "EFFORT_COLUMNS",
    "EPISODE_COLUMNS",
    "EQUIVALENCE_MARGIN",
    "PAIRED_COLUMNS",
    "SUMMARY_COLUMNS",
    "VERDICTS",
    "as_float",
    "build",
    "cell",
    "claims",
    "effort",
    "figure_names",
    "format_claims",
    "format_summary",
    "format_table",
    "judge",
    "mean_se",
    "of_model",
    "paired",
    "teacher_models",
]

EPISODE_COLUMNS = [
    "method", "env_id", "seed", "episode", "return", "normalised_return",
    "eval_normalised_return", "feedback_rate", "steps", "seconds", "feedback_steps",
    "key_presses", "teacher_model",
]  # fmt: skip
SUMMARY_COLUMNS = [
    "method", "env_id", "seed", "status", "final_return", "final_normalised_return",
    "auc_20", "wall_seconds", "error", "teacher_model", "feedback_signals", "key_presses",
    "episodes_to_threshold", "signals_to_threshold", "presses_to_threshold",
]  # fmt: skip
CLAIM_COLUMNS = [
    "env_id", "claim", "measure", "tips_mean", "tips_se", "tips_n", "method",
    "other_mean", "other_se", "other_n", "difference", "low", "high", "n", "margin",
    "holds", "teacher_model",
]  # fmt: skip
PAIRED_COLUMNS = [
    "teacher_model", "env_id", "measure", "tips_mean", "dcoach_mean", "difference", "low",
    "high", "n", "tips_better", "tips_worse",
]  # fmt: skip
EFFORT_COLUMNS = [
    "teacher_model", "env_id", "method", "n", "feedback_signals", "key_presses",
    "reached", "episodes_to_threshold", "signals_to_threshold", "presses_to_threshold",
]  # fmt: skip
#: The methods whose effort is reported (a teacher gives feedback or commands the state).
EFFORT_METHODS = ("tips", "dcoach", "teleop-state")

#: Tasks where claim (i) compares the AUC; elsewhere it compares the final return.
AUC_TASKS = ("CartPole-v1", "TIPS/ReacherFixedTarget-v0")
#: Claim (ii): TIPS's final normalised return is at least these methods'.
FINAL_RIVALS = ("teleop-action", "bc", "gail")
#: Reported beside claim (ii), not part of it.
REPORTED = ("teleop-state",)

LABELS = {
    "tips": "TIPS",
    "dcoach": "D-COACH",
    "teleop-action": "teleop (action)",
    "teleop-state": "teleop (state)",
    "bc": "BC",
    "gail": "GAIL",
}
SHORT = {
    "CartPole-v1": "CartPole",
    "TIPS/ReacherFixedTarget-v0": "Reacher",
    "LunarLanderContinuous-v3": "LunarLander",
}
FIGURES = ("final-normalised-return.png", "learning-curves.png")


def figure_names(model: str) -> tuple[str, str]:
    """The two figures of one teacher model (the oracle's keep :data:`FIGURES`' names)."""
    if model == "oracle":
        return FIGURES
    return tuple(name.replace(".png", f"-{model}.png") for name in FIGURES)  # type: ignore[return-value]


#: The bar chart's axis stops here; a bar below it is labelled with its value.
FLOOR = -0.5


# ------------------------------------------------------------------------------ tables


def collect(out: str | os.PathLike[str]) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """The episode rows and the summary rows of the study folder ``out``, in plan order.

    A job without a ``result.json`` yet is listed with status ``missing``.
    """
    out = Path(out)
    episodes, summary = [], []
    for job in rp.load_plan(out):
        folder = rp.job_folder(out, job)
        try:
            result = json.loads((folder / rp.RESULT).read_text())
        except (OSError, json.JSONDecodeError):
            result = {"status": "missing"}
        if result.get("job") not in (None, job.to_dict()):
            result = {"status": "missing"}
        summary.append(
            {
                "method": job.method,
                "env_id": job.env_id,
                "seed": job.seed,
                "status": result.get("status", "missing"),
                **{key: result.get(key) for key in SUMMARY_COLUMNS[4:8]},
                "error": _one_line(result.get("error")),
                "teacher_model": job.teacher_model,
                **{key: result.get(key) for key in SUMMARY_COLUMNS[10:]},
            }
        )
        if job.method in rp.IMITATION or result.get("status") != "ok":
            continue
        presses = result.get("episode_key_presses") or []
        rows = [
            {
                "method": job.method,
                "env_id": job.env_id,
                "seed": job.seed,
                **{key: row.get(key, "") for key in EPISODE_COLUMNS[3:11]},
                "key_presses": presses[index] if index < len(presses) else None,
                "teacher_model": job.teacher_model,
            }
            for index, row in enumerate(_job_metrics(folder))
        ]
        episodes += rows
        summary[-1].update(_to_threshold(rows, learner=job.method in rp.LEARNERS))
    return episodes, summary


def _job_metrics(folder: Path) -> list[dict[str, str]]:
    """The rows of a finished job's ``run/metrics.csv``, every one whole.

    Raises:
        ValueError: The file is missing, or a line is torn or has extra fields (naming
            the file and line, and how to teach the job again).

    """
    metrics = folder / "run" / "metrics.csv"
    again = f"delete {folder} and rerun the study's command to teach the job again"
    if not metrics.is_file():
        raise ValueError(f"{folder / rp.RESULT} says ok, but {metrics} is missing; {again}")
    with metrics.open(newline="") as handle:
        reader = csv.DictReader(handle)
        rows = []
        for row in reader:
            if None in row or None in row.values():
                raise ValueError(
                    f"{metrics}, line {reader.line_num}: not a whole row of "
                    f"{len(reader.fieldnames or ())} fields; {again}"
                )
            rows.append(row)
    return rows


def _to_threshold(rows: list[dict[str, Any]], learner: bool) -> dict[str, Any]:
    """Episodes, signals and presses until the curve reaches the effort threshold.

    The curve is the policy-alone evaluation of a learner, the demonstrator's own
    normalised return for tele-operation (``tips_gym.study.effort.until``).
    """
    if any(row["key_presses"] is None for row in rows):
        return {}
    column = "eval_normalised_return" if learner else "normalised_return"
    effort = [
        {"feedback_signals": int(row["feedback_steps"] or 0), "key_presses": row["key_presses"]}
        for row in rows
    ]
    reached = teacher_effort.until(effort, [as_float(row[column]) for row in rows])
    return {
        "episodes_to_threshold": reached["episodes"],
        "signals_to_threshold": reached["feedback_signals"],
        "presses_to_threshold": reached["key_presses"],
    }


def _one_line(text: Any) -> str:
    if not text:
        return ""
    line = str(text).strip().splitlines()[-1] if str(text).strip() else ""
    return line[:200]


def mean_se(values: Sequence[float | None]) -> tuple[float | None, float | None, int]:
    """Mean, standard error (sample std / sqrt(n); None for n < 2) and n of the finite values."""
    finite = [float(v) for v in values if v is not None and math.isfinite(float(v))]
    n = len(finite)
    if n == 0:
        return None, None, 0
    mean = sum(finite) / n
    if n < 2:
        return mean, None, n
    var = sum((v - mean) ** 2 for v in finite) / (n - 1)
    return mean, math.sqrt(var / n), n


def _group(
    summary: list[dict[str, Any]], key: str
) -> dict[tuple[str, str], tuple[float | None, float | None, int]]:
    values: dict[tuple[str, str], list[float | None]] = defaultdict(list)
    for row in summary:
        ok = row["status"] == "ok"
        values[(row["env_id"], row["method"])].append(as_float(row[key]) if ok else None)
    return {k: mean_se(v) for k, v in values.items()}


def teacher_models(rows: Sequence[dict[str, Any]]) -> list[str]:
    """The teacher models of the rows, the oracle first."""
    found = {row.get("teacher_model") or "oracle" for row in rows}
    return [m for m in rp.TEACHER_MODELS if m in found] + sorted(found - set(rp.TEACHER_MODELS))


def of_model(rows: Sequence[dict[str, Any]], model: str) -> list[dict[str, Any]]:
    """The rows of one teacher model (rows without one are the oracle's)."""
    return [row for row in rows if (row.get("teacher_model") or "oracle") == model]


def claims(summary: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The paper's claims per teacher model and task (:func:`claims_of`), tagged with the model."""
    return [
        {**row, "teacher_model": model}
        for model in teacher_models(summary)
        for row in claims_of(of_model(summary, model))
    ]


def claims_of(summary: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The paper's claims per task, from the summary rows of one teacher model.

    Each claim is judged by one rule, on the paired difference TIPS minus the other
    method over the seeds both have (a 95 % Student-t interval, :func:`judge`):

    - (i) CartPole and Reacher: TIPS's AUC over the first 20 episodes is above
      D-COACH's; other tasks (LunarLander, where the paper reports the two as similar):
      TIPS's final normalised return is equivalent to D-COACH's within
      :data:`EQUIVALENCE_MARGIN`.
    - (ii) Every task: TIPS's final normalised return is above tele-operation's (action
      space), BC's and GAIL's; tele-operation in state space is reported beside it.
    """
    final, auc = _group(summary, "final_normalised_return"), _group(summary, "auc_20")
    envs = list(dict.fromkeys(row["env_id"] for row in summary))
    methods = {row["method"] for row in summary}
    rows = []
    for env_id in envs:
        if "tips" not in methods:
            continue
        if "dcoach" in methods:
            if env_id in AUC_TASKS:
                rows.append(_claim(summary, env_id, "(i)", "auc_20", auc, "dcoach"))
            else:
                rows.append(_claim(summary, env_id, "(i)", "final", final, "dcoach",
                                   margin=EQUIVALENCE_MARGIN))  # fmt: skip
        for other in (*FINAL_RIVALS, *REPORTED):
            if other in methods:
                label = "(ii)" if other in FINAL_RIVALS else "reported"
                rows.append(_claim(summary, env_id, label, "final", final, other))
    return rows


#: The margin of an equivalence claim, in normalised return: "similar" means the paired
#: interval of the difference lies within +-0.1 (a tenth of the task's return range).
EQUIVALENCE_MARGIN = 0.1
#: The verdicts of a claim (:func:`judge`).
VERDICTS = ("yes", "no", "not separated", "not shown", "n/a")


def judge(low: float | None, high: float | None, margin: float | None = None) -> str:
    """A claim's verdict from the interval ``[low, high]`` of TIPS minus the other.

    A claim that TIPS is above: ``yes`` when the interval lies above 0, ``no`` when it
    lies below, ``not separated`` when it holds 0. An equivalence claim (``margin``):
    ``yes`` when the interval lies within ``+-margin``, ``no`` when it lies wholly
    outside, ``not shown`` when it crosses an edge. ``n/a``: no interval (a side
    without values, or fewer than two paired seeds).
    """
    if low is None or high is None or not (math.isfinite(low) and math.isfinite(high)):
        return "n/a"
    if margin is None:
        return "yes" if low > 0 else "no" if high < 0 else "not separated"
    if -margin < low and high < margin:
        return "yes"
    return "no" if high < -margin or low > margin else "not shown"


def _claim(
    summary: list[dict[str, Any]],
    env_id: str,
    claim: str,
    measure: str,
    table: dict[tuple[str, str], tuple[float | None, float | None, int]],
    other: str,
    margin: float | None = None,
) -> dict[str, Any]:
    t_mean, t_se, t_n = table.get((env_id, "tips"), (None, None, 0))
    o_mean, o_se, o_n = table.get((env_id, other), (None, None, 0))
    key = "auc_20" if measure == "auc_20" else "final_normalised_return"
    theirs, ours = (
        _by_seed([r for r in summary if (r["env_id"], r["method"]) == (env_id, m)], key)
        for m in (other, "tips")
    )
    diff = paired_difference(theirs, ours)
    low, high = (None, None) if diff is None else (diff.low, diff.high)
    return {
        "env_id": env_id,
        "claim": claim,
        "measure": measure,
        "tips_mean": t_mean,
        "tips_se": t_se,
        "tips_n": t_n,
        "method": other,
        "other_mean": o_mean,
        "other_se": o_se,
        "other_n": o_n,
        "difference": None if diff is None else diff.mean,
        "low": low,
        "high": high,
        "n": 0 if diff is None else diff.n,
        "margin": margin,
        "holds": judge(low, high, margin),
    }


def _claim_text(row: dict[str, Any]) -> str:
    other = LABELS.get(row["method"], row["method"])
    what = "AUC₂₀" if row["measure"] == "auc_20" else "final"
    if row["margin"] is not None:
        return f"{what}: TIPS ≈ {other} (± {row['margin']:g})"
    return f"{what}: TIPS > {other}"


def paired(summary: list[dict[str, Any]], confidence: float = 0.95) -> list[dict[str, Any]]:
    """TIPS minus D-COACH, seed by seed, per teacher model, task and measure.

    Measures: ``auc_20`` and ``final`` (the final normalised return); each row has both
    means, the mean difference with its ``confidence`` interval and the seeds on which
    TIPS is ahead and behind (:func:`~tips_gym.study.paired.paired_difference`).
    """
    rows = []
    for model in teacher_models(summary):
        mine = of_model(summary, model)
        for env_id in dict.fromkeys(row["env_id"] for row in mine):
            arms = {
                method: [r for r in mine if r["env_id"] == env_id and r["method"] == method]
                for method in ("tips", "dcoach")
            }
            if not arms["tips"] or not arms["dcoach"]:
                continue
            for measure, key in (("auc_20", "auc_20"), ("final", "final_normalised_return")):
                tips, dcoach = (_by_seed(arms[m], key) for m in ("tips", "dcoach"))
                diff = paired_difference(dcoach, tips, confidence)
                rows.append(
                    {
                        "teacher_model": model,
                        "env_id": env_id,
                        "measure": measure,
                        "tips_mean": mean_se(list(tips.values()))[0],
                        "dcoach_mean": mean_se(list(dcoach.values()))[0],
                        "difference": None if diff is None else diff.mean,
                        "low": None if diff is None else diff.low,
                        "high": None if diff is None else diff.high,
                        "n": 0 if diff is None else diff.n,
                        "tips_better": 0 if diff is None else diff.better,
                        "tips_worse": 0 if diff is None else diff.worse,
                    }
                )
    return rows


def _by_seed(rows: list[dict[str, Any]], key: str) -> dict[int, float | None]:
    return {int(r["seed"]): as_float(r[key]) if r["status"] == "ok" else None for r in rows}


def effort(summary: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The teacher's effort per teacher model, task and method (:data:`EFFORT_METHODS`).

    Means over the finished jobs of the feedback signals and key presses of the whole
    run, how many jobs reached the effort threshold
    (``tips_gym.study.effort.THRESHOLD``), and for those the mean episodes, signals
    and presses it took.
    """
    rows = []
    for model in teacher_models(summary):
        mine = [r for r in of_model(summary, model) if r["status"] == "ok"]
        for env_id in dict.fromkeys(row["env_id"] for row in mine):
            for method in EFFORT_METHODS:
                jobs = [r for r in mine if r["env_id"] == env_id and r["method"] == method]
                if not jobs:
                    continue
                reached = [r for r in jobs if as_float(r["episodes_to_threshold"]) is not None]
                mean = lambda rs, k: mean_se([as_float(r[k]) for r in rs])[0]  # noqa: E731
                rows.append(
                    {
                        "teacher_model": model,
                        "env_id": env_id,
                        "method": method,
                        "n": len(jobs),
                        "feedback_signals": mean(jobs, "feedback_signals"),
                        "key_presses": mean(jobs, "key_presses"),
                        "reached": len(reached),
                        **{
                            key: mean(reached, key) if reached else None
                            for key in EFFORT_COLUMNS[7:]
                        },
                    }
                )
    return rows


#: The tidy tables :func:`build` writes, with their columns.
TABLES = {
    "episodes.csv": EPISODE_COLUMNS,
    "summary.csv": SUMMARY_COLUMNS,
    "claims.csv": CLAIM_COLUMNS,
    "paired.csv": PAIRED_COLUMNS,
    "effort.csv": EFFORT_COLUMNS,
}


def build(out: str | os.PathLike[str]) -> dict[str, Any]:
    """Write the :data:`TABLES` and the figures of every teacher model into ``out``.

    Returns the rows and the paths written.
    """
    out = Path(out)
    episodes, summary = collect(out)
    tables = {
        "episodes.csv": episodes,
        "summary.csv": summary,
        "claims.csv": claims(summary),
        "paired.csv": paired(summary),
        "effort.csv": effort(summary),
    }
    for name, rows in tables.items():
        _write_csv(out / name, TABLES[name], rows)
    figures = out / "figures"
    figures.mkdir(exist_ok=True)
    drawn = []
    for model in teacher_models(summary):
        bars, curves = (figures / name for name in figure_names(model))
        plot_final(of_model(summary, model), bars)
        plot_curves(of_model(episodes, model), of_model(summary, model), curves)
        drawn += [bars, curves]
    return {
        "episodes": episodes,
        "summary": summary,
        "claims": tables["claims.csv"],
        "paired": tables["paired.csv"],
        "effort": tables["effort.csv"],
        "files": [out / name for name in TABLES] + drawn,
    }


def _write_csv(path: Path, columns: list[str], rows: list[dict[str, Any]]) -> None:
    with atomic.atomic_file(path, "w", newline="") as handle:
        writer = csv.DictWriter(handle, columns, extrasaction="ignore")
        writer.writeheader()
        for row in rows:
            writer.writerow({k: cell(row.get(k)) for k in columns})


def cell(value: Any) -> Any:
    """A table cell: ``""`` for a missing value, six significant digits for a float."""
    if value is None:
        return ""
    if isinstance(value, float):
        return "" if not math.isfinite(value) else f"{value:.6g}"
    return value


def as_float(value: Any) -> float | None:
    """``value`` as a finite float (a CSV cell, a number), else ``None``."""
    try:
        number = float(value)
    except (TypeError, ValueError):
        return None
    return number if math.isfinite(number) else None


# ------------------------------------------------------------------------------ text


def _fmt(mean: float | None, se: float | None, n: int, digits: int = 2) -> str:
    if mean is None:
        return "—"
    text = f"{mean:.{digits}f}"
    if se is not None:
        text += f" ± {se:.{digits}f}"
    return text + ("" if n >= 2 or n == 0 else " (n=1)")


def _interval(diff: float | None, low: float | None, high: float | None) -> str:
    if diff is None:
        return "—"
    if low is None or high is None or not (math.isfinite(low) and math.isfinite(high)):
        return f"{diff:+.3f}"
    return f"{diff:+.3f} [{low:+.3f}, {high:+.3f}]"


def format_table(header: list[str], rows: list[list[str]], markdown: bool) -> str:
    """A Markdown table, or aligned plain text."""
    if markdown:
        lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
        lines += ["| " + " | ".join(row) + " |" for row in rows]
        return "\n".join(lines)
    widths = [max(len(str(c)) for c in col) for col in zip(header, *rows, strict=True)]
    line = lambda cells: "  ".join(str(c).ljust(w) for c, w in zip(cells, widths, strict=True))  # noqa: E731
    return "\n".join([line(header), line(["-" * w for w in widths]), *map(line, rows)])


def format_summary(summary: list[dict[str, Any]], markdown: bool = False) -> str:
    """Final normalised return (mean ± s.e. over seeds) per task and method, and AUC₂₀."""
    final, auc = _group(summary, "final_normalised_return"), _group(summary, "auc_20")
    envs = list(dict.fromkeys(row["env_id"] for row in summary))
    methods = [m for m in rp.METHODS if any(row["method"] == m for row in summary)]
    learners = [m for m in rp.LEARNERS if m in methods]
    header = ["task", *(LABELS[m] for m in methods), *(f"AUC₂₀ {LABELS[m]}" for m in learners)]
    rows = []
    for env_id in envs:
        cells = [SHORT.get(env_id, env_id)]
        cells += [_fmt(*final.get((env_id, m), (None, None, 0))) for m in methods]
        cells += [_fmt(*auc.get((env_id, m), (None, None, 0))) for m in learners]
        rows.append(cells)
    return format_table(header, rows, markdown)


def format_claims(claim_rows: list[dict[str, Any]], markdown: bool = False) -> str:
    """The claims table: task, claim, TIPS, the other method, whether it holds."""
    header = ["task", "claim", "comparison", "TIPS", "other", "TIPS − other [95 %]",
              "seeds", "holds"]  # fmt: skip
    rows = [
        [
            SHORT.get(r["env_id"], r["env_id"]),
            r["claim"],
            _claim_text(r),
            _fmt(r["tips_mean"], r["tips_se"], r["tips_n"]),
            _fmt(r["other_mean"], r["other_se"], r["other_n"]),
            _interval(r.get("difference"), r.get("low"), r.get("high")),
            str(r.get("n") or 0),
            r["holds"],
        ]
        for r in claim_rows
    ]
    return format_table(header, rows, markdown)


def format_status(summary: list[dict[str, Any]]) -> str:
    """One line per job that is not ``ok``."""
    return "\n".join(
        f"{row['status']}: {row['method']} on {row['env_id']} seed {row['seed']}"
        + (
            ""
            if (row.get("teacher_model") or "oracle") == "oracle"
            else f", {row['teacher_model']} teacher"
        )
        + (f": {row['error']}" if row["error"] else "")
        for row in summary
        if row["status"] != "ok"
    )


# ------------------------------------------------------------------------------ figures


def _figure(figsize: tuple[float, float]) -> Any:
    """A figure with its own canvas: no pyplot, so the user's backend stays as it is."""
    from matplotlib.figure import Figure

    return Figure(figsize=figsize)


def plot_final(summary: list[dict[str, Any]], path: Path) -> Path:
    """Grouped bars: normalised final return per method per task, mean ± s.e. over seeds."""
    final = _group(summary, "final_normalised_return")
    envs = list(dict.fromkeys(row["env_id"] for row in summary))
    methods = [m for m in rp.METHODS if any(row["method"] == m for row in summary)]
    width = 0.8 / max(len(methods), 1)
    fig = _figure((max(6.4, 2.2 * len(envs) + 1.5), 4.2))
    ax = fig.subplots()
    labelled: set[str] = set()
    values = [m + (se or 0.0) for m, se, _ in final.values() if m is not None]
    values += [m - (se or 0.0) for m, se, _ in final.values() if m is not None]
    low = max(min([0.0, *values]), FLOOR) - 0.05
    high = max([1.0, *values]) + 0.1
    for i, method in enumerate(methods):
        for j, env_id in enumerate(envs):
            mean, se, _ = final.get((env_id, method), (None, None, 0))
            x = j - 0.4 + width * (i + 0.5)
            if mean is None:
                ax.text(x, 0.02, "n/a", ha="center", va="bottom", rotation=90, fontsize=7)
                continue
            label = None if method in labelled else LABELS[method]
            labelled.add(method)
            ax.bar(x, mean, width, yerr=se or 0.0, capsize=3, color=f"C{i}", label=label)
            if mean < low:  # off the axis: say how far
                ax.text(x, low + 0.02, f"{mean:.1f}", ha="center", va="bottom", rotation=90,
                        fontsize=7, color="w")  # fmt: skip
    ax.set_ylim(low, high)
    if labelled:
        ax.legend(fontsize=8, ncol=len(labelled), loc="upper center", bbox_to_anchor=(0.5, -0.08))
    ax.set_xticks(range(len(envs)), [SHORT.get(e, e) for e in envs])
    ax.axhline(0.0, color="k", lw=0.8)
    ax.axhline(1.0, color="0.5", lw=0.8, ls="--")
    ax.set_ylabel("normalised final return")
    ax.set_title("Final return per method (mean ± s.e. over seeds)")
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    atomic.save_figure(fig, path, dpi=110)
    return path


def plot_curves(episodes: list[dict[str, Any]], summary: list[dict[str, Any]], path: Path) -> Path:
    """TIPS and D-COACH per teaching episode: policy-alone normalised return, feedback rate."""
    import numpy as np
    from matplotlib.ticker import MaxNLocator

    envs = list(dict.fromkeys(row["env_id"] for row in summary))
    fig = _figure((4.2 * len(envs), 5.6))
    axes = fig.subplots(2, len(envs), sharex="col", squeeze=False)
    for j, env_id in enumerate(envs):
        top, bottom = axes[0][j], axes[1][j]
        for i, method in enumerate(rp.LEARNERS):
            rows = [r for r in episodes if r["env_id"] == env_id and r["method"] == method]
            if not rows:
                continue
            column = "eval_normalised_return"
            if all(as_float(r[column]) is None for r in rows):
                column = "normalised_return"  # no policy-alone evaluation in this study
            for key, ax, scale in ((column, top, 1.0), ("feedback_rate", bottom, 100.0)):
                by_episode: dict[int, list[float | None]] = defaultdict(list)
                for r in rows:
                    by_episode[int(r["episode"]) + 1].append(as_float(r[key]))
                x = sorted(by_episode)
                stats = [mean_se(by_episode[e]) for e in x]
                mean = np.array([np.nan if m is None else m * scale for m, _, _ in stats])
                se = np.array([0.0 if s is None else s * scale for _, s, _ in stats])
                ax.plot(x, mean, "o-", ms=3, color=f"C{i}", label=LABELS[method])
                ax.fill_between(x, mean - se, mean + se, color=f"C{i}", alpha=0.2)
        top.set_title(SHORT.get(env_id, env_id))
        top.axhline(1.0, color="0.5", lw=0.8, ls="--")
        top.grid(alpha=0.3)
        bottom.grid(alpha=0.3)
        bottom.set_ylim(bottom=0)
        bottom.set_xlabel("teaching episode")
        bottom.xaxis.set_major_locator(MaxNLocator(integer=True))
        if j == 0:
            top.set_ylabel("normalised return\n(policy alone)")
            bottom.set_ylabel("feedback rate (% of steps)")
            if top.get_legend_handles_labels()[1]:
                top.legend(fontsize=8, loc="lower right")
    fig.suptitle("Learning curves (mean ± s.e. over seeds)")
    fig.tight_layout()
    atomic.save_figure(fig, path, dpi=110)
    return path
