"""The paper's comparison study as jobs: plan them, run them in parallel, resume them.

A :class:`Job` is one method taught (or trained) on one task with one seed. It is a
plain, JSON-serialisable configuration; :func:`run_job` turns it into a job folder::

    <out>/jobs/<env>/<method>-seed<seed>/
        job.json          the configuration
        log.txt           what the job printed (episode lines, warnings)
        run/              tips, dcoach, teleop-*: the teaching run (runs.teach)
        demonstrations/   bc, gail: the job's own teleop-action demonstrator run
        minari/           bc, gail: those demonstrations as a Minari dataset
        bc/ or gail/      bc, gail: the baseline's own outputs (result.json)
        result.json       status, final return, normalised return, AUC, wall time

:func:`plan` builds the study's jobs, :func:`reproduce` runs them on a process pool or
on Ray, skipping jobs whose ``result.json`` says ``ok`` (so rerunning the same command
after Ctrl-C or a crash continues the study).
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import platform
import re
import shlex
import shutil
import sys
import time
import traceback
import warnings
from collections import Counter
from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import redirect_stderr, redirect_stdout
from dataclasses import asdict, dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from tips_gym import presets, runs
from tips_gym.baselines.bc import train_bc
from tips_gym.baselines.gail import train_gail
from tips_gym.core import atomic, fit_memo
from tips_gym.core.folder_lock import LOCK
from tips_gym.core.parent_watch import exit_with_parent
from tips_gym.core.progress import bar as progress_bar
from tips_gym.methods import registry as methods
from tips_gym.runs import export_minari
from tips_gym.study import competence, provenance
from tips_gym.study import effort as teacher_effort

__all__ = [
    "BACKENDS",
    "DEFAULT_EVAL_EPISODES",
    "ENVS",
    "METHODS",
    "TEACHERS",
    "Job",
    "JobsFailed",
    "load_plan",
    "machine",
    "one_thread",
    "parse_list",
    "plan",
    "reproduce",
    "run_job",
    "start_pool_worker",
    "taught_by",
]

#: Methods that learn a policy from feedback while teaching (they have a learning curve).
LEARNERS = tuple(m.name for m in methods.METHODS.values() if m.learns_policy)
#: Tele-operation: the demonstrator's own returns, no policy.
TELEOP = tuple(m.name for m in methods.METHODS.values() if not m.learns_policy)
#: The methods compared in the paper, in the order of its figures.
METHODS = (*LEARNERS, *TELEOP, "bc", "gail")
#: Methods whose jobs begin with a model-learning phase (explore, fit the FDM).
MODEL_LEARNING = tuple(m.name for m in methods.METHODS.values() if m.has_model)
#: Imitation from the job's own teleop-action demonstrations.
IMITATION = ("bc", "gail")
#: The study's tasks (each has a preset).
ENVS = ("CartPole-v1", "TIPS/ReacherFixedTarget-v0", "LunarLanderContinuous-v3")
TEACHERS = ("expert", "non_expert")
#: The simulated teachers' models: the oracles (upper bounds) and the fair teachers.
TEACHER_MODELS = presets.TEACHER_MODELS
#: The methods a fair teacher can teach (the others have only an oracle demonstrator).
FAIR_METHODS = presets.FAIR_METHODS
BACKENDS = ("process", "ray")

#: Teaching episodes (tips, dcoach) and demonstration episodes (teleop, bc's and gail's
#: demonstrator) of the full study.
EPISODES = 20
#: Policy-alone evaluation episodes after every teaching episode (the learning curve):
#: CartPole episodes last up to 500 steps, Reacher's 50, LunarLander's up to 1000.
DEFAULT_EVAL_EPISODES = {
    "CartPole-v1": 5,
    "TIPS/ReacherFixedTarget-v0": 10,
    "LunarLanderContinuous-v3": 5,
}
#: Final evaluation episodes of the policy (tips, dcoach, bc, gail).
FINAL_EVAL_EPISODES = 10
#: The seed of the first final evaluation episode (as ``tips-gym evaluate``).
FINAL_EVAL_SEED = 10_000
#: BC and GAIL learn from demonstrations with at least this normalised return.
SUCCESS_THRESHOLD = 0.4

#: ``--quick``: a smoke test of the whole pipeline in a few minutes, not a result.
QUICK = {
    "episodes": 2,
    "eval_episodes": 1,
    "final_eval_episodes": 2,
    "exploration_steps": 200,
    "gail_timesteps": 2048,
}

#: Seconds per job measured with the full study's settings (seed 0, two jobs at a time on
#: two cores), so that within a seed long jobs start first and the last ones are short.
_COST = {
    ("CartPole-v1", "tips"): 27, ("CartPole-v1", "dcoach"): 18,
    ("CartPole-v1", "teleop-action"): 1, ("CartPole-v1", "teleop-state"): 11,
    ("CartPole-v1", "bc"): 4, ("CartPole-v1", "gail"): 136,
    ("TIPS/ReacherFixedTarget-v0", "tips"): 16, ("TIPS/ReacherFixedTarget-v0", "dcoach"): 6,
    ("TIPS/ReacherFixedTarget-v0", "teleop-action"): 2,
    ("TIPS/ReacherFixedTarget-v0", "teleop-state"): 30,
    ("TIPS/ReacherFixedTarget-v0", "bc"): 4, ("TIPS/ReacherFixedTarget-v0", "gail"): 250,
    ("LunarLanderContinuous-v3", "tips"): 43, ("LunarLanderContinuous-v3", "dcoach"): 13,
    ("LunarLanderContinuous-v3", "teleop-action"): 3,
    ("LunarLanderContinuous-v3", "teleop-state"): 27,
    ("LunarLanderContinuous-v3", "bc"): 18, ("LunarLanderContinuous-v3", "gail"): 120,
}  # fmt: skip

PLAN, RESULT, JOB, STUDY, LOG = "plan.json", "result.json", "job.json", "study.json", "log.txt"


@dataclass(frozen=True)
class Job:
    """One method on one task with one seed: everything :func:`run_job` needs.

    Attributes:
        method: One of :data:`METHODS`.
        env_id: A task with a preset.
        seed: Seeds env, wrapper, teacher (and the baseline's training).
        teacher: The simulated teacher's noise preset (``expert``, ``non_expert``).
        teacher_model: ``oracle`` (the expert's own answer) or ``fair`` (knows only
            where the state should go): :data:`TEACHER_MODELS`.
        episodes: Teaching episodes (tips, dcoach) or demonstration episodes (teleop,
            and bc's and gail's demonstrator).
        eval_episodes: Policy-alone evaluation episodes after every teaching episode
            (tips, dcoach; 0: no learning curve).
        final_eval_episodes: Evaluation episodes of the final policy.
        overrides: Wrapper settings replacing the preset's (``runs.teach(overrides=)``);
            empty for the study, a short exploration for ``--quick``.
        gail_timesteps: GAIL's generator budget (``None``: ``train_gail``'s default).

    """

    method: str
    env_id: str
    seed: int
    teacher: str = "non_expert"
    episodes: int = EPISODES
    eval_episodes: int = 0
    final_eval_episodes: int = FINAL_EVAL_EPISODES
    overrides: dict[str, Any] = field(default_factory=dict)
    gail_timesteps: int | None = None
    teacher_model: str = "oracle"

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ValueError(f"unknown method {self.method!r}; choose from {list(METHODS)}")
        if self.teacher not in TEACHERS:
            raise ValueError(f"unknown teacher {self.teacher!r}; choose from {list(TEACHERS)}")
        presets.check_teacher_model(self.teacher_model)
        if self.teacher_model != "oracle" and self.method not in FAIR_METHODS:
            raise ValueError(
                f"{self.method} has only the oracle teacher; the {self.teacher_model} "
                f"teacher teaches {', '.join(FAIR_METHODS)}"
            )
        _check_env(self.env_id)
        for name, minimum in (
            ("seed", 0),
            ("episodes", 1),
            ("eval_episodes", 0),
            ("final_eval_episodes", 1),
        ):
            _check_int(name, getattr(self, name), minimum)
        if self.gail_timesteps is not None:
            _check_int("gail_timesteps", self.gail_timesteps, 1)
        if not isinstance(self.overrides, dict):
            raise ValueError(f"overrides must be a dict, got {self.overrides!r}")

    @property
    def name(self) -> str:
        """``<env>/<method>-seed<seed>`` (``<method>-fair-seed<seed>`` for a fair teacher).

        The job folder below ``<out>/jobs``.
        """
        model = "" if self.teacher_model == "oracle" else f"-{self.teacher_model}"
        return f"{_slug(self.env_id)}/{self.method}{model}-seed{self.seed}"

    def to_dict(self) -> dict[str, Any]:
        """The job as plain JSON types (the default oracle is left out, as in older plans)."""
        data: dict[str, Any] = json.loads(json.dumps(asdict(self)))
        if data["teacher_model"] == "oracle":
            del data["teacher_model"]
        return data

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Job:
        """A job from :meth:`to_dict`'s output (unknown keys are refused)."""
        known = set(cls.__dataclass_fields__)
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"unknown job entries {unknown}")
        return cls(**data)


