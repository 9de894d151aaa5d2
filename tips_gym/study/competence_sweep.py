"""The competence sweep: TIPS against D-COACH as the action interface's competence grows.

``tips-gym reproduce --suite competence`` teaches each task with the intention
teachers (:mod:`tips_gym.tasks.intention`): per task and seed one TIPS job taught by
the state interface (``teacher_model="intention"``, whose answers do not depend on the
competence, so it is run once and paired with every competence) and one D-COACH job per
competence ``c`` taught by the action interface (``intention-<c>``), all with the
``non_expert`` noise of the paper's study. :func:`build` pairs them seed by seed
(:func:`~tips_gym.study.paired.paired_difference`: TIPS − D-COACH, a 95 % t interval)
per task, competence and measure (AUC20, the final normalised return), judges each
interval (:func:`~tips_gym.study.report.judge`), finds where the difference crosses 0
(:func:`crossovers`) and writes ``competence.csv``, ``jobs.csv`` and the figure.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, cast

from tips_gym.feedback.teachers import NOISE_PRESETS
from tips_gym.runs.folder import METRICS_FILE, read_metrics
from tips_gym.study import reproduce as rp
from tips_gym.study import suite
from tips_gym.study.effort import until
from tips_gym.study.paired import paired_difference
from tips_gym.study.report import as_float, judge, mean_se
from tips_gym.tasks.intention import INTENTION, intention_model

__all__ = [
    "COLUMNS",
    "COMPETENCES",
    "COST",
    "FIGURE",
    "MEASURES",
    "METHODS",
    "TASKS",
    "CompetenceJob",
    "build",
    "crossovers",
    "plan",
    "run",
    "run_job",
]

SUITE = "competence"
CARTPOLE, REACHER, LANDER = rp.ENVS
TASKS = rp.ENVS
METHODS = ("tips", "dcoach")
COMPETENCES = (0.0, 0.25, 0.5, 0.75, 1.0)
EPISODES = 20
#: The teacher noise of every job: the paper study's ``non_expert``.
NOISE = "non_expert"
MEASURES = ("auc_20", "final_normalised_return")
#: Projected seconds of one 20-episode job per task and method. CartPole and Reacher:
#: seed 0 of each, run one at a time on 2 shared cores (CartPole TIPS 50 s, D-COACH 87 s
#: at competence 1 and 5 s at 0, where the action interface never answers, so 21 s over
#: the five competences; Reacher TIPS 66 s, D-COACH 24 s at 1). LunarLander: the mean of
#: the recorded sweep's jobs, two at a time on 2 cores (D-COACH 21 s at 0 to 63 s at 1,
#: 42 s over the five; TIPS with the authors' rules 90 s). An estimate, not a timing.
COST = {
    (CARTPOLE, "tips"): 50.0,
    (CARTPOLE, "dcoach"): 21.0,
    (REACHER, "tips"): 66.0,
    (REACHER, "dcoach"): 24.0,
    (LANDER, "tips"): 90.0,
    (LANDER, "dcoach"): 42.0,
}


@dataclass(frozen=True)
class CompetenceJob:
    """One method on one task with one seed, taught by one interface of the intention.

    Attributes:
        env_id: One of :data:`TASKS`.
        method: ``tips`` (the state interface) or ``dcoach`` (the action interface).
        seed: Seeds env, wrapper and teacher.
        competence: The action interface's competence in [0, 1]; ``None`` for TIPS.
        episodes: Teaching episodes.
        eval_episodes: Policy-alone episodes after each teaching episode.
        final_eval_episodes: Episodes of the final evaluation.
        overrides: Settings replacing the preset's (a short exploration for ``--quick``).

    """

    env_id: str
    method: str
    seed: int
    competence: float | None = None
    episodes: int = EPISODES
    eval_episodes: int = 5
    final_eval_episodes: int = rp.FINAL_EVAL_EPISODES
    overrides: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.env_id not in TASKS:
            raise ValueError(f"unknown task {self.env_id!r}; choose from {list(TASKS)}")
        if self.method not in METHODS:
            raise ValueError(f"unknown method {self.method!r}; choose from {list(METHODS)}")
        if self.method == "tips" and self.competence is not None:
            raise ValueError(
                "TIPS is taught by the state interface, whose answers do not depend on the "
                f"competence; give it none, got {self.competence!r}"
            )
        if self.method == "dcoach":
            object.__setattr__(self, "competence", _level(self.competence))
        for name, minimum in (("seed", 0), ("episodes", 1), ("eval_episodes", 1)):
            rp._check_int(name, getattr(self, name), minimum)

    @property
    def teacher_model(self) -> str:
        """``intention`` (the state interface) or ``intention-<c>`` (the action one)."""
        if self.competence is None:
            return INTENTION
        return intention_model(self.competence)

    @property
    def name(self) -> str:
        """``<env>/tips-intention-seed<s>`` or ``<env>/dcoach-c<c>-seed<s>`` below ``jobs``."""
        arm = "intention" if self.competence is None else f"c{self.competence:g}"
        return f"{rp._slug(self.env_id)}/{self.method}-{arm}-seed{self.seed}"

    def to_dict(self) -> dict[str, Any]:
        """The job as plain JSON types (with ``suite: competence``)."""
        return {"suite": SUITE, **asdict(self)}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> CompetenceJob:
        """A job from :meth:`to_dict`'s output."""
        return cls(**{k: v for k, v in data.items() if k != "suite"})

    def cost(self) -> float:
        """The projected CPU seconds of the job."""
        return COST[self.env_id, self.method] * self.episodes / EPISODES


