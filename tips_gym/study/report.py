"""Tables, figures and the results page of a ``tips-gym reproduce`` study folder.

Everything here is computed from the job folders (``<out>/jobs/*/*/``): their
``result.json`` and, for the methods with teaching episodes, ``run/metrics.csv``.

* ``episodes.csv``: one row per method, task, seed and teaching (or demonstration)
  episode; ``summary.csv``: one row per job; ``claims.csv``: the paper's claims,
  checked per task.
* ``figures/final-normalised-return.png``: normalised final return per method and
  task (mean ± standard error over seeds); ``figures/learning-curves.png``: TIPS's and
  D-COACH's policy-alone normalised return per teaching episode, and their feedback
  rates below.
* :func:`write_page`: a Markdown page with the tables and figures, generated.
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
from tips_gym.study import reproduce as rp

__all__ = [
    "CLAIM_COLUMNS",
    "EPISODE_COLUMNS",
    "SUMMARY_COLUMNS",
    "build",
    "claims",
    "format_claims",
    "format_summary",
    "mean_se",
    "write_page",
]

EPISODE_COLUMNS = [
    "method", "env_id", "seed", "episode", "return", "normalised_return",
    "eval_normalised_return", "feedback_rate", "steps", "seconds",
]  # fmt: skip
SUMMARY_COLUMNS = [
    "method", "env_id", "seed", "status", "final_return", "final_normalised_return",
    "auc_20", "wall_seconds", "error",
]  # fmt: skip
CLAIM_COLUMNS = [
    "env_id", "claim", "measure", "tips_mean", "tips_se", "tips_n", "method",
    "other_mean", "other_se", "other_n", "margin", "holds",
]  # fmt: skip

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
                "final_return": result.get("final_return"),
                "final_normalised_return": result.get("final_normalised_return"),
                "auc_20": result.get("auc_20"),
                "wall_seconds": result.get("wall_seconds"),
                "error": _one_line(result.get("error")),
            }
        )
        metrics = folder / "run" / "metrics.csv"
        if job.method in rp.IMITATION or result.get("status") != "ok" or not metrics.is_file():
            continue
        with metrics.open(newline="") as handle:
            for row in csv.DictReader(handle):
                episodes.append(
                    {
                        "method": job.method,
                        "env_id": job.env_id,
                        "seed": job.seed,
                        **{key: row.get(key, "") for key in EPISODE_COLUMNS[3:]},
                    }
                )
    return episodes, summary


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
        values[(row["env_id"], row["method"])].append(_float(row[key]) if ok else None)
    return {k: mean_se(v) for k, v in values.items()}


def claims(summary: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The paper's claims per task, from the summary rows.

    (i) CartPole and Reacher: TIPS's AUC over the first 20 episodes is above D-COACH's;
    other tasks (LunarLander): TIPS's final normalised return is at least D-COACH's
    minus one standard error of the difference of the two means
    (``sqrt(se_TIPS² + se_D-COACH²)``). (ii) Every task: TIPS's final normalised return
    is at least tele-operation's (action space), BC's and GAIL's; tele-operation in
    state space is reported beside it. ``holds`` is ``yes``, ``no``, or ``n/a`` when a
    side has no value (e.g. BC without a successful demonstration).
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
                rows.append(_claim(env_id, "(i)", "auc_20", auc, "dcoach", strict=True))
            else:
                rows.append(_claim(env_id, "(i)", "final", final, "dcoach", margin=True))
        for other in (*FINAL_RIVALS, *REPORTED):
            if other in methods:
                label = "(ii)" if other in FINAL_RIVALS else "reported"
                rows.append(_claim(env_id, label, "final", final, other))
    return rows


def _claim(
    env_id: str,
    claim: str,
    measure: str,
    table: dict[tuple[str, str], tuple[float | None, float | None, int]],
    other: str,
    strict: bool = False,
    margin: bool = False,
) -> dict[str, Any]:
    t_mean, t_se, t_n = table.get((env_id, "tips"), (None, None, 0))
    o_mean, o_se, o_n = table.get((env_id, other), (None, None, 0))
    slack = 0.0
    if margin:
        slack = math.sqrt((t_se or 0.0) ** 2 + (o_se or 0.0) ** 2)
    if t_mean is None or o_mean is None:
        holds = "n/a"
    elif strict:
        holds = "yes" if t_mean > o_mean else "no"
    else:
        holds = "yes" if t_mean >= o_mean - slack else "no"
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
        "margin": slack if margin else None,
        "holds": holds,
    }


def _claim_text(row: dict[str, Any]) -> str:
    other = LABELS.get(row["method"], row["method"])
    if row["measure"] == "auc_20":
        return f"AUC₂₀: TIPS > {other}"
    if row["margin"] is not None:
        return f"final: TIPS ≥ {other} − 1 s.e."
    return f"final: TIPS ≥ {other}"


def build(out: str | os.PathLike[str]) -> dict[str, Any]:
    """Write ``episodes.csv``, ``summary.csv``, ``claims.csv`` and the figures into ``out``.

    Returns the rows and the paths written.
    """
    out = Path(out)
    episodes, summary = collect(out)
    claim_rows = claims(summary)
    _write_csv(out / "episodes.csv", EPISODE_COLUMNS, episodes)
    _write_csv(out / "summary.csv", SUMMARY_COLUMNS, summary)
    _write_csv(out / "claims.csv", CLAIM_COLUMNS, claim_rows)
    figures = out / "figures"
    figures.mkdir(exist_ok=True)
    plot_final(summary, figures / FIGURES[0])
    plot_curves(episodes, summary, figures / FIGURES[1])
    return {
        "episodes": episodes,
        "summary": summary,
        "claims": claim_rows,
        "files": [out / "episodes.csv", out / "summary.csv", out / "claims.csv"]
        + [figures / name for name in FIGURES],
    }


def _write_csv(path: Path, columns: list[str], rows: list[dict[str, Any]]) -> None:
    with atomic.atomic_file(path, "w", newline="") as handle:
        writer = csv.DictWriter(handle, columns, extrasaction="ignore")
        writer.writeheader()
        for row in rows:
            writer.writerow({k: _cell(row.get(k)) for k in columns})


def _cell(value: Any) -> Any:
    if value is None:
        return ""
    if isinstance(value, float):
        return "" if not math.isfinite(value) else f"{value:.6g}"
    return value


def _float(value: Any) -> float | None:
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


def _table(header: list[str], rows: list[list[str]], markdown: bool) -> str:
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
    return _table(header, rows, markdown)


def format_claims(claim_rows: list[dict[str, Any]], markdown: bool = False) -> str:
    """The claims table: task, claim, TIPS, the other method, whether it holds."""
    header = ["task", "claim", "comparison", "TIPS", "other", "holds"]
    rows = [
        [
            SHORT.get(r["env_id"], r["env_id"]),
            r["claim"],
            _claim_text(r),
            _fmt(r["tips_mean"], r["tips_se"], r["tips_n"]),
            _fmt(r["other_mean"], r["other_se"], r["other_n"]),
            r["holds"],
        ]
        for r in claim_rows
    ]
    return _table(header, rows, markdown)


def format_status(summary: list[dict[str, Any]]) -> str:
    """One line per job that is not ``ok``."""
    return "\n".join(
        f"{row['status']}: {row['method']} on {row['env_id']} seed {row['seed']}"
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
            if all(_float(r[column]) is None for r in rows):
                column = "normalised_return"  # no policy-alone evaluation in this study
            for key, ax, scale in ((column, top, 1.0), ("feedback_rate", bottom, 100.0)):
                by_episode: dict[int, list[float | None]] = defaultdict(list)
                for r in rows:
                    by_episode[int(r["episode"]) + 1].append(_float(r[key]))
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


# ------------------------------------------------------------------------------ the page


def write_page(
    out: str | os.PathLike[str], page: str | os.PathLike[str], command: str | None = None
) -> Path:
    """Write the results page ``page`` (Markdown) from the study folder ``out``.

    The figures are copied to ``images/results/`` and the CSVs to ``data/results/``
    beside the page. ``command`` is the command that generated the page (recorded on it).
    """
    out, page = Path(out), Path(page)
    built = build(out)
    images = page.parent / "images" / "results"
    data = page.parent / "data" / "results"
    images.mkdir(parents=True, exist_ok=True)
    data.mkdir(parents=True, exist_ok=True)
    for name in FIGURES:
        atomic.write_bytes(images / name, (out / "figures" / name).read_bytes())
    for name in ("summary.csv", "claims.csv", "episodes.csv"):
        atomic.write_bytes(data / name, (out / name).read_bytes())
    study_path = out / rp.STUDY
    study = json.loads(study_path.read_text()) if study_path.is_file() else {}
    jobs = rp.load_plan(out)
    summary = built["summary"]
    command = command or f"tips-gym reproduce --report {out} --page {page}"
    text = _page(jobs, summary, built["claims"], study, command, images, data, page.parent)
    page.parent.mkdir(parents=True, exist_ok=True)
    atomic.write_text(page, text)
    return page


def _page(
    jobs: list[rp.Job],
    summary: list[dict[str, Any]],
    claim_rows: list[dict[str, Any]],
    study: dict[str, Any],
    command: str,
    images: Path,
    data: Path,
    root: Path,
) -> str:
    rel = lambda p: os.path.relpath(p, root).replace(os.sep, "/")  # noqa: E731
    lines = [
        "# Results: the paper's comparison, reproduced",
        "",
        "<!-- Generated by `" + command + "`; do not edit by hand. -->",
        "",
        f"*This page is generated from the study folder by `{command}`; every number, "
        "table and figure below comes from the CSVs written there. Do not edit it by hand: "
        "rerun the command.*",
        "",
    ]
    if any(j.overrides for j in jobs) or all(j.episodes < rp.EPISODES for j in jobs):
        lines += [
            '!!! warning "A `--quick` smoke test"',
            "    These numbers come from the `--quick` plan (a couple of episodes, a short "
            "exploration): they check the pipeline, they are not results.",
            "",
        ]
    lines += _how_it_was_run(jobs, summary, study)
    lines += _results_sections(
        summary, claim_rows, rel(images / FIGURES[0]), rel(images / FIGURES[1])
    )
    lines += _every_job(
        summary, {name: rel(data / name) for name in ("summary.csv", "episodes.csv", "claims.csv")}
    )
    return "\n".join(lines)


def _how_it_was_run(
    jobs: list[rp.Job], summary: list[dict[str, Any]], study: dict[str, Any]
) -> list[str]:
    """The page's account of the study: commands, plan, backend, times, machine."""
    sessions = study.get("sessions", [])
    wall = sum(float(s.get("wall_seconds") or 0.0) for s in sessions)
    job_seconds = sum(_float(r["wall_seconds"]) or 0.0 for r in summary)
    machine = study.get("machine", {})
    counts: dict[str, int] = defaultdict(int)
    for row in summary:
        counts[row["status"]] += 1
    envs = list(dict.fromkeys(j.env_id for j in jobs))
    methods = list(dict.fromkeys(j.method for j in jobs))
    seeds = sorted({j.seed for j in jobs})
    first = {j.env_id: j for j in jobs if j.method in rp.LEARNERS}
    study_commands = list(dict.fromkeys(s.get("command", "") for s in sessions if s.get("command")))
    backends = sorted({f"{s.get('backend')} × {s.get('workers')}" for s in sessions})
    episodes: Any = sorted({j.episodes for j in jobs})
    episodes = episodes[0] if len(episodes) == 1 else episodes
    return [
        "## How it was run",
        "",
        # the docs test parses the command rather than rerunning the study (tests/test_docs.py)
        "<!-- docs-test: parse-only the command that ran the study this page reports -->",
        "```console",
        *(f"$ {c}" for c in study_commands),
        "```",
        "",
        f"- tasks: {', '.join(f'`{e}`' for e in envs)}",
        f"- methods: {', '.join(f'`{m}`' for m in methods)}",
        f"- seeds: {len(seeds)} ({', '.join(map(str, seeds))}); teacher: `{jobs[0].teacher}`",
        f"- teaching / demonstration episodes E = {episodes}",
        "- policy-alone evaluation episodes after every teaching episode V: "
        + (", ".join(f"{SHORT.get(e, e)} {j.eval_episodes}" for e, j in first.items()) or "—"),
        f"- final evaluation episodes F = {jobs[0].final_eval_episodes} "
        f"(seeds {rp.FINAL_EVAL_SEED} …)",
        f"- jobs: {len(summary)} ({', '.join(f'{n} {s}' for s, n in sorted(counts.items()))})",
        f"- backend: {', '.join(backends) or '—'}",
        f"- wall time of the study: {_duration(wall)} over {len(sessions)} session(s); "
        f"the jobs' own times add up to {_duration(job_seconds)}",
        f"- machine: {machine.get('cpu', '?')}, {machine.get('cores', '?')} cores, "
        f"{machine.get('system', '?')}, Python {machine.get('python', '?')}, "
        f"torch {machine.get('torch', '?')}",
        "",
    ]