def plan(
    envs: Sequence[str] = ENVS,
    methods: Sequence[str] = METHODS,
    seeds: int = 5,
    teacher: str = "non_expert",
    quick: bool = False,
    teacher_models: Sequence[str] = ("oracle",),
) -> list[Job]:
    """The study's jobs: every method on every task with seeds ``0 .. seeds - 1``.

    Args:
        envs: Tasks (ids with a preset).
        methods: A subset of :data:`METHODS`.
        seeds: How many seeds, at least 1 (``--quick`` uses one).
        teacher: The simulated teacher's noise preset.
        quick: Two episodes, one evaluation episode, a short exploration and a tiny
            GAIL budget: checks the pipeline end to end in minutes.
        teacher_models: The simulated teachers (:data:`TEACHER_MODELS`); a fair teacher
            teaches the methods of :data:`FAIR_METHODS` among ``methods``, the oracle all.
            A method whose teacher fails the competence check
            (:data:`tips_gym.study.competence.FAILS`) is left out on that task.

    """
    envs, methods = list(envs), list(methods)
    if not envs:
        raise ValueError("no envs given")
    if not methods:
        raise ValueError("no methods given")
    for env_id in envs:
        _check_env(env_id)
    for method in methods:
        if method not in METHODS:
            raise ValueError(f"unknown method {method!r}; choose from {', '.join(METHODS)}")
    if teacher not in TEACHERS:
        raise ValueError(f"unknown teacher {teacher!r}; choose from {', '.join(TEACHERS)}")
    _check_int("seeds", seeds, 1)
    models = list(teacher_models)
    for model in models:
        presets.check_teacher_model(model)
    for name, values in (("envs", envs), ("methods", methods), ("teacher_models", models)):
        if not values:
            raise ValueError(f"no {name} given")
        if len(set(values)) != len(values):
            raise ValueError(f"{name} name one twice: {values}")
    if models != ["oracle"] and not set(methods) & set(FAIR_METHODS):
        raise ValueError(
            f"a fair teacher teaches {', '.join(FAIR_METHODS)}; none of them is among the "
            f"methods {methods}"
        )
    jobs = []
    for model in models:
        taught = taught_by(model, methods)
        for env_id in envs:
            for method in (m for m in taught if not competence.fails(env_id, m, model)):
                for seed in range(1 if quick else seeds):
                    jobs.append(_job(method, env_id, seed, teacher, quick, model))
    return jobs


