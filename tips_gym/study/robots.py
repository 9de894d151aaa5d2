"""The robot validations as a study: iiwa Fishing and laser drawing, several seeds.

``tips-gym reproduce --suite robots`` runs, with the preset's TIPS settings (Table 1)
and its simulated teacher:

* **Fishing** (``TIPS/IiwaFishing-v0``): 60 teaching episodes per seed; after every
  10 of them the policy alone runs 20 evaluation episodes, and the success rate (ball in
  the cup) is recorded. The target: >= 80 % success after <= 60 episodes.
* **Laser drawing** (``TIPS/IiwaLaserDrawing-v0``): 80 teaching episodes per seed and
  character; then the policy alone draws 5 evaluation episodes, scored by the Hausdorff
  distance to the reference over the character's height. The target: <= 10 %.

A :class:`RobotJob` is one task (one character) with one seed. The jobs run on
:func:`tips_gym.study.reproduce.reproduce`'s pool (resume, workers, progress), each
into ``<out>/jobs/<task>/tips-seed<seed>/`` with ``job.json``, ``log.txt``,
``episodes.csv`` (one row per teaching episode), ``evaluations.csv`` (one row per
evaluation episode) and ``result.json``. :func:`build` writes the tables and figures,
:func:`write_page` the generated Markdown page.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import shutil
import subprocess
import time
import traceback
from collections import defaultdict
from collections.abc import Sequence
from contextlib import redirect_stderr, redirect_stdout
from dataclasses import asdict, dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, cast

import numpy as np

from tips_gym import presets
from tips_gym.core import atomic, fit_memo
from tips_gym.runs import episode_seed
from tips_gym.study import reproduce as rp
from tips_gym.tasks.characters import CHARACTERS
from tips_gym.tasks.evaluation import policy_function

__all__ = [
    "CHARACTER_NAMES",
    "FISHING",
    "LASER",
    "RobotJob",
    "build",
    "commit",
    "fishing_verdict",
    "interval",
    "is_full",
    "load_plan",
    "plan",
    "run",
    "run_job",
    "write_page",
]

FISHING = "TIPS/IiwaFishing-v0"
LASER = "TIPS/IiwaLaserDrawing-v0"
TASKS = {"fishing": FISHING, "laser": LASER}
#: Every character the laser task offers, in the order of its module.
CHARACTER_NAMES = tuple(CHARACTERS)

#: The full suite (the issue's plan).
SEEDS = 3
FISHING_EPISODES, FISHING_EVERY, FISHING_EVAL_EPISODES = 60, 10, 20
LASER_EPISODES, LASER_EVAL_EPISODES = 80, 5
#: The reset seed of the first evaluation episode (the same for every seed and checkpoint).
EVAL_SEED = 10_000
#: The targets: Fishing success rate, laser Hausdorff distance / character height.
SUCCESS_TARGET, RATIO_TARGET = 0.8, 0.1
#: ``--quick``: one seed, Fishing 20 episodes (evaluated after 10 and 20, 10 episodes
#: each), two characters at 20 episodes: checks the pipeline end to end, not a result.
QUICK = {
    "seeds": 1,
    "fishing_episodes": 20,
    "fishing_eval_episodes": 10,
    "characters": ("L", "S"),
    "laser_episodes": 20,
}
#: Measured CPU seconds (one process, ``non_expert`` teacher, Table 1 settings) of the
#: model learning (4000 exploration steps and the FDM), one teaching episode and one
#: evaluation episode: see docs/robots.md. Used for the projected cost of a plan.
COST = {
    "fishing": {"setup": 154.0, "episode": 5.0, "evaluation": 1.5},
    "laser": {"setup": 90.0, "episode": 3.4, "evaluation": 1.1},
}
ROBOTS = "robots.json"


@dataclass(frozen=True)
class RobotJob:
    """One robot task (one laser character) taught with TIPS and one seed.

    Attributes:
        task: ``"fishing"`` or ``"laser"``.
        seed: Seeds the wrapper (the teacher gets ``seed + 7919``) and the episodes.
        episodes: Teaching episodes.
        eval_every: Evaluate the policy alone after every this many teaching episodes
            (and after the last one).
        eval_episodes: Evaluation episodes at each of those points.
        character: The laser task's character (``None`` for Fishing).
        teacher: The simulated teacher's noise preset.
        overrides: Wrapper settings replacing the preset's.

    """

    task: str
    seed: int
    episodes: int
    eval_every: int
    eval_episodes: int
    character: str | None = None
    teacher: str = "non_expert"
    overrides: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.task not in TASKS:
            raise ValueError(f"unknown robot task {self.task!r}; choose from {list(TASKS)}")
        if (self.task == "laser") != (self.character is not None):
            raise ValueError("a laser job needs a character and a fishing job none")
        if self.character is not None and self.character not in CHARACTERS:
            raise ValueError(
                f"unknown character {self.character!r}; choose from {list(CHARACTER_NAMES)}"
            )
        if self.teacher not in rp.TEACHERS:
            raise ValueError(f"unknown teacher {self.teacher!r}; choose from {list(rp.TEACHERS)}")
        for name, minimum in (("seed", 0), ("episodes", 1), ("eval_every", 1)):
            rp._check_int(name, getattr(self, name), minimum)
        rp._check_int("eval_episodes", self.eval_episodes, 1)
        if not isinstance(self.overrides, dict):
            raise ValueError(f"overrides must be a dict, got {self.overrides!r}")

    @property
    def env_id(self) -> str:
        """The task's gymnasium id."""
        return TASKS[self.task]

    @property
    def method(self) -> str:
        """Always ``"tips"``."""
        return "tips"

    @property
    def label(self) -> str:
        """``fishing`` or ``laser-<character>``."""
        return self.task if self.character is None else f"laser-{self.character}"

    @property
    def name(self) -> str:
        """``<label>/tips-seed<seed>``: the job folder below ``<out>/jobs``."""
        return f"{self.label}/tips-seed{self.seed}"

    def checkpoints(self) -> list[int]:
        """The teaching episode counts after which the policy is evaluated."""
        points = list(range(self.eval_every, self.episodes + 1, self.eval_every))
        return points if points and points[-1] == self.episodes else [*points, self.episodes]

    def to_dict(self) -> dict[str, Any]:
        """The job as plain JSON types (with ``suite: robots``)."""
        data: dict[str, Any] = json.loads(json.dumps(asdict(self)))
        return {"suite": "robots", **data}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> RobotJob:
        """A job from :meth:`to_dict`'s output (unknown keys are refused)."""
        data = {k: v for k, v in data.items() if k != "suite"}
        unknown = sorted(set(data) - set(cls.__dataclass_fields__))
        if unknown:
            raise ValueError(f"unknown robot job entries {unknown}")
        return cls(**data)

    def cost(self) -> float:
        """The projected CPU seconds of the job (:data:`COST`)."""
        c = COST[self.task]
        evaluations = len(self.checkpoints()) * self.eval_episodes
        return c["setup"] + self.episodes * c["episode"] + evaluations * c["evaluation"]


