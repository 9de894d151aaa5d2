"""Learning against a person's reaction time: TIPS and D-COACH, with and without credit.

``tips-gym reproduce --suite reaction`` teaches CartPole and Reacher with the fair
``non_expert`` teacher whose answers come a reaction time late (a normal distribution of
mean ``r`` and spread ``r / 4``, :class:`~tips_gym.core.credit.ReactionTime`), at the
task's pace for people and at its control rate, with and without credit assignment, and
compares the arms seed by seed (:func:`~tips_gym.study.paired.paired_difference`):

- **credit**: AUC20 with credit assignment minus without it, at each reaction time;
- **kept**: AUC20 at a reaction time with credit assignment minus AUC20 at none, and the
  share of the zero-delay AUC20 kept (the ratio of the means).

Jobs run through :func:`tips_gym.study.reproduce.reproduce` (resumable, one torch
thread a worker, shared FDM fits); :func:`build` writes ``reaction.csv`` (one row a
job), ``summary.csv``, ``comparisons.csv`` and the figure; :func:`write_page` the page.
"""

from __future__ import annotations

import json
import math
import shutil
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, cast

from tips_gym import presets
from tips_gym.core import atomic
from tips_gym.feedback.teachers import NOISE_PRESETS, NoiseModel
from tips_gym.study import reproduce as rp
from tips_gym.study import suite
from tips_gym.study.paired import paired_difference
from tips_gym.study.robots import interval

__all__ = [
    "METHODS",
    "PACES",
    "REACTION_TIMES",
    "TASKS",
    "ReactionJob",
    "build",
    "plan",
    "run",
    "run_job",
    "write_page",
]

CARTPOLE, REACHER = "CartPole-v1", "TIPS/ReacherFixedTarget-v0"
TASKS = (CARTPOLE, REACHER)
METHODS = ("tips", "dcoach")
#: Mean reaction times in seconds; the spread is a quarter of the mean.
REACTION_TIMES = (0.0, 0.1, 0.2, 0.3, 0.5)
SPREAD = 0.25
#: ``people``: the task's pace for people (``presets.people_fps``); ``control``: its rate.
PACES = ("people", "control")
EPISODES = 20
QUICK = suite.QUICK
SUITE = "reaction"
#: Seconds of one 20-episode job per task and method (for the order and the projection):
#: the medians of the 500 jobs that grew ``docs/data/reaction`` to the full grid, on 2
#: cores running 2 workers and nothing else (Reacher's TIPS: of its 170 jobs run again
#: with the preset's 5 held steps).
COST = {
    (CARTPOLE, "tips"): 26.0,
    (CARTPOLE, "dcoach"): 15.0,
    (REACHER, "tips"): 16.0,
    (REACHER, "dcoach"): 7.5,
}