def taught_by(model: str, methods: Sequence[str]) -> list[str]:
    """The ``methods`` a teacher model teaches: the oracle all, a fair one :data:`FAIR_METHODS`."""
    return [m for m in methods if model == "oracle" or m in FAIR_METHODS]


def _job(
    method: str, env_id: str, seed: int, teacher: str, quick: bool, model: str = "oracle"
) -> Job:
    eval_episodes = DEFAULT_EVAL_EPISODES.get(env_id, 5) if method in LEARNERS else 0
    if not quick:
        return Job(method, env_id, seed, teacher, eval_episodes=eval_episodes, teacher_model=model)
    overrides: dict[str, Any] = {}
    spec = methods.METHODS.get(method)
    if spec is not None and spec.has_model:
        overrides["n_exploration_steps"] = QUICK["exploration_steps"]
    elif spec is not None and "n_normalisation_steps" in spec.settings():
        overrides["n_normalisation_steps"] = QUICK["exploration_steps"]
    return Job(
        method,
        env_id,
        seed,
        teacher,
        episodes=QUICK["episodes"],
        eval_episodes=QUICK["eval_episodes"] if method in LEARNERS else 0,
        final_eval_episodes=QUICK["final_eval_episodes"],
        overrides=overrides,
        gail_timesteps=QUICK["gail_timesteps"] if method == "gail" else None,
        teacher_model=model,
    )


# ------------------------------------------------------------------------------ one job


class NoSuccessfulDemonstrations(Exception):
    """BC or GAIL had no demonstration episode good enough to learn from."""


def run_job(job: Job, out_dir: str | os.PathLike[str]) -> dict[str, Any]:
    """Run one job into its folder ``out_dir`` and return its ``result.json``.

    Whatever was in ``out_dir`` before (an unfinished attempt) is removed first, so a
    job's outputs always come from one attempt. The job never raises: an exception is
    recorded as ``status: failed`` with its traceback, BC's or GAIL's refusal to learn
    without a successful demonstration as ``status: no-demonstrations``.
    """
    folder = Path(out_dir).absolute()
    if folder.exists():
        shutil.rmtree(folder)
    folder.mkdir(parents=True)
    atomic.write_json(folder / JOB, job.to_dict(), default=str)
    start = time.perf_counter()
    loaded = fit_memo.hits()
    result: dict[str, Any] = {
        "job": job.to_dict(),
        "name": job.name,
        "status": "ok",
        "final_return": None,
        "final_return_std": None,
        "final_normalised_return": None,
        "auc_20": None,
        "error": None,
    }
    try:
        with (folder / LOG).open("w") as log, redirect_stdout(log), redirect_stderr(log):
            result.update(_RUNNERS[job.method](job, folder))
    except NoSuccessfulDemonstrations as exc:
        result.update(status="no-demonstrations", error=str(exc))
    except Exception as exc:
        if _no_demonstrations(exc):
            result.update(status="no-demonstrations", error=str(exc))
        else:
            result.update(
                status="failed",
                error=f"{type(exc).__name__}: {exc}",
                traceback=traceback.format_exc(),
            )
    result["wall_seconds"] = time.perf_counter() - start
    # FDM fits this job loaded from the study's shared ones instead of computing them
    result["fits_loaded"] = fit_memo.hits() - loaded
    result["finished"] = datetime.now(timezone.utc).isoformat(timespec="seconds")
    result["host"] = platform.node()
    atomic.write_json(folder / RESULT, _finite(result), default=str)
    return result


def _no_demonstrations(exc: Exception) -> bool:
    """Whether a baseline's error says that no demonstration was successful."""
    if type(exc).__name__ in ("NoSuccessfulDemonstrations", "NoSuccessfulDemonstrationsError"):
        return True
    text = str(exc)
    return bool(
        re.search(r"no successful demonstration", text, re.IGNORECASE)
        or re.search(r"no episode of the dataset reaches", text)
    )