def plan(
    tasks: Sequence[str] = TASKS,
    competences: Sequence[float] = COMPETENCES,
    seeds: int = 10,
    quick: bool = False,
) -> list[CompetenceJob]:
    """Per task and seed ``0 .. seeds - 1``: one TIPS job, one D-COACH job per competence.

    Raises:
        ValueError: An unknown task, a competence outside [0, 1], fewer than one seed,
            or an empty list.
        TypeError: A competence that is not a number.

    """
    rp._check_int("seeds", seeds, 1)
    if not tasks:
        raise ValueError("no tasks given")
    if not competences:
        raise ValueError("no competences given")
    levels = sorted({_level(c) for c in competences})
    jobs = []
    for seed in range(seeds):
        for env_id in tasks:
            jobs.append(_job(env_id, "tips", seed, None, quick))
            jobs += [_job(env_id, "dcoach", seed, c, quick) for c in levels]
    return jobs


def _level(c: Any) -> float:
    """``c`` as a float once :func:`intention_model` has checked it is in [0, 1]."""
    intention_model(c)
    return float(c)


def _job(env_id: str, method: str, seed: int, c: float | None, quick: bool) -> CompetenceJob:
    if not quick:
        return CompetenceJob(env_id, method, seed, c,
                             eval_episodes=rp.DEFAULT_EVAL_EPISODES.get(env_id, 5))  # fmt: skip
    return CompetenceJob(
        env_id, method, seed, c, episodes=suite.QUICK["episodes"],
        eval_episodes=suite.QUICK["eval_episodes"],
        final_eval_episodes=suite.QUICK["final_eval_episodes"],
        overrides=suite.quick_overrides(method),
    )  # fmt: skip


# ------------------------------------------------------------------------------ running


def run_job(job: CompetenceJob, out_dir: str | Path) -> dict[str, Any]:
    """Teach and evaluate ``job`` into ``out_dir``; its ``result.json`` (never raises)."""

    def teach(run: Path) -> dict[str, Any]:
        noise = NOISE_PRESETS[NOISE]
        return suite.teach_and_evaluate(job, run, noise, job.teacher_model, job.overrides)

    return suite.run_in_folder(job, out_dir, teach)


def _worker(job: dict[str, Any], folder: str) -> dict[str, Any]:
    rp.one_thread()
    return run_job(CompetenceJob.from_dict(job), folder)


def run(
    jobs: Sequence[CompetenceJob],
    out: str | Path,
    workers: int = 1,
    progress: bool = True,
    command: str | None = None,
) -> list[dict[str, Any]]:
    """Run the jobs into the study folder ``out`` (resumable: a finished job is kept).

    The jobs of ``out``'s plan that ``jobs`` does not name stay in it (run if
    unfinished), so a study grows by more seeds, tasks or competences.
    """
    every = suite.with_planned(list(jobs), Path(out), SUITE, CompetenceJob.from_dict)
    return rp.reproduce(
        cast(Any, every), out, workers=workers, progress=progress, command=command,
        check=False, worker=_worker,
    )  # fmt: skip


# ------------------------------------------------------------------------------ the report