@dataclass(frozen=True)
class ReactionJob:
    """One method on one task, taught by a teacher of one reaction time at one pace.

    Attributes:
        env_id: ``CartPole-v1`` or the fixed-target Reacher.
        method: ``tips`` or ``dcoach``.
        seed: Seeds env, wrapper and teacher.
        reaction_time: The teacher's mean reaction time in seconds.
        pace: One of :data:`PACES`.
        credit: Whether the wrapper credits late feedback (``credit_assignment``).
        episodes: Teaching episodes.
        eval_episodes: Policy-alone episodes after each teaching episode.
        final_eval_episodes: Episodes of the final evaluation.
        overrides: Settings replacing the preset's (a short exploration for ``--quick``).
        fps: The steps per second the teacher watches at (default: the pace's, resolved
            when the job is made, so a changed preset pace makes another job).

    """

    env_id: str
    method: str
    seed: int
    reaction_time: float
    pace: str
    credit: bool = True
    episodes: int = EPISODES
    eval_episodes: int = 5
    final_eval_episodes: int = rp.FINAL_EVAL_EPISODES
    overrides: dict[str, Any] = field(default_factory=dict)
    fps: float | None = None

    def __post_init__(self) -> None:
        if self.env_id not in TASKS:
            raise ValueError(f"unknown task {self.env_id!r}; choose from {list(TASKS)}")
        if self.method not in METHODS:
            raise ValueError(f"unknown method {self.method!r}; choose from {list(METHODS)}")
        if self.pace not in PACES:
            raise ValueError(f"unknown pace {self.pace!r}; choose from {list(PACES)}")
        rt = self.reaction_time
        if isinstance(rt, bool) or not isinstance(rt, int | float) or not 0 <= rt <= 2:
            raise ValueError(f"reaction_time must be seconds in [0, 2], got {rt!r}")
        for name, minimum in (("seed", 0), ("episodes", 1), ("eval_episodes", 1)):
            rp._check_int(name, getattr(self, name), minimum)
        if self.fps is None:
            people = self.pace == "people"
            fps = presets.people_fps(self.env_id) if people else presets.get(self.env_id).fps
            object.__setattr__(self, "fps", float(fps))

    @property
    def name(self) -> str:
        """``<env>/<method>-<pace>-rt<ms>-<credit|none>-seed<seed>`` below ``<out>/jobs``."""
        credit = "credit" if self.credit else "none"
        ms = round(1000 * self.reaction_time)
        return f"{rp._slug(self.env_id)}/{self.method}-{self.pace}-rt{ms}-{credit}-seed{self.seed}"

    def noise(self) -> NoiseModel:
        """The teacher's noise: ``non_expert`` with this reaction time and pace."""
        base = NOISE_PRESETS["non_expert"]
        if not self.reaction_time:
            return base
        return NoiseModel(
            **{**asdict(base), "reaction_time": self.reaction_time,
               "reaction_spread": SPREAD * self.reaction_time,
               "step_seconds": 1.0 / cast(float, self.fps)},
        )  # fmt: skip

    def to_dict(self) -> dict[str, Any]:
        """The job as plain JSON types (with ``suite: reaction``)."""
        return {"suite": SUITE, **json.loads(json.dumps(asdict(self)))}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ReactionJob:
        """A job from :meth:`to_dict`'s output."""
        return cls(**{k: v for k, v in data.items() if k != "suite"})

    def cost(self) -> float:
        """The projected CPU seconds of the job."""
        return COST[self.env_id, self.method] * self.episodes / EPISODES


def plan(
    tasks: Sequence[str] = TASKS,
    methods: Sequence[str] = METHODS,
    reaction_times: Sequence[float] = REACTION_TIMES,
    paces: Sequence[str] = PACES,
    seeds: int = 10,
    quick: bool = False,
) -> list[ReactionJob]:
    """Every arm with seeds ``0 .. seeds - 1``; a reaction time of 0 has no credit arm.

    Without a delay the pace changes nothing a job computes, so the zero-delay arm is
    one job per task, method and seed, named at the control rate whatever ``paces`` holds.

    Raises:
        ValueError: An unknown task, method or pace, a reaction time outside [0, 2] s,
            fewer than one seed, or an empty list.

    """
    rp._check_int("seeds", seeds, 1)
    for name, values in (("tasks", tasks), ("methods", methods), ("paces", paces),
                         ("reaction_times", reaction_times)):  # fmt: skip
        if not values:
            raise ValueError(f"no {name} given")
    extra: dict[str, Any] = {}
    if quick:
        extra = {
            "episodes": QUICK["episodes"], "eval_episodes": QUICK["eval_episodes"],
            "final_eval_episodes": QUICK["final_eval_episodes"],
        }  # fmt: skip
    jobs = []
    for seed in range(1 if quick else seeds):
        for env_id in tasks:
            for method in methods:
                over = suite.quick_overrides(method) if quick else {}
                for pace in paces:
                    for rt in reaction_times:
                        for credit in (True,) if not rt else (True, False):
                            jobs.append(ReactionJob(
                                env_id, method, seed, float(rt), pace if rt else "control",
                                credit,
                                eval_episodes=extra.get("eval_episodes",
                                                        rp.DEFAULT_EVAL_EPISODES.get(env_id, 5)),
                                overrides=over,
                                **{k: v for k, v in extra.items() if k != "eval_episodes"},
                            ))  # fmt: skip
    return _unique(jobs)


def _unique(jobs: list[ReactionJob]) -> list[ReactionJob]:
    """Zero delay is the same at both paces: keep the first of equal jobs."""
    seen: set[Any] = set()
    kept = []
    for job in jobs:
        key = (job.env_id, job.method, job.seed) if not job.reaction_time else job.name
        if key not in seen:
            seen.add(key)
            kept.append(job)
    return kept