def _teach(job: Job, out: Path, method: str, eval_episodes: int) -> Path:
    kwargs: dict[str, Any] = {}
    if job.overrides:
        kwargs["overrides"] = dict(job.overrides)
    return runs.teach(
        job.env_id,
        method=method,
        teacher=job.teacher,
        episodes=job.episodes,
        seed=job.seed,
        out=out,
        eval_episodes=eval_episodes,
        quiet=True,
        teacher_model=job.teacher_model,
        figure=False,  # the study's figures show every run (report.build)
        **kwargs,
    )


def _metrics(run: Path) -> list[dict[str, str]]:
    import csv

    with (run / "metrics.csv").open(newline="") as handle:
        return list(csv.DictReader(handle))


def _number(text: Any) -> float | None:
    try:
        value = float(text)
    except (TypeError, ValueError):
        return None
    return value if math.isfinite(value) else None


def _auc(rows: list[dict[str, str]], first: int = 20) -> float | None:
    values = [_number(r.get("eval_normalised_return")) for r in rows[:first]]
    finite = [v for v in values if v is not None]
    return sum(finite) / len(finite) if finite and len(finite) == len(values) else None


def _run_learner(job: Job, folder: Path) -> dict[str, Any]:
    run = _teach(job, folder / "run", job.method, job.eval_episodes)
    rows = _metrics(run)
    final = runs.evaluate(run, episodes=job.final_eval_episodes, seed=FINAL_EVAL_SEED)
    return {
        "final_return": final["return_mean"],
        "final_return_std": final["return_std"],
        "final_returns": final["returns"],
        "final_normalised_return": final["normalised_return"],
        "auc_20": _auc(rows),
        "teaching_episodes": len(rows),
        **_effort(run),
    }


def _run_teleop(job: Job, folder: Path) -> dict[str, Any]:
    run = _teach(job, folder / "run", job.method, 0)
    rows = _metrics(run)
    returns = [float(r["return"]) for r in rows]
    normalised = [float(r["normalised_return"]) for r in rows]
    return {
        "final_return": sum(returns) / len(returns),
        "final_return_std": _std(returns),
        "final_normalised_return": sum(normalised) / len(normalised),
        "teaching_episodes": len(rows),
        **_effort(run),
    }


def _effort(run: Path) -> dict[str, Any]:
    """The teacher's effort (:mod:`tips_gym.study.effort`): totals and per episode."""
    episodes = teacher_effort.episode_effort(run)
    return {
        "feedback_signals": sum(e["feedback_signals"] for e in episodes),
        "key_presses": sum(e["key_presses"] for e in episodes),
        "episode_key_presses": [e["key_presses"] for e in episodes],
    }


def _run_imitation(job: Job, folder: Path) -> dict[str, Any]:
    demos = _teach(job, folder / "demonstrations", "teleop-action", 0)
    rows = _metrics(demos)
    demo_normalised = [float(r["normalised_return"]) for r in rows]
    if not any(v >= SUCCESS_THRESHOLD for v in demo_normalised):
        raise NoSuccessfulDemonstrations(
            f"no successful demonstrations: none of the {len(rows)} teleop-action episodes "
            f"reaches a normalised return of {SUCCESS_THRESHOLD} (best "
            f"{max(demo_normalised):.3f})"
        )
    dataset_id = f"tips_gym/{_slug(job.env_id).lower()}-demonstrations-seed{job.seed}-v0"
    dataset = export_minari(demos, dataset_id, root=folder / "minari")
    common: dict[str, Any] = {
        "seed": job.seed,
        "eval_episodes": job.final_eval_episodes,
        "progress": False,
    }
    if job.method == "bc":
        info = train_bc(
            dataset, job.env_id, out=folder / "bc", success_threshold=SUCCESS_THRESHOLD, **common
        ).result
    else:
        if job.gail_timesteps is not None:
            common["total_timesteps"] = job.gail_timesteps
        info = train_gail(
            dataset, job.env_id, out=folder / "gail", success_threshold=SUCCESS_THRESHOLD, **common
        ).result
    returns = [float(r) for r in info.get("eval_returns", [])]
    return {
        "final_return": info.get("eval_return_mean"),
        "final_return_std": _std(returns) if returns else None,
        "final_returns": returns,
        "final_normalised_return": info.get("eval_normalised_return"),
        "episodes_used": info.get("episodes_used"),
        "baseline_seconds": info.get("seconds"),
        "demonstration_normalised_return": sum(demo_normalised) / len(demo_normalised),
        "teaching_episodes": len(rows),
    }


_RUNNERS: dict[str, Callable[[Job, Path], dict[str, Any]]] = {
    "tips": _run_learner,
    "dcoach": _run_learner,
    "teleop-action": _run_teleop,
    "teleop-state": _run_teleop,
    "bc": _run_imitation,
    "gail": _run_imitation,
}