def plan(
    seeds: int = SEEDS,
    characters: Sequence[str] = CHARACTER_NAMES,
    *,
    fishing_episodes: int = FISHING_EPISODES,
    laser_episodes: int = LASER_EPISODES,
    fishing_eval_episodes: int = FISHING_EVAL_EPISODES,
    laser_eval_episodes: int = LASER_EVAL_EPISODES,
    teacher: str = "non_expert",
    fishing: bool = True,
    quick: bool = False,
) -> list[RobotJob]:
    """The robot suite's jobs: Fishing and every character, seeds ``0 .. seeds - 1``.

    Args:
        seeds: Seeds per task, at least 1.
        characters: Laser characters (default: all of them; empty: no laser jobs).
        fishing_episodes: Fishing's teaching episodes per seed.
        laser_episodes: Teaching episodes per character and seed.
        fishing_eval_episodes: Fishing's evaluation episodes after every 10 teaching
            episodes (and after the last).
        laser_eval_episodes: Laser evaluation episodes after the last teaching episode.
        teacher: The simulated teacher's noise preset.
        fishing: Include the Fishing jobs.
        quick: :data:`QUICK` instead of the counts above (characters included).

    """
    if quick:
        seeds = int(cast(int, QUICK["seeds"]))
        characters = cast(Sequence[str], QUICK["characters"])
        fishing_episodes = int(cast(int, QUICK["fishing_episodes"]))
        fishing_eval_episodes = int(cast(int, QUICK["fishing_eval_episodes"]))
        laser_episodes = int(cast(int, QUICK["laser_episodes"]))
    rp._check_int("seeds", seeds, 1)
    characters = list(characters)
    if len(set(characters)) != len(characters):
        raise ValueError(f"characters name one twice: {characters}")
    if not fishing and not characters:
        raise ValueError("the plan has no jobs: no fishing and no characters")
    jobs = []
    for seed in range(seeds):
        if fishing:
            jobs.append(
                RobotJob(
                    "fishing", seed, fishing_episodes, FISHING_EVERY, fishing_eval_episodes,
                    teacher=teacher,
                )
            )  # fmt: skip
        for character in characters:
            jobs.append(
                RobotJob(
                    "laser", seed, laser_episodes, laser_episodes, laser_eval_episodes,
                    character=character, teacher=teacher,
                )
            )  # fmt: skip
    return jobs