# ------------------------------------------------------------------------------ one job


def run_job(job: ReactionJob, out_dir: str | Path) -> dict[str, Any]:
    """Teach and evaluate ``job`` into ``out_dir``; its ``result.json`` (never raises)."""

    def teach(run: Path) -> dict[str, Any]:
        overrides = {**job.overrides, "credit_assignment": job.credit}
        return suite.teach_and_evaluate(job, run, job.noise(), "fair", overrides)

    return suite.run_in_folder(job, out_dir, teach)


def _worker(job: dict[str, Any], folder: str) -> dict[str, Any]:
    rp.one_thread()
    return run_job(ReactionJob.from_dict(job), folder)


def run(
    jobs: Sequence[ReactionJob],
    out: str | Path,
    workers: int = 1,
    progress: bool = True,
    command: str | None = None,
) -> list[dict[str, Any]]:
    """Run the jobs into the study folder ``out`` (resumable, as the paper's study).

    The suite's jobs are independent arms, so a study grows by any grid: the jobs of
    ``out``'s plan that ``jobs`` does not name stay in it (run if unfinished), and a job
    named again must keep its settings (else the folder is refused as another study).
    One folder can so hold 10 seeds at a person's pace beside 5 at the control rate.
    """
    return rp.reproduce(
        cast(Any, suite.with_planned(list(jobs), Path(out), SUITE, ReactionJob.from_dict)), out,
        workers=workers, progress=progress, command=command, check=False, worker=_worker,
    )  # fmt: skip


# ------------------------------------------------------------------------------ the report

JOB_COLUMNS = ["env_id", "method", "pace", "reaction_time", "credit", "seed", "status",
               "auc_20", "final_normalised_return", "feedback_rate", "wall_seconds"]  # fmt: skip
SUMMARY_COLUMNS = ["env_id", "method", "pace", "reaction_time", "credit", "n", "auc_20_mean",
                   "auc_20_low", "auc_20_high", "final_mean"]  # fmt: skip
COMPARISON_COLUMNS = ["env_id", "method", "pace", "reaction_time", "comparison", "measure",
                      "a_mean", "b_mean", "difference", "low", "high", "n", "kept"]  # fmt: skip
FIGURE = "reaction-time.png"


def build(out: str | Path) -> dict[str, Any]:
    """Read every job of the study folder ``out``; write the CSVs and the figure."""
    out = Path(out)
    rows = [_job_row(out, job) for job in suite.planned(out, SUITE, ReactionJob.from_dict)]
    summary = _summary(rows)
    comparisons = _comparisons(rows)
    suite.write_csv(out / "reaction.csv", rows, JOB_COLUMNS)
    suite.write_csv(out / "summary.csv", summary, SUMMARY_COLUMNS)
    suite.write_csv(out / "comparisons.csv", comparisons, COMPARISON_COLUMNS)
    (out / "figures").mkdir(exist_ok=True)
    _plot(summary, out / "figures" / FIGURE)
    return {"rows": rows, "summary": summary, "comparisons": comparisons}


def _job_row(out: Path, job: ReactionJob) -> dict[str, Any]:
    result = suite.read_result(out, job)
    row = {"env_id": job.env_id, "method": job.method, "pace": job.pace,
           "reaction_time": job.reaction_time, "credit": job.credit, "seed": job.seed}  # fmt: skip
    row.update({k: result.get(k) for k in JOB_COLUMNS if k not in row})
    return row


def _cell(row: dict[str, Any]) -> tuple[Any, ...]:
    return (row["env_id"], row["method"], row["pace"], row["reaction_time"], row["credit"])