def _worker(job: dict[str, Any], folder: str) -> dict[str, Any]:
    """A pool or Ray task: one torch thread, then :func:`run_job`."""
    one_thread()
    return run_job(Job.from_dict(job), folder)


def _start_worker(fits: str | None, parent: int | None = None) -> None:
    """A pool worker's start: :func:`start_pool_worker`, and the study's shared FDM fits."""
    if parent is None:
        one_thread()
    else:
        start_pool_worker(parent)
    if fits is None:
        return
    try:
        memo = fit_memo.FitMemo(fits, create=False)
    except FileNotFoundError:  # the study ended, removing it, before this worker started
        return
    except OSError as exc:  # the jobs run as they would without sharing
        warnings.warn(f"the study's shared FDM fits are off in this worker: {exc}", stacklevel=1)
        return
    fit_memo.activate(memo)


def start_pool_worker(parent: int) -> None:
    """A pool worker's start: it ends with its pool's process, then :func:`one_thread`.

    ``parent`` is the pool's process id (:func:`~tips_gym.core.parent_watch.exit_with_parent`).
    """
    exit_with_parent(parent)
    one_thread()


def one_thread() -> None:
    """A worker process's start: one torch (and OpenMP) thread, matplotlib's Agg backend."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    os.environ.setdefault("MPLBACKEND", "Agg")
    import torch

    torch.set_num_threads(1)


# ------------------------------------------------------------------------------ the study


def job_folder(out: str | os.PathLike[str], job: Job) -> Path:
    """Where ``job`` writes below the study folder ``out``."""
    return Path(out) / "jobs" / job.name


def load_plan(out: str | os.PathLike[str]) -> list[Job]:
    """The jobs of the study in folder ``out`` (its ``plan.json``)."""
    path = Path(out) / PLAN
    if not path.is_file():
        raise ValueError(f"{out} is not a study folder: it has no {PLAN}")
    data = json.loads(path.read_text())
    return [Job.from_dict(j) for j in data["jobs"]]


class JobsFailed(RuntimeError):
    """Raised by :func:`reproduce` after a study in which some jobs failed.

    Every job has run and every result is written; ``results`` holds them all (in plan
    order) and ``failed`` the failed ones.
    """

    def __init__(self, results: list[dict[str, Any]], out: Path) -> None:
        self.results = results
        self.failed = [r for r in results if r["status"] == "failed"]
        lines = [f"{r['name']}: {r['error']}" for r in self.failed[:5]]
        more = len(self.failed) - len(lines)
        super().__init__(
            f"{len(self.failed)} of {len(results)} jobs failed in {out} (their result.json "
            "has the traceback); rerun the same call to run them again:\n  "
            + "\n  ".join(lines + ([f"... and {more} more"] if more else []))
        )


def reproduce(
    jobs: Sequence[Job],
    out: str | os.PathLike[str],
    workers: int | None = None,
    backend: str = "process",
    progress: bool = True,
    address: str | None = None,
    command: str | None = None,
    check: bool = True,
    worker: Callable[[dict[str, Any], str], dict[str, Any]] | None = None,
    share_model_learning: bool = True,
) -> list[dict[str, Any]]:
    """Run ``jobs`` into the study folder ``out``; returns every job's result, in order.

    Jobs whose ``result.json`` already says ``ok`` (for the same configuration) are
    skipped, so the same call after an interruption continues the study; failed jobs
    are run again. A failing job does not stop the others.

    Args:
        jobs: From :func:`plan`.
        out: The study folder. It must be new, empty, or hold the same plan.
        workers: Jobs that run at once (processes, or Ray tasks), at least 1. Default
            1, or on a running Ray cluster its CPUs (one job a CPU).
        backend: ``"process"`` (a spawn-context process pool) or ``"ray"``.
        progress: A progress bar over the jobs.
        address: With ``backend="ray"``: a running cluster to connect to; default the
            ``RAY_ADDRESS`` environment variable's, else a local Ray instance started
            with ``num_cpus=workers``. Ray is connected before the study folder is
            written, so a cluster that cannot be reached leaves nothing behind.
        command: The command line to record in ``study.json`` (default: ``sys.argv``).
        check: Raise :class:`JobsFailed` at the end when a job failed (False: return
            the results, failed ones included).
        worker: Runs one job in a worker: a module-level ``(job_dict, folder) -> result``
            (default: :func:`run_job` on a :class:`Job`); another suite's jobs need only
            ``name``, ``env_id``, ``method`` and ``to_dict`` (:mod:`tips_gym.study.robots`).
        share_model_learning: With the process backend, the workers share finished
            FDM fits (:mod:`tips_gym.core.fit_memo`, in a temporary folder for the
            length of the call): a job whose model-learning phase an earlier job of the
            study computed (the same task, seed and settings: TIPS and tele-operation
            in state space, or one method with two teachers) loads it instead, with the
            same numbers. The first such job of each seed runs first. False: every job
            computes its own.

    Raises:
        JobsFailed: With ``check``, after every job ran, when one of them failed.
        RuntimeError: When called while a spawned worker imports the calling script
            (the call is not under ``if __name__ == "__main__":``).

    """
    _refuse_in_spawned_import()
    jobs = list(jobs)
    if not jobs:
        raise ValueError("no jobs to run")
    if workers is not None:
        _check_int("workers", workers, 1)
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; choose from {', '.join(BACKENDS)}")
    if address is not None and backend != "ray":
        raise ValueError("an address is for backend='ray'")
    names = [job.name for job in jobs]
    if len(set(names)) != len(names):
        raise ValueError("the plan has two jobs with the same method, env and seed")
    with _backend(backend, workers, address) as count:  # Ray: connected before any folder
        return _study(
            jobs, Path(out).absolute(), count, backend, progress, command, check, worker,
            share_model_learning,
        )  # fmt: skip


def _study(
    jobs: list[Job],
    out: Path,
    workers: int,
    backend: str,
    progress: bool,
    command: str | None,
    check: bool,
    worker: Callable[[dict[str, Any], str], dict[str, Any]] | None,
    share_model_learning: bool,
) -> list[dict[str, Any]]:
    """:func:`reproduce` once the backend is ready (``workers``: the jobs at once)."""
    names = [job.name for job in jobs]
    _claim(out, jobs)
    results: dict[str, dict[str, Any]] = {}
    pending = []
    for job in jobs:
        done = _finished(out, job)
        if done is not None:
            results[job.name] = done
        else:
            pending.append(job)
    pending = _order(pending, share_model_learning)
    from tqdm.auto import tqdm

    bar = progress_bar(
        total=len(jobs), initial=len(results), desc="jobs", unit="job", enabled=progress
    )
    if results and progress:
        tqdm.write(f"{len(results)} of {len(jobs)} jobs already finished in {out}; skipping them")
    started = time.perf_counter()
    run_names = set()

    def finished(result: dict[str, Any]) -> None:
        results[result["name"]] = result
        run_names.add(result["name"])
        bar.update(1)
        bar.set_postfix_str(
            f"last: {result['name']} {result['status']} {result.get('wall_seconds') or 0:.0f} s",
            refresh=True,
        )
        if result["status"] == "failed" and progress:
            tqdm.write(f"failed: {result['name']}: {result['error']}")

    try:
        if pending:
            runner = _run_ray if backend == "ray" else _run_processes
            other: dict[str, Any] = {} if worker is None else {"worker": worker}
            if backend == "process":
                other["share_fits"] = share_model_learning
            runner(pending, out, workers, finished, **other)
    except KeyboardInterrupt:
        bar.close()
        print(
            f"\ninterrupted: {len(results)} of {len(jobs)} jobs are finished and kept in "
            f"{out}; the running ones are lost. Run the same command again to continue.",
            file=sys.stderr,
        )
        _record_session(out, started, run_names, backend, workers, command, interrupted=True)
        raise
    bar.close()
    nodes = {results[name].get("ray_node") for name in run_names} - {None}
    _record_session(
        out, started, run_names, backend, workers, command, interrupted=False,
        nodes=len(nodes) if backend == "ray" else None,
    )  # fmt: skip
    ordered = [results[name] for name in names]
    if check and any(r["status"] == "failed" for r in ordered):
        raise JobsFailed(ordered, out)
    return ordered


def _order(jobs: list[Any], share_model_learning: bool) -> list[Any]:
    """The order jobs start in.

    Seed by seed, the long jobs of each seed first: a study stopped early has the same
    seeds of every method, task and teacher, and the last jobs to finish are short.
    With ``share_model_learning``, the first job of each model-learning phase that
    several jobs share goes before the other jobs of its seed, so that theirs is
    usually computed by the time they start.
    """
    ordered = sorted(jobs, key=lambda j: (j.seed, -_cost(j)))
    if not share_model_learning:
        return ordered
    groups = [_model_learning(job) for job in ordered]
    shared = Counter(groups)
    leads = {
        i for i, g in enumerate(groups) if g is not None and shared[g] > 1 and groups.index(g) == i
    }
    # a stable sort: the leading jobs of a seed, then its others, each in the order above
    by_seed = sorted(enumerate(ordered), key=lambda item: (item[1].seed, item[0] not in leads))
    return [job for _, job in by_seed]


def _model_learning(job: Any) -> str | None:
    """What a job's model-learning phase depends on (None: the job has none)."""
    if not isinstance(job, Job) or job.method not in MODEL_LEARNING:
        return None
    return json.dumps([job.env_id, job.seed, job.overrides or {}], sort_keys=True, default=str)