def _results_sections(
    summary: list[dict[str, Any]], claim_rows: list[dict[str, Any]], bars: str, curves: str
) -> list[str]:
    """The summary table, the two figures and the claims table."""
    return [
        "## Final normalised return",
        "",
        "Mean ± standard error over seeds. 0 and 1 are the ends of each task's return "
        "range (`Preset.return_range`); AUC₂₀ is the mean policy-alone normalised return "
        "over the first 20 teaching episodes.",
        "",
        format_summary(summary, markdown=True),
        "",
        f"![Final normalised return]({bars})",
        "",
        "## Learning curves",
        "",
        f"![Learning curves of TIPS and D-COACH]({curves})",
        "",
        "## The paper's claims",
        "",
        "(i) CartPole and Reacher: TIPS's AUC₂₀ is above D-COACH's; LunarLander: TIPS's "
        "final normalised return is at least D-COACH's minus one standard error of the "
        "difference of the means. (ii) Every task: TIPS's final normalised return is at "
        "least that of tele-operation in action space, BC and GAIL (tele-operation in "
        "state space is reported beside it). `n/a`: one side has no value.",
        "",
        format_claims(claim_rows, markdown=True),
        "",
    ]


def _every_job(summary: list[dict[str, Any]], links: dict[str, str]) -> list[str]:
    """Links to the tidy tables and a folded table with one row per job."""
    rows = [
        [
            r["method"],
            SHORT.get(r["env_id"], r["env_id"]),
            str(r["seed"]),
            r["status"],
            _num(r["final_return"], 1),
            _num(r["final_normalised_return"], 3),
            _num(r["auc_20"], 3),
            _num(r["wall_seconds"], 0),
        ]
        for r in summary
    ]
    header = ["method", "task", "seed", "status", "final return", "normalised", "AUC₂₀", "s"]
    return [
        "## Every job",
        "",
        "The tidy tables: " + ", ".join(f"[{name}]({path})" for name, path in links.items()) + ".",
        "",
        "<details><summary>One row per job</summary>",
        "",
        _table(header, rows, markdown=True),
        "",
        "</details>",
        "",
    ]


def _num(value: Any, digits: int) -> str:
    number = _float(value)
    return "—" if number is None else f"{number:.{digits}f}"


def _duration(seconds: float) -> str:
    minutes, secs = divmod(round(seconds), 60)
    return f"{minutes} min {secs:02d} s" if minutes else f"{secs} s"