COLUMNS = ["env_id", "competence", "measure", "tips_mean", "dcoach_mean", "difference",
           "low", "high", "n", "verdict", "crossover"]  # fmt: skip
JOB_COLUMNS = ["env_id", "method", "competence", "seed", "status", "auc_20",
               "final_normalised_return", "feedback_rate", "wall_seconds", "signals",
               "episodes_to_threshold", "signals_to_threshold"]  # fmt: skip
EFFORT_COLUMNS = ["env_id", "method", "competence", "n", "signals", "reached",
                  "episodes_to_threshold", "signals_to_threshold"]  # fmt: skip
FIGURE = "competence.png"


def build(out: str | Path) -> dict[str, Any]:
    """Read every job of the study folder ``out``; write the CSVs and the figure.

    Returns ``rows`` (one a job), ``comparisons`` (one per task, competence and
    measure, as ``competence.csv``) and ``effort`` (one per task, method and
    competence, as ``effort.csv``).

    Raises:
        ValueError: ``out`` is not a study folder of this suite.

    """
    out = Path(out)
    jobs = suite.planned(out, SUITE, CompetenceJob.from_dict)
    rows = [_job_row(out, job) for job in jobs]
    comparisons = _comparisons(rows)
    effort = _effort(rows)
    suite.write_csv(out / "jobs.csv", rows, JOB_COLUMNS)
    suite.write_csv(out / "competence.csv", comparisons, COLUMNS)
    suite.write_csv(out / "effort.csv", effort, EFFORT_COLUMNS)
    (out / "figures").mkdir(exist_ok=True)
    _plot(comparisons, out / "figures" / FIGURE)
    return {"rows": rows, "comparisons": comparisons, "effort": effort}


def _job_row(out: Path, job: CompetenceJob) -> dict[str, Any]:
    result = suite.read_result(out, job)
    row = {"env_id": job.env_id, "method": job.method, "competence": job.competence,
           "seed": job.seed}  # fmt: skip
    row.update({k: result.get(k) for k in JOB_COLUMNS if k not in row})
    row.update(_signals(rp.job_folder(out, job) / "run" / METRICS_FILE))  # type: ignore[arg-type]
    return row


def _signals(metrics: Path) -> dict[str, Any]:
    """Steps with feedback in the run, and up to the policy alone reaching the threshold.

    Both interfaces answer only where the outcome is off, on the same gate, so a
    signal counts the same thing for TIPS and D-COACH.
    """
    try:
        episodes, _ = read_metrics(metrics)
    except (OSError, ValueError):
        return {"signals": None, "episodes_to_threshold": None, "signals_to_threshold": None}
    effort = [{"feedback_signals": int(e["feedback_steps"]), "key_presses": 0} for e in episodes]
    curve = [as_float(e.get("eval_normalised_return")) for e in episodes]
    reached = until(effort, curve)
    return {
        "signals": sum(e["feedback_signals"] for e in effort),
        "episodes_to_threshold": reached["episodes"],
        "signals_to_threshold": reached["feedback_signals"],
    }