def is_full(jobs: Sequence[RobotJob]) -> bool:
    """Whether ``jobs`` are the issue's full plan (3 seeds, 60 / 80 episodes, every character)."""
    return [j.to_dict() for j in jobs] == [j.to_dict() for j in plan()]


# ------------------------------------------------------------------------------ one job


def run_job(job: RobotJob, out_dir: str | os.PathLike[str]) -> dict[str, Any]:
    """Run one robot job into ``out_dir`` (emptied first) and return its ``result.json``.

    Never raises: an exception is recorded as ``status: failed`` with its traceback.
    """
    folder = Path(out_dir).absolute()
    if folder.exists():
        shutil.rmtree(folder)
    folder.mkdir(parents=True)
    atomic.write_json(folder / rp.JOB, job.to_dict())
    start = time.perf_counter()
    loaded = fit_memo.hits()
    result: dict[str, Any] = {
        "job": job.to_dict(),
        "name": job.name,
        "status": "ok",
        "commit": commit(),  # the code the job starts with
    }
    try:
        with (folder / rp.LOG).open("w") as log, redirect_stdout(log), redirect_stderr(log):
            result["checkpoints"] = _teach_and_evaluate(job, folder)
    except Exception as exc:
        result.update(
            status="failed", error=f"{type(exc).__name__}: {exc}", traceback=traceback.format_exc()
        )
    result["wall_seconds"] = time.perf_counter() - start
    result["fits_loaded"] = fit_memo.hits() - loaded  # shared FDM fits (reproduce)
    result["finished"] = datetime.now(timezone.utc).isoformat(timespec="seconds")
    result["host"] = rp.machine()["host"]
    atomic.write_json(folder / rp.RESULT, rp._finite(result), default=str)
    return result


def _teach_and_evaluate(job: RobotJob, folder: Path) -> list[dict[str, Any]]:
    kwargs = {} if job.character is None else {"character": job.character}
    wrapper = presets.make_wrapper(
        job.env_id, job.teacher, seed=job.seed, env_kwargs=kwargs, progress=False,
        **job.overrides,
    )  # fmt: skip
    env = presets.get(job.env_id).make_env(**kwargs)
    episodes: list[dict[str, Any]] = []
    evaluations: list[dict[str, Any]] = []
    try:
        t0 = time.perf_counter()
        wrapper.learn_model()
        print(f"model learnt in {time.perf_counter() - t0:.1f} s", flush=True)
        points = set(job.checkpoints())
        for episode in range(job.episodes):
            t0 = time.perf_counter()
            info = _teaching_episode(wrapper, episode_seed(job.seed, episode))
            row = {k: wrapper.last_episode[k] for k in ("episode", "return", "steps")}
            row.update(feedback_rate=wrapper.last_episode["feedback_rate"], **_score(info))
            row["seconds"] = time.perf_counter() - t0
            episodes.append(row)
            print(json.dumps(rp._finite(row)), flush=True)
            if episode + 1 in points:
                evaluations += _evaluate(wrapper, env, job, episode + 1)
                _write_csv(folder / "episodes.csv", episodes)
                _write_csv(folder / "evaluations.csv", evaluations)
    finally:
        env.close()
        wrapper.close()
    return _checkpoints(evaluations)


def _teaching_episode(wrapper: Any, seed: int) -> dict[str, Any]:
    obs, info = wrapper.reset(seed=seed)
    done = False
    while not done:
        obs, _, terminated, truncated, info = wrapper.step(wrapper.predict(obs)[0])
        done = terminated or truncated
    return dict(info)