def _cost(job: Any) -> float:
    """A job's expected time, for the order: its own ``cost()`` where it has one."""
    own = getattr(job, "cost", None)
    return float(own()) if callable(own) else _COST.get((job.env_id, job.method), 10)


def _refuse_in_spawned_import() -> None:
    """Fail clearly when a spawned worker, importing the main script, reaches the study."""
    main = sys.modules.get("__main__")
    if getattr(main, "__name__", None) == "__mp_main__":
        raise RuntimeError(
            "reproduce() was called while a worker process imported the main script: the "
            "process backend starts its workers with 'spawn', which imports that script "
            'again. Put the call under `if __name__ == "__main__":`'
        )


def _claim(out: Path, jobs: list[Job]) -> None:
    """Write ``plan.json``, or check that the folder's plan is this one."""
    path = out / PLAN
    wanted = [job.to_dict() for job in jobs]
    if path.exists():
        try:
            existing = json.loads(path.read_text()).get("jobs")
        except (json.JSONDecodeError, AttributeError) as exc:
            raise ValueError(f"{path} is not a study plan: {exc}") from exc
        key = lambda j: json.dumps(j, sort_keys=True)  # noqa: E731
        before, after = set(map(key, existing or [])), set(map(key, wanted))
        if not before <= after:
            raise ValueError(
                f"{out} holds a different study (its {PLAN} has other jobs or settings); "
                "choose another --out, or rerun it with the arguments that made it"
            )
        if before != after:  # the same study with more jobs: more seeds, tasks, methods
            print(
                f"{out}: the study grows from {len(before)} to {len(after)} jobs; the "
                f"{len(before)} of its plan are kept",
                file=sys.stderr,
            )
            atomic.write_json(path, {"study": "tips-gym reproduce", "jobs": wanted}, default=str)
        return
    if out.exists() and any(p.name != LOCK for p in out.iterdir()):
        raise ValueError(f"{out} is not empty and holds no study {PLAN}; choose another --out")
    out.mkdir(parents=True, exist_ok=True)
    atomic.write_json(path, {"study": "tips-gym reproduce", "jobs": wanted}, default=str)