def _ok(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    return [r for r in rows if r["status"] == "ok" and r["auc_20"] is not None]


def _summary(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    cells: dict[tuple[Any, ...], list[dict[str, Any]]] = {}
    for row in _ok(rows):
        cells.setdefault(_cell(row), []).append(row)
    out = []
    for key, group in cells.items():
        auc = [float(r["auc_20"]) for r in group]
        mean, low, high = interval(auc)
        final = [float(r["final_normalised_return"]) for r in group]
        out.append({
            **dict(zip(SUMMARY_COLUMNS[:5], key, strict=True)), "n": len(group),
            "auc_20_mean": mean, "auc_20_low": low, "auc_20_high": high,
            "final_mean": sum(final) / len(final),
        })  # fmt: skip
    return sorted(out, key=lambda r: (r["env_id"], r["method"], r["pace"], r["reaction_time"],
                                      not r["credit"]))  # fmt: skip


def _by_seed(
    rows: Sequence[dict[str, Any]], cell: tuple[Any, ...], measure: str
) -> dict[int, float]:
    return {int(r["seed"]): float(r[measure]) for r in _ok(rows) if _cell(r) == cell}


def _comparisons(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    out = []
    arms = sorted({_cell(r)[:4] for r in rows if r["reaction_time"]})
    for env_id, method, pace, rt in arms:
        zero = next((cell for cell in map(_cell, rows)
                     if cell[:2] == (env_id, method) and cell[3] == 0.0), None)  # fmt: skip
        pairs = [("credit", (env_id, method, pace, rt, False), (env_id, method, pace, rt, True))]
        if zero is not None:
            pairs.append(("kept", zero, (env_id, method, pace, rt, True)))
        for name, a_cell, b_cell in pairs:
            for measure in ("auc_20", "final_normalised_return"):
                a, b = _by_seed(rows, a_cell, measure), _by_seed(rows, b_cell, measure)
                d = paired_difference(a, b)
                if d is None:
                    continue
                seeds = sorted(set(a) & set(b))
                a_mean = sum(a[s] for s in seeds) / len(seeds)
                b_mean = sum(b[s] for s in seeds) / len(seeds)
                out.append({
                    "env_id": env_id, "method": method, "pace": pace, "reaction_time": rt,
                    "comparison": name, "measure": measure, "a_mean": a_mean, "b_mean": b_mean,
                    "difference": d.mean, "low": d.low, "high": d.high, "n": d.n,
                    "kept": b_mean / a_mean if name == "kept" and a_mean > 0 else None,
                })  # fmt: skip
    return out


def _plot(summary: Sequence[dict[str, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tasks = sorted({r["env_id"] for r in summary}) or list(TASKS)
    paces = [p for p in PACES if any(r["pace"] == p for r in summary)] or ["people"]
    fig, axes = plt.subplots(len(tasks), len(paces), figsize=(5 * len(paces), 3.6 * len(tasks)),
                             squeeze=False)  # fmt: skip
    colours = {"tips": "tab:blue", "dcoach": "tab:orange"}
    for i, task in enumerate(tasks):
        for j, pace in enumerate(paces):
            ax = axes[i][j]
            for method in METHODS:
                for credit, style in ((True, "-"), (False, ":")):
                    line = sorted(
                        (r for r in summary if r["env_id"] == task and r["method"] == method
                         and (r["pace"] == pace or r["reaction_time"] == 0.0)
                         and (r["credit"] == credit or r["reaction_time"] == 0.0)),
                        key=lambda r: r["reaction_time"],
                    )  # fmt: skip
                    if not line or (not credit and len(line) < 2):
                        continue
                    x = [1000 * r["reaction_time"] for r in line]
                    y = [r["auc_20_mean"] for r in line]
                    label = f"{method} {'credit' if credit else 'no credit'}"
                    ax.plot(x, y, style, marker="o", color=colours[method], label=label)
                    lo = [r["auc_20_low"] for r in line]
                    hi = [r["auc_20_high"] for r in line]
                    if all(math.isfinite(v) for v in lo + hi):
                        ax.fill_between(x, lo, hi, color=colours[method], alpha=0.12)
            fps = presets.people_fps(task) if pace == "people" else presets.get(task).fps
            where = "pace for people" if pace == "people" else "control rate"
            ax.set_title(f"{task}, {where} ({fps:g} steps/s)")
            ax.set_xlabel("teacher's mean reaction time (ms)")
            ax.set_ylabel("AUC20 (normalised return)")
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


#: Copies what :func:`build` reads beside the page (:func:`tips_gym.study.suite.copy_inputs`).
copy_inputs = suite.copy_inputs


def write_page(out: str | Path, page: str | Path, command: str) -> Path:
    """The Markdown page of a built study: tables of the comparisons and the figure."""
    built = build(out)
    page = Path(page)
    images = page.parent / "images" / "reaction"
    images.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(Path(out) / "figures" / FIGURE, images / FIGURE)
    study_path = Path(out) / rp.STUDY
    sessions = json.loads(study_path.read_text())["sessions"] if study_path.is_file() else []
    ran = sorted({s["command"] for s in sessions})
    commits = sorted({str(s.get("commit", "unknown")) for s in sessions})
    lines = [
        "# Learning against a person's reaction time",
        "",
        f"Generated by `{command}` from the study's jobs, which were run by "
        f"{', '.join(f'`{c}`' for c in ran) or 'an unrecorded command'} "
        f"(commit {', '.join(commits) or 'unknown'}).",
        "",
        _method_text(built),
        "",
        f"![AUC20 against reaction time](images/reaction/{FIGURE})",
        "",
        *_glance(built["summary"]),
        "",
        "| task | method | pace | reaction time | comparison | AUC20 a | AUC20 b | b − a "
        "[95 % interval] | seeds | kept |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in built["comparisons"]:
        if r["measure"] != "auc_20":
            continue
        kept = "" if r["kept"] is None else f"{100 * r['kept']:.0f} %"
        lines.append(
            f"| {r['env_id']} | {r['method']} | {r['pace']} | {1000 * r['reaction_time']:.0f} ms "
            f"| {r['comparison']} | {r['a_mean']:.3f} | {r['b_mean']:.3f} | {r['difference']:+.3f} "
            f"[{r['low']:+.3f}, {r['high']:+.3f}] | {r['n']} | {kept} |"
        )
    atomic.write_text(page, "\n".join(lines) + "\n")
    return page


def _glance(summary: Sequence[dict[str, Any]]) -> list[str]:
    """The mean AUC20 of every arm, one row per task, method, pace and credit."""
    times = sorted({r["reaction_time"] for r in summary})
    zero = {(r["env_id"], r["method"]): r for r in summary if r["reaction_time"] == 0.0}
    lines = [
        "Mean AUC20 by the teacher's mean reaction time (the 0 ms column is the arm without "
        "delay, shared by both paces; – : not run):",
        "",
        "| task | method | pace | credit | "
        + " | ".join(f"{1000 * t:.0f} ms" for t in times)
        + " |",
        "|---|---|---|---|" + "---|" * len(times),
    ]

    arms: dict[tuple[Any, ...], dict[float, float]] = {}
    for r in summary:
        if r["reaction_time"]:
            arm = arms.setdefault((*_cell(r)[:3], r["credit"]), {})
            arm[r["reaction_time"]] = r["auc_20_mean"]

    def order(arm: tuple[Any, ...]) -> tuple[Any, ...]:
        return (*arm[:3], not arm[3])  # credit first

    for (env_id, method, pace, credit), means in sorted(arms.items(), key=lambda a: order(a[0])):
        if (env_id, method) in zero:
            means[0.0] = zero[env_id, method]["auc_20_mean"]
        values = [f"{means[t]:.3f}" if t in means else "–" for t in times]
        lines.append(f"| {env_id} | {method} | {pace} | {'yes' if credit else 'no'} | "
                     + " | ".join(values) + " |")  # fmt: skip
    return lines


def _method_text(built: dict[str, Any]) -> str:
    rows = built["rows"]
    seeds = sorted({r["seed"] for r in rows})
    done = sum(r["status"] == "ok" for r in rows)
    return (
        f"{done} of {len(rows)} jobs finished, seeds {seeds[0]}-{seeds[-1]}. Every job teaches "
        f"{EPISODES} episodes with the fair `non_expert` teacher (answers half the time, 10 % "
        "wrong, one key at a time) whose answers arrive a reaction time late (a normal "
        "distribution of the given mean and a quarter of it as spread, cut at two spreads), "
        "counted at the pace it watches (`people`: the task's pace for people; `control`: the "
        "task's own rate). AUC20 is the mean normalised return of the policy alone after each "
        "teaching episode. `credit`: with credit assignment (b) against without (a); `kept`: "
        "with credit assignment at that reaction time (b) against no delay (a). Intervals are "
        "95 % Student-t intervals of the per-seed differences."
    )