def _score(info: dict[str, Any]) -> dict[str, Any]:
    """The robot task's own measure of an episode, from its last ``info``."""
    if "hausdorff" in info:
        return {
            "hausdorff": float(info["hausdorff"]),
            "character_height": float(info["character_height"]),
            "hausdorff_ratio": float(info["hausdorff_ratio"]),
        }
    return {"success": bool(np.asarray(info.get("success", False)).any())}


def _evaluate(wrapper: Any, env: Any, job: RobotJob, after: int) -> list[dict[str, Any]]:
    """The policy alone (no feedback, no learning) for ``job.eval_episodes`` episodes."""
    act = policy_function(wrapper)
    rows = []
    for i in range(job.eval_episodes):
        obs, info = env.reset(seed=EVAL_SEED + i)
        total, done = 0.0, False
        while not done:
            obs, reward, terminated, truncated, info = env.step(act(obs))
            total += float(reward)
            done = terminated or truncated
        rows.append({"after": after, "episode": i, "return": total, **_score(info)})
    return rows


def _checkpoints(evaluations: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per checkpoint: the mean return, success rate or Hausdorff ratio."""
    grouped: dict[int, list[dict[str, Any]]] = defaultdict(list)
    for row in evaluations:
        grouped[row["after"]].append(row)
    points = []
    for after, rows in sorted(grouped.items()):
        point: dict[str, Any] = {
            "after": after,
            "episodes": len(rows),
            "return_mean": float(np.mean([r["return"] for r in rows])),
        }
        for key in ("success", "hausdorff", "hausdorff_ratio", "character_height"):
            if key in rows[0]:
                point[f"{key}_mean"] = float(np.mean([r[key] for r in rows]))
        points.append(point)
    return points


def _write_csv(path: Path, rows: list[dict[str, Any]], columns: list[str] | None = None) -> None:
    columns = columns or list(dict.fromkeys(k for row in rows for k in row))
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, columns, extrasaction="ignore", lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: _cell(row.get(k)) for k in columns})
    atomic.write_text(path, buffer.getvalue())


def _cell(value: Any) -> Any:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return ""
    return round(value, 6) if isinstance(value, float) else value


def _worker(job: dict[str, Any], folder: str) -> dict[str, Any]:
    """A pool or Ray task: one torch thread, then :func:`run_job`."""
    rp.one_thread()
    return run_job(RobotJob.from_dict(job), folder)


def commit() -> str:
    """The package's git commit (``+dirty`` with uncommitted changes), or ``unknown``."""
    here = Path(__file__).resolve().parent

    def git(*args: str) -> str:
        done = subprocess.run(
            ["git", *args], cwd=here, capture_output=True, text=True, timeout=20, check=True
        )
        return done.stdout.strip()

    try:
        head = git("rev-parse", "--short=12", "HEAD")
        dirty = git("status", "--porcelain", "--untracked-files=no", "--", str(here.parent))
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return head + ("+dirty" if dirty else "")


# ------------------------------------------------------------------------------ the suite


def run(
    jobs: Sequence[RobotJob],
    out: str | os.PathLike[str],
    workers: int | None = None,
    backend: str = "process",
    progress: bool = True,
    address: str | None = None,
    command: str | None = None,
    share_model_learning: bool = True,
) -> list[dict[str, Any]]:
    """Run the robot jobs into the study folder ``out`` (resumable, as the paper's study).

    Returns every job's result, failed ones included. ``workers``, ``address`` and
    ``share_model_learning`` as in :func:`~tips_gym.study.reproduce.reproduce`.
    """
    jobs = list(jobs)
    if not jobs:
        raise ValueError("no jobs to run")
    return rp.reproduce(
        cast(Any, jobs), out, workers=workers, backend=backend, progress=progress,
        address=address, command=command, check=False, worker=_worker,
        share_model_learning=share_model_learning,
    )  # fmt: skip


def load_plan(out: str | os.PathLike[str]) -> list[RobotJob]:
    """The jobs of the robot suite in folder ``out``."""
    path = Path(out) / rp.PLAN
    if not path.is_file():
        raise ValueError(f"{out} is not a study folder: it has no {rp.PLAN}")
    data = json.loads(path.read_text()).get("jobs") or []
    if not data or any(j.get("suite") != "robots" for j in data):
        raise ValueError(f"{out} holds no robot suite (its {rp.PLAN} has other jobs)")
    return [RobotJob.from_dict(j) for j in data]


def interval(values: Sequence[float], confidence: float = 0.95) -> tuple[float, float, float]:
    """Mean and Student-t ``confidence`` interval over seeds (NaN ends with one value)."""
    n = len(values)
    if n == 0:
        return math.nan, math.nan, math.nan
    mean = float(np.mean(values))
    if n < 2:
        return mean, math.nan, math.nan
    from scipy import stats  # here: scipy.stats takes 0.7 s to import, one seed needs none

    half = float(stats.t.ppf(0.5 + confidence / 2, n - 1) * np.std(values, ddof=1) / math.sqrt(n))
    return mean, mean - half, mean + half


FISHING_COLUMNS = ["seed", "after", "episodes", "success_rate", "return_mean", "status"]
LASER_COLUMNS = [
    "character", "seed", "after", "episodes", "hausdorff_cm", "character_height_cm",
    "hausdorff_ratio", "meets_10_percent", "status",
]  # fmt: skip
FIGURES = ("fishing-success.png", "laser-hausdorff.png")


def build(out: str | os.PathLike[str]) -> dict[str, Any]:
    """Write ``fishing.csv``, ``laser.csv``, ``*-summary.csv`` and figures in ``out``."""
    out = Path(out)
    jobs = load_plan(out)
    results = {job.name: _result(out, job) for job in jobs}
    fishing, laser = [], []
    for job in jobs:
        result = results[job.name]
        points = result.get("checkpoints") or [{"after": None}]
        for point in points:
            row: dict[str, Any] = {
                "seed": job.seed, "after": point["after"], "episodes": point.get("episodes"),
                "status": result["status"],
            }  # fmt: skip
            if job.task == "fishing":
                row.update(
                    success_rate=point.get("success_mean"), return_mean=point.get("return_mean")
                )
                fishing.append(row)
            else:
                ratio = point.get("hausdorff_ratio_mean")
                row.update(
                    character=job.character,
                    hausdorff_cm=_scale(point.get("hausdorff_mean"), 100),
                    character_height_cm=_scale(point.get("character_height_mean"), 100),
                    hausdorff_ratio=ratio,
                    meets_10_percent=None if ratio is None else bool(ratio <= RATIO_TARGET),
                    final=point["after"] in (None, job.episodes),
                )
                laser.append(row)
    built: dict[str, Any] = {
        "jobs": jobs,
        "results": results,
        "fishing": fishing,
        "laser": laser,
        "fishing_summary": _fishing_summary(fishing),
        "laser_summary": _laser_summary(laser, jobs),
    }
    _write_csv(out / "fishing.csv", fishing, FISHING_COLUMNS)
    _write_csv(out / "laser.csv", laser, LASER_COLUMNS)
    _write_csv(out / "fishing-summary.csv", built["fishing_summary"], FISHING_SUMMARY_COLUMNS)
    _write_csv(out / "laser-summary.csv", built["laser_summary"], LASER_SUMMARY_COLUMNS)
    (out / "figures").mkdir(exist_ok=True)
    _plot_fishing(fishing, out / "figures" / FIGURES[0])
    _plot_laser(built["laser_summary"], laser, out / "figures" / FIGURES[1])
    return built


def _result(out: Path, job: RobotJob) -> dict[str, Any]:
    path = rp.job_folder(out, cast(Any, job)) / rp.RESULT
    try:
        result: dict[str, Any] = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return {"status": "missing", "name": job.name}
    if result.get("job") != job.to_dict():
        return {"status": "missing", "name": job.name}
    return result


def _scale(value: Any, factor: float) -> float | None:
    return None if value is None else float(value) * factor


FISHING_SUMMARY_COLUMNS = [
    "after", "seeds", "success_mean", "success_low", "success_high", "seeds_at_80_percent",
]  # fmt: skip
LASER_SUMMARY_COLUMNS = [
    "character", "after", "seeds", "ratio_mean", "ratio_low", "ratio_high",
    "seeds_within_10_percent", "meets_10_percent",
]  # fmt: skip


def _fishing_summary(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    by_after: dict[int, list[float]] = defaultdict(list)
    for row in rows:
        if row["status"] == "ok" and row["success_rate"] is not None:
            by_after[row["after"]].append(float(row["success_rate"]))
    summary = []
    for after, values in sorted(by_after.items()):
        mean, low, high = interval(values)
        summary.append({
            "after": after, "seeds": len(values), "success_mean": mean, "success_low": low,
            "success_high": high,
            "seeds_at_80_percent": sum(v >= SUCCESS_TARGET for v in values),
        })  # fmt: skip
    return summary


def _laser_summary(rows: list[dict[str, Any]], jobs: Sequence[RobotJob]) -> list[dict[str, Any]]:
    by_character: dict[str, list[float]] = defaultdict(list)
    after: dict[str, int] = {}
    for row in rows:  # the policy after the last teaching episode
        if row["status"] == "ok" and row["final"] and row["hausdorff_ratio"] is not None:
            by_character[row["character"]].append(float(row["hausdorff_ratio"]))
            after[row["character"]] = row["after"]
    summary = []
    for character in dict.fromkeys(j.character for j in jobs if j.character is not None):
        values = by_character.get(character, [])
        mean, low, high = interval(values)
        summary.append({
            "character": character, "after": after.get(character), "seeds": len(values),
            "ratio_mean": mean, "ratio_low": low, "ratio_high": high,
            "seeds_within_10_percent": sum(v <= RATIO_TARGET for v in values),
            "meets_10_percent": bool(values) and mean <= RATIO_TARGET,
        })  # fmt: skip
    return summary


def fishing_verdict(built: dict[str, Any]) -> tuple[int, int]:
    """Seeds whose policy reached >= 80 % success at some checkpoint, and seeds run."""
    reached: dict[int, bool] = {}
    for row in built["fishing"]:
        if row["status"] != "ok":
            continue
        ok = row["success_rate"] is not None and row["success_rate"] >= SUCCESS_TARGET
        reached[row["seed"]] = reached.get(row["seed"], False) or bool(ok)
    return sum(reached.values()), len(reached)


def _plot_fishing(rows: list[dict[str, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(figsize=(6.0, 3.6))
    seeds = sorted({r["seed"] for r in rows if r["success_rate"] is not None})
    for seed in seeds:
        mine = [r for r in rows if r["seed"] == seed and r["success_rate"] is not None]
        axes.plot(
            [r["after"] for r in mine], [100 * r["success_rate"] for r in mine],
            marker="o", label=f"seed {seed}",
        )  # fmt: skip
    axes.axhline(100 * SUCCESS_TARGET, color="grey", linestyle="--", label="80 % target")
    axes.set(
        xlabel="teaching episodes", ylabel="success of the policy alone (%)",
        ylim=(-5, 105), title="iiwa Fishing: TIPS, simulated non-expert teacher",
    )  # fmt: skip
    axes.legend(fontsize="small")
    figure.tight_layout()
    atomic.save_figure(figure, path, dpi=110)
    plt.close(figure)


def _plot_laser(summary: list[dict[str, Any]], rows: list[dict[str, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(figsize=(6.0, 3.6))
    for x, row in enumerate(summary):
        mean = row["ratio_mean"]
        if row["seeds"]:
            low, high = row["ratio_low"], row["ratio_high"]
            err = None if math.isnan(low) else [[100 * (mean - low)], [100 * (high - mean)]]
            color = "tab:green" if row["meets_10_percent"] else "tab:red"
            axes.bar(x, 100 * mean, yerr=err, color=color, alpha=0.6, capsize=4)
        seeds = [r for r in rows if r["character"] == row["character"] and r["final"]]
        seeds = [r for r in seeds if r["hausdorff_ratio"] is not None]
        axes.plot([x] * len(seeds), [100 * r["hausdorff_ratio"] for r in seeds], "k.", markersize=5)
    axes.axhline(100 * RATIO_TARGET, color="grey", linestyle="--", label="10 % target")
    axes.set_xticks(range(len(summary)), [r["character"] for r in summary])
    axes.set(
        xlabel="character", ylabel="Hausdorff distance / height (%)",
        title="iiwa laser drawing: TIPS, policy alone after teaching",
    )  # fmt: skip
    axes.legend(fontsize="small")
    figure.tight_layout()
    atomic.save_figure(figure, path, dpi=110)
    plt.close(figure)


# ------------------------------------------------------------------------------ the page

DATA = ("fishing.csv", "fishing-summary.csv", "laser.csv", "laser-summary.csv")


def write_page(
    out: str | os.PathLike[str], page: str | os.PathLike[str], command: str | None = None
) -> Path:
    """Write the robot suite's Markdown page ``page`` from the study folder ``out``.

    The figures go to ``images/robots/`` and the CSVs to ``data/robots/`` beside the page.
    """
    out, page = Path(out), Path(page)
    built = build(out)
    images, data = page.parent / "images" / "robots", page.parent / "data" / "robots"
    images.mkdir(parents=True, exist_ok=True)
    data.mkdir(parents=True, exist_ok=True)
    for name in FIGURES:
        atomic.write_bytes(images / name, (out / "figures" / name).read_bytes())
    for name in DATA:
        atomic.write_bytes(data / name, (out / name).read_bytes())
    study_path = out / rp.STUDY
    study = json.loads(study_path.read_text()) if study_path.is_file() else {}
    command = command or f"tips-gym reproduce --suite robots --report {out} --page {page}"
    rel = lambda p: os.path.relpath(p, page.parent).replace(os.sep, "/")  # noqa: E731
    lines = _page_head(built, study, command)
    lines += _fishing_section(built, rel(images / FIGURES[0]))
    task_page = page.parent / "tasks" / "laser-drawing.md"
    why = rel(task_page) + "#why-characters-miss-10" if task_page.is_file() else None
    lines += _laser_section(built, rel(images / FIGURES[1]), why)
    lines += ["## Data", "", *(f"- [`{n}`]({rel(data / n)})" for n in DATA), ""]
    atomic.write_text(page, "\n".join(lines))
    return page


def _pct(value: Any, digits: int = 0) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "—"
    return f"{100 * float(value):.{digits}f} %"


def _range(low: Any, high: Any, digits: int, most: float = math.inf) -> str:
    """``low – high`` in percent, within ``[0, most]``; ``—`` without an interval (one seed).

    Both measures are non-negative (and a success rate at most 1), so the t interval of
    a few seeds is cut at those bounds.
    """
    if _pct(low) == "—" or _pct(high) == "—":
        return "—"
    low, high = max(float(low), 0.0), min(float(high), most)
    return f"{_pct(low, digits)} – {_pct(high, digits)}"


def _page_head(built: dict[str, Any], study: dict[str, Any], command: str) -> list[str]:
    jobs: list[RobotJob] = built["jobs"]
    results = built["results"].values()
    sessions = study.get("sessions", [])
    machine = study.get("machine", {})
    counts: dict[str, int] = defaultdict(int)
    for result in results:
        counts[result["status"]] += 1
    commits = sorted({str(r.get("commit")) for r in results if r.get("commit")})
    wall = sum(float(s.get("wall_seconds") or 0.0) for s in sessions)
    own = sum(float(r.get("wall_seconds") or 0.0) for r in results)
    full = sum(j.cost() for j in plan())
    lines = [
        "# Robot validations: iiwa Fishing and laser drawing",
        "",
        "<!-- Generated by `" + command + "`; do not edit by hand. -->",
        "",
        f"*This page is generated from the study folder by `{command}`. Every number, table "
        "and figure comes from the CSVs written there; rerun the command to update it.*",
        "",
    ]
    if not is_full(jobs):
        lines += [
            '!!! warning "A reduced run"',
            "    These numbers come from a reduced plan (fewer seeds, episodes or characters "
            "than the suite's 3 seeds, 60 Fishing and 80 laser episodes, every character): "
            "they check the pipeline end to end, they do not decide the targets. The full "
            "suite is `tips-gym reproduce --suite robots --page docs/robots.md`; its "
            f"projected cost is {full / 3600:.1f} CPU hours with one worker (one job "
            "per core runs them in parallel).",
            "",
        ]
    lines += [
        "## How it was run",
        "",
        "```text",  # a record of what ran, not a block for a reader to run
        *(f"$ {c}" for c in dict.fromkeys(s.get("command", "") for s in sessions) if c),
        "```",
        "",
        "- TIPS with each task's preset (the paper's Table 1 settings) and its simulated "
        f"`{jobs[0].teacher}` teacher (feedback at half the steps, 10 % wrong signs)",
        f"- seeds: {', '.join(map(str, sorted({j.seed for j in jobs})))}",
        f"- evaluation: the policy alone on reset seeds {EVAL_SEED} …, no feedback, no learning",
        f"- jobs: {len(jobs)} ({', '.join(f'{n} {s}' for s, n in sorted(counts.items()))})",
        f"- commit of the jobs: {', '.join(f'`{c}`' for c in commits) or '—'}; of the "
        f"tables and this page: `{commit()}`",
        f"- wall time: {wall / 60:.1f} min over {len(sessions)} session(s); the jobs' own "
        f"times add up to {own / 60:.1f} min",
        f"- machine: {machine.get('cpu', '?')}, {machine.get('cores', '?')} cores, "
        f"{machine.get('system', '?')}, Python {machine.get('python', '?')}, "
        f"torch {machine.get('torch', '?')}; workers: "
        + ", ".join(sorted({f"{s.get('backend')} × {s.get('workers')}" for s in sessions})),
        "",
    ]
    return lines


def _fishing_section(built: dict[str, Any], figure: str) -> list[str]:
    rows, summary = built["fishing"], built["fishing_summary"]
    if not rows:
        return []
    reached, seeds = fishing_verdict(built)
    target = math.ceil(2 * max(seeds, 1) / 3)
    lines = [
        "## Fishing",
        "",
        f"Success of the policy alone over evaluation episodes after every {FISHING_EVERY} "
        "teaching episodes; mean over seeds with the 95 % t interval (cut at 0 and 100 %).",
        "",
        "| teaching episodes | seeds | success (mean) | 95 % interval | seeds at ≥ 80 % |",
        "|---|---|---|---|---|",
    ]
    for row in summary:
        lines.append(
            f"| {row['after']} | {row['seeds']} | {_pct(row['success_mean'])} | "
            f"{_range(row['success_low'], row['success_high'], 0, most=1.0)} | "
            f"{row['seeds_at_80_percent']} |"
        )
    lines += ["", "| seed | success after " + ", ".join(str(r["after"]) for r in summary) + " |"]
    lines.append("|---|---|")
    for seed in sorted({r["seed"] for r in rows}):
        mine = [r for r in rows if r["seed"] == seed]
        lines.append(f"| {seed} | " + " / ".join(_pct(r["success_rate"]) for r in mine) + " |")
    if seeds < SEEDS:
        verdict = f"not decided (the target needs {SEEDS} seeds)"
    else:
        verdict = "met" if reached >= target else "not met"
    lines += [
        "",
        f"**{reached} of {seeds} seed(s)** reach ≥ 80 % success within "
        f"{max((r['after'] or 0) for r in rows)} teaching episodes (target: ≥ 2 of 3 "
        f"seeds within 60): **{verdict}**.",
        "",
        f"![Fishing success over teaching episodes]({figure})",
        "",
    ]
    return lines


def _laser_section(built: dict[str, Any], figure: str, why: str | None = None) -> list[str]:
    summary = built["laser_summary"]
    if not summary:
        return []
    lines = [
        "## Laser drawing",
        "",
        "Hausdorff distance between the drawn trail and the reference over the character's "
        "height, of the policy alone after the last teaching episode (mean over the "
        "evaluation episodes, then over seeds with the 95 % t interval, cut at 0).",
        "",
        "| character | teaching episodes | seeds | Hausdorff / height | 95 % interval | "
        "seeds within 10 % | meets 10 % |",
        "|---|---|---|---|---|---|---|",
    ]
    for row in summary:
        lines.append(
            f"| `{row['character']}` | {row['after'] or '—'} | {row['seeds']} | "
            f"{_pct(row['ratio_mean'], 1)} | {_range(row['ratio_low'], row['ratio_high'], 1)} | "
            f"{row['seeds_within_10_percent']} | "
            f"{'yes' if row['meets_10_percent'] else 'no'} |"
        )
    meet = [f"`{r['character']}`" for r in summary if r["meets_10_percent"]]
    fail = [f"`{r['character']}`" for r in summary if r["seeds"] and not r["meets_10_percent"]]
    missing = [f"`{r['character']}`" for r in summary if not r["seeds"]]
    offered = ", ".join(f"`{c}`" for c in CHARACTER_NAMES)
    lines += [
        "",
        f"- within 10 % (mean over seeds): {', '.join(meet) or 'none'}",
        f"- not within 10 %: {', '.join(fail) or 'none'}",
        *([f"- no finished job: {', '.join(missing)}"] if missing else []),
        f"- characters offered by the task: {offered}",
        *([f"- why characters miss 10 %: [the laser drawing page]({why})"] if why else []),
        "",
        f"![Laser drawing: Hausdorff distance over height per character]({figure})",
        "",
    ]
    return lines