def _finished(out: Path, job: Job) -> dict[str, Any] | None:
    """The job's result if it finished ``ok`` with this configuration, else None."""
    path = job_folder(out, job) / RESULT
    try:
        result = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None
    ok = result.get("status") == "ok" and result.get("job") == job.to_dict()
    return result if ok else None


def _script_command() -> str:
    """The command line of the calling process: ``python script.py ...`` for a script."""
    argv = list(sys.argv) or ["python"]
    if argv[0].endswith(".py"):
        argv = ["python", *argv]
    return shlex.join(argv)


def _record_session(
    out: Path,
    started: float,
    ran: set[str],
    backend: str,
    workers: int,
    command: str | None,
    interrupted: bool,
    nodes: int | None = None,
) -> None:
    """Add this session to ``study.json`` (``ray_nodes``: the Ray nodes its jobs ran on)."""
    path = out / STUDY
    study = json.loads(path.read_text()) if path.is_file() else {"sessions": []}
    study["machine"] = machine()
    study["fingerprint"] = provenance.fingerprint()
    study["sessions"].append(
        {
            **provenance.commit(),
            "source_digest": provenance.source_digest(),
            "started": datetime.fromtimestamp(
                time.time() - (time.perf_counter() - started), timezone.utc
            ).isoformat(timespec="seconds"),
            "wall_seconds": time.perf_counter() - started,
            "jobs_run": len(ran),
            "backend": backend,
            "workers": workers,
            "command": command or _script_command(),
            "interrupted": interrupted,
            **({} if nodes is None else {"ray_nodes": nodes}),
        }
    )
    atomic.write_json(path, study, default=str)