def _effort(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Mean signals per run, and to the threshold over the seeds that reach it."""
    out = []
    cells = sorted(
        {(r["env_id"], r["method"], r["competence"]) for r in rows},
        key=lambda cell: (TASKS.index(cell[0]) if cell[0] in TASKS else 99, cell[1] != "tips",
                          -1.0 if cell[2] is None else cell[2]),
    )  # fmt: skip
    for env_id, method, c in cells:
        cell = (env_id, method, c)
        done = [r for r in rows if (r["env_id"], r["method"], r["competence"]) == cell
                and r["status"] == "ok" and r.get("signals") is not None]  # fmt: skip
        if not done:
            continue
        hit = [r for r in done if r["episodes_to_threshold"] is not None]
        out.append({
            "env_id": env_id, "method": method, "competence": c, "n": len(done),
            "signals": _mean([r["signals"] for r in done]), "reached": len(hit),
            "episodes_to_threshold": _mean([r["episodes_to_threshold"] for r in hit]),
            "signals_to_threshold": _mean([r["signals_to_threshold"] for r in hit]),
        })  # fmt: skip
    return out


def _mean(values: Sequence[float]) -> float | None:
    return mean_se(values)[0]


def _by_seed(
    rows: Sequence[dict[str, Any]], env_id: str, method: str, c: float | None, measure: str
) -> dict[int, float]:
    return {
        int(r["seed"]): float(r[measure]) for r in rows
        if r["status"] == "ok" and r[measure] is not None
        and (r["env_id"], r["method"], r["competence"]) == (env_id, method, c)
    }  # fmt: skip


def _comparisons(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """TIPS − D-COACH per task, competence and measure, over the seeds both finished."""
    out = []
    cells = sorted({(r["env_id"], r["competence"]) for r in rows if r["method"] == "dcoach"})
    for env_id, c in cells:
        for measure in MEASURES:
            tips = _by_seed(rows, env_id, "tips", None, measure)
            dcoach = _by_seed(rows, env_id, "dcoach", c, measure)
            d = paired_difference(dcoach, tips)
            if d is None:
                continue
            seeds = sorted(set(tips) & set(dcoach))
            out.append({
                "env_id": env_id, "competence": c, "measure": measure,
                "tips_mean": sum(tips[s] for s in seeds) / len(seeds),
                "dcoach_mean": sum(dcoach[s] for s in seeds) / len(seeds),
                "difference": d.mean, "low": d.low, "high": d.high, "n": d.n,
                "verdict": judge(d.low, d.high),
            })  # fmt: skip
    for row in out:
        line = [r for r in out if (r["env_id"], r["measure"]) == (row["env_id"], row["measure"])]
        found = crossovers([(r["competence"], r["difference"]) for r in line])
        row["crossover"] = ";".join(f"{c:.3g}" for c in found) or None
    return out


def crossovers(points: Sequence[tuple[float, float]]) -> list[float]:
    """The competences where the difference crosses 0, linearly interpolated.

    ``points`` are ``(competence, difference)``; between two neighbours (in order of
    competence) of opposite signs the crossing is where the line between them meets 0;
    a neighbour at exactly 0 after a non-zero one is a crossing at its competence. A
    difference that keeps its sign (or starts at 0 and stays there) gives none.

    >>> crossovers([(0.0, -0.2), (0.5, 0.2), (1.0, 0.3)])
    [0.25]
    >>> crossovers([(0.0, 0.1), (1.0, 0.3)])
    []
    """
    line = sorted((c, d) for c, d in points if math.isfinite(d))
    found = []
    for (c0, d0), (c1, d1) in itertools.pairwise(line):
        if d0 * d1 < 0:
            found.append(c0 + (c1 - c0) * d0 / (d0 - d1))
        elif d1 == 0 and d0 != 0:
            found.append(c1)
    return found


def _plot(comparisons: Sequence[dict[str, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tasks = [t for t in TASKS if any(r["env_id"] == t for r in comparisons)] or [CARTPOLE]
    fig, axes = plt.subplots(1, len(tasks), figsize=(4.8 * len(tasks), 3.8), squeeze=False)
    for ax, task in zip(axes[0], tasks, strict=True):
        _panel(ax, [r for r in comparisons if r["env_id"] == task], task)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _panel(ax: Any, rows: Sequence[dict[str, Any]], task: str) -> None:
    styles = {"auc_20": ("tab:blue", "o", "AUC20"),
              "final_normalised_return": ("tab:orange", "s", "final return")}  # fmt: skip
    ax.axhline(0.0, color="black", linewidth=0.8)
    notes = []
    for measure, (colour, marker, label) in styles.items():
        line = sorted((r for r in rows if r["measure"] == measure), key=lambda r: r["competence"])
        if not line:
            continue
        x = [r["competence"] for r in line]
        y = [r["difference"] for r in line]
        err = [[_half(r["difference"] - r["low"]) for r in line],
               [_half(r["high"] - r["difference"]) for r in line]]  # fmt: skip
        ax.errorbar(x, y, yerr=err, color=colour, marker=marker, capsize=3, label=label)
        for c in crossovers(list(zip(x, y, strict=True))):
            ax.axvline(c, color=colour, linestyle="--", linewidth=0.8)
            ax.plot([c], [0.0], marker="x", color=colour, markersize=9)
            notes.append(f"{label} crosses 0 at c = {c:.2f}")
    ax.set_title(f"{task}\n" + ("; ".join(notes) or "no crossover"), fontsize=9)
    ax.set_xlabel("action interface's competence c")
    ax.set_ylabel("TIPS − D-COACH (95 % interval)")
    ax.set_xlim(-0.05, 1.05)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)


def _half(value: float) -> float:
    """An error bar's half width; 0 where one seed gives no interval."""
    return value if math.isfinite(value) else 0.0