def machine() -> dict[str, Any]:
    """The machine a study ran on: host, CPU, cores, OS, Python, torch."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:
        usable = os.cpu_count() or 1
    import torch

    return {
        "host": platform.node(),
        "cpu": cpu,
        "cores": usable,
        "system": f"{platform.system()} {platform.release()}",
        "python": platform.python_version(),
        "torch": torch.__version__,
    }


def _run_processes(
    jobs: list[Job],
    out: Path,
    workers: int,
    finished: Callable[[dict[str, Any]], None],
    worker: Callable[[dict[str, Any], str], dict[str, Any]] = _worker,
    share_fits: bool = True,
) -> None:
    """A spawn-context process pool; a pool whose worker died is replaced.

    With ``share_fits`` its workers share one :class:`~tips_gym.core.fit_memo.FitMemo`
    in a temporary folder, removed at the end.
    """
    folder: contextlib.AbstractContextManager[str | None] = (
        fit_memo.temporary_store() if share_fits else contextlib.nullcontext()
    )
    with folder as fits:
        _pools(jobs, out, workers, finished, worker, fits)


def _pools(
    jobs: list[Job],
    out: Path,
    workers: int,
    finished: Callable[[dict[str, Any]], None],
    worker: Callable[[dict[str, Any], str], dict[str, Any]],
    fits: str | None,
) -> None:
    import multiprocessing
    from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    queue = list(jobs)
    context = multiprocessing.get_context("spawn")
    while queue:
        pool = ProcessPoolExecutor(
            max_workers=workers,
            mp_context=context,
            initializer=_start_worker,
            initargs=(fits, os.getpid()),
        )
        running: dict[Future[dict[str, Any]], Job] = {}
        broken = False
        try:
            while queue or running:
                while queue and len(running) < workers and not broken:
                    job = queue.pop(0)
                    folder = str(job_folder(out, job))
                    running[pool.submit(worker, job.to_dict(), folder)] = job
                if not running:
                    break
                done, _ = wait(running, return_when=FIRST_COMPLETED)
                for future in done:
                    job = running.pop(future)
                    try:
                        finished(future.result())
                    except BrokenProcessPool as exc:
                        broken = True
                        finished(_crashed(out, job, f"the worker process died ({exc}){_DIED_HINT}"))
                if broken and not running:
                    break
        except KeyboardInterrupt:
            _terminate(pool)
            raise
        # the last pool's workers exit (about a second: their interpreters shut down) while
        # the caller writes the report; a broken pool is gone before its replacement starts
        pool.shutdown(wait=bool(queue))


_DIED_HINT = (
    '; a script that starts the study must do so under `if __name__ == "__main__":`, '
    "since each worker imports it"
)


def _terminate(pool: Any) -> None:
    """Stop a pool at once: cancel what has not started, end the running workers."""
    processes = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        if process.is_alive():
            process.terminate()
    for process in processes:
        process.join(timeout=10)


def _crashed(out: Path, job: Job, error: str) -> dict[str, Any]:
    """The result of a job whose process died: written like any failed job."""
    result = {
        "job": job.to_dict(),
        "name": job.name,
        "status": "failed",
        "final_return": None,
        "final_return_std": None,
        "final_normalised_return": None,
        "auc_20": None,
        "error": error,
        "wall_seconds": None,
    }
    folder = job_folder(out, job)
    folder.mkdir(parents=True, exist_ok=True)
    atomic.write_json(folder / RESULT, result, default=str)
    return result


def _import_ray() -> Any:
    try:
        import ray
    except ImportError as exc:
        raise ImportError(
            "the ray backend needs Ray: pip install 'tips_gym[ray]' (or use --backend process)"
        ) from exc
    return ray


@contextlib.contextmanager
def _backend(backend: str, workers: int | None, address: str | None) -> Iterator[int]:
    """The backend made ready; yields the jobs that run at once (see :func:`reproduce`).

    For Ray: a connection to ``address`` or ``RAY_ADDRESS`` (its CPUs are the default
    count), else a local instance of ``workers`` CPUs; shut down at the end.
    """
    if backend != "ray":
        yield workers or 1
        return
    ray = _import_ray()
    address = address or os.environ.get("RAY_ADDRESS") or None
    if address is None:
        ray.init(
            num_cpus=workers or 1,
            include_dashboard=False,
            log_to_driver=False,
            runtime_env={"env_vars": {"OMP_NUM_THREADS": "1", "MPLBACKEND": "Agg"}},
        )
    else:  # Ray refuses num_cpus when it joins a cluster
        ray.init(address=address, include_dashboard=False, log_to_driver=False)
    try:
        if workers is None and address is not None:
            workers = max(1, int(ray.cluster_resources().get("CPU", 1)))
        yield workers or 1
    finally:
        ray.shutdown()


def _run_ray(
    jobs: list[Job],
    out: Path,
    workers: int,
    finished: Callable[[dict[str, Any]], None],
    worker: Callable[[dict[str, Any], str], dict[str, Any]] = _worker,
) -> None:
    """One Ray task per job, at most ``workers`` at once, on the connected Ray.

    Each result names the Ray node that ran it (``ray_node``; not in its result.json).
    """
    ray = _import_ray()
    task = ray.remote(num_cpus=1, max_retries=0)(_on_ray_node)
    queue = list(jobs)
    running: dict[Any, Job] = {}
    while queue or running:
        while queue and len(running) < workers:
            job = queue.pop(0)
            running[task.remote(worker, job.to_dict(), str(job_folder(out, job)))] = job
        done, _ = ray.wait(list(running), num_returns=1)
        for ref in done:
            job = running.pop(ref)
            try:
                finished(ray.get(ref))
            except Exception as exc:  # the worker died (ray.exceptions.RayError)
                finished(_crashed(out, job, f"the Ray task died: {type(exc).__name__}: {exc}"))


def _on_ray_node(
    worker: Callable[[dict[str, Any], str], dict[str, Any]], job: dict[str, Any], folder: str
) -> dict[str, Any]:
    """A Ray task: ``worker``'s result, with the id of the node that ran it."""
    import ray

    return {**worker(job, folder), "ray_node": ray.get_runtime_context().get_node_id()}


# ------------------------------------------------------------------------------ helpers


def parse_list(values: Iterable[str] | str | None, default: Sequence[str]) -> list[str]:
    """Comma- and/or space-separated names (``["a,b", "c"]`` -> ``["a", "b", "c"]``)."""
    if values is None:
        return list(default)
    if isinstance(values, str):
        values = [values]
    return [name for value in values for name in re.split(r"[,\s]+", value) if name]


def _check_env(env_id: str) -> None:
    if env_id not in presets.names():
        raise ValueError(
            f"unknown env {env_id!r}: it has no preset; the study's envs are {', '.join(ENVS)}"
        )


def _check_int(name: str, value: Any, minimum: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ValueError(f"{name} must be an int >= {minimum}, got {value!r}")


def _std(values: Sequence[float]) -> float:
    mean = sum(values) / len(values)
    return math.sqrt(sum((v - mean) ** 2 for v in values) / len(values))


def _slug(env_id: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", env_id)


def _finite(value: Any) -> Any:
    """``value`` with NaN and infinities as None (strict JSON)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(v) for v in value]
    return value
