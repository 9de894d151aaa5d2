"""What the ``tips-gym reproduce`` suites of taught jobs share (reaction time, competence).

A suite's job teaches one method with :func:`tips_gym.runs.teach` into its own folder
(:func:`run_in_folder`, :func:`teach_and_evaluate`: AUC20, the final normalised return
and the feedback rate), its study folder grows by any grid (:func:`with_planned`), its
report reads each job's result (:func:`read_result`) into CSVs (:func:`write_csv`), and
:func:`copy_inputs` keeps what the report reads beside a page.
"""

from __future__ import annotations

import csv
import json
import math
import shutil
import time
import traceback
from collections.abc import Callable, Sequence
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path
from typing import Any, Protocol, TypeVar

from tips_gym import runs
from tips_gym.core import atomic
from tips_gym.runs.folder import METRICS_FILE, read_metrics
from tips_gym.study import reproduce as rp

__all__ = [
    "KEPT",
    "QUICK",
    "TaughtJob",
    "copy_inputs",
    "planned",
    "quick_overrides",
    "read_result",
    "run_in_folder",
    "teach_and_evaluate",
    "with_planned",
    "write_csv",
]

#: ``--quick``: 2 teaching episodes, 1 evaluation episode after each, a short exploration.
QUICK = {"episodes": 2, "eval_episodes": 1, "final_eval_episodes": 2, "exploration": 200}
#: What :func:`copy_inputs` keeps of a job: enough to build the report again.
KEPT = (rp.RESULT, "run/config.json", "run/metrics.csv")


class TaughtJob(Protocol):
    """What a suite's job gives the shared pieces (read-only, as a frozen dataclass's)."""

    @property
    def env_id(self) -> str:
        """The task."""
        ...

    @property
    def method(self) -> str:
        """The teaching method (``tips``, ``dcoach``)."""
        ...

    @property
    def seed(self) -> int:
        """Seeds env, wrapper and teacher."""
        ...

    @property
    def episodes(self) -> int:
        """Teaching episodes."""
        ...

    @property
    def eval_episodes(self) -> int:
        """Policy-alone episodes after each teaching episode."""
        ...

    @property
    def final_eval_episodes(self) -> int:
        """Episodes of the final evaluation."""
        ...

    @property
    def name(self) -> str:
        """The job's folder below ``<out>/jobs``."""
        ...

    def to_dict(self) -> dict[str, Any]:
        """The job as plain JSON types, with its ``suite``."""
        ...


J = TypeVar("J", bound=TaughtJob)


def quick_overrides(method: str) -> dict[str, Any]:
    """``--quick``'s short exploration: TIPS's model-learning phase, D-COACH's normalisation."""
    if method == "tips":
        return {"n_exploration_steps": QUICK["exploration"], "fdm_initial_updates": 100}
    return {"n_normalisation_steps": QUICK["exploration"]}


def run_in_folder(
    job: TaughtJob, out_dir: str | Path, teach: Callable[[Path], dict[str, Any]]
) -> dict[str, Any]:
    """``teach(out_dir / "run")`` in a new ``out_dir`` with its output in a log; never raises.

    Returns the job's result (also written as ``result.json``): its name, job, status
    (``ok`` or ``failed`` with the error and traceback), wall time and what ``teach``
    measured.
    """
    folder = Path(out_dir).absolute()
    if folder.exists():
        shutil.rmtree(folder)
    folder.mkdir(parents=True)
    start = time.perf_counter()
    result: dict[str, Any] = {
        "name": job.name, "job": job.to_dict(), "status": "ok", "error": None,
        "env_id": job.env_id, "method": job.method,
    }  # fmt: skip
    try:
        with (folder / rp.LOG).open("w") as log, redirect_stdout(log), redirect_stderr(log):
            result.update(teach(folder / "run"))
    except Exception as exc:
        result.update(
            status="failed", error=f"{type(exc).__name__}: {exc}", traceback=traceback.format_exc()
        )
    result["wall_seconds"] = time.perf_counter() - start
    atomic.write_json(folder / rp.RESULT, rp._finite(result), default=str)
    return result


def teach_and_evaluate(
    job: TaughtJob, run: Path, teacher: Any, teacher_model: str, overrides: dict[str, Any]
) -> dict[str, Any]:
    """Teach ``job`` into ``run``, then evaluate the policy alone (as the paper's study).

    Returns ``auc_20`` (the mean policy-alone normalised return after each teaching
    episode), ``final_normalised_return`` and ``final_return`` (the final evaluation)
    and ``feedback_rate`` (the mean over the teaching episodes).
    """
    path = runs.teach(
        job.env_id, method=job.method, teacher=teacher, teacher_model=teacher_model,
        episodes=job.episodes, seed=job.seed, out=run, eval_episodes=job.eval_episodes,
        quiet=True, overrides=overrides, figure=False,
    )  # fmt: skip
    rows, _ = read_metrics(path / METRICS_FILE)
    curve = [float(r["eval_normalised_return"]) for r in rows]
    final = runs.evaluate(path, episodes=job.final_eval_episodes, seed=rp.FINAL_EVAL_SEED)
    return {
        "auc_20": sum(curve) / len(curve),
        "final_normalised_return": final["normalised_return"],
        "final_return": final["return_mean"],
        "feedback_rate": sum(float(r["feedback_rate"]) for r in rows) / len(rows),
    }


def planned(out: Path, suite: str, from_dict: Callable[[dict[str, Any]], J]) -> list[J]:
    """The jobs of ``suite`` in the study folder ``out``'s plan.

    Raises:
        ValueError: ``out`` has no plan, or its plan holds another suite's jobs.

    """
    path = out / rp.PLAN
    if not path.is_file():
        raise ValueError(f"{out} is not a study folder: it has no {rp.PLAN}")
    data = json.loads(path.read_text()).get("jobs") or []
    if not data or any(j.get("suite") != suite for j in data):
        raise ValueError(f"{out} holds no {suite} suite (its {rp.PLAN} has other jobs)")
    return [from_dict(j) for j in data]


def with_planned(
    jobs: list[J], out: Path, suite: str, from_dict: Callable[[dict[str, Any]], J]
) -> list[J]:
    """The jobs of ``out``'s plan that ``jobs`` does not name, then ``jobs``.

    A study folder so grows by any grid; a new folder, or one that the study's own
    check refuses, gives ``jobs`` alone.
    """
    try:
        earlier = planned(out, suite, from_dict)
    except (OSError, ValueError, TypeError, AttributeError):
        return jobs
    names = {job.name for job in jobs}
    return [job for job in earlier if job.name not in names] + jobs


def read_result(out: Path, job: TaughtJob) -> dict[str, Any]:
    """``job``'s ``result.json`` in the study folder ``out``; ``status: missing`` without one.

    A result written for other settings of the job counts as missing.
    """
    path = rp.job_folder(out, job) / rp.RESULT  # type: ignore[arg-type]
    try:
        result = json.loads(path.read_text())
    except (OSError, ValueError):
        return {"status": "missing"}
    if result.get("job") not in (None, job.to_dict()):
        return {"status": "missing"}
    return dict(result)


def write_csv(path: Path, rows: Sequence[dict[str, Any]], columns: list[str]) -> None:
    """``rows`` as CSV with ``columns``; ``None`` and NaN as empty cells."""

    def cell(value: Any) -> Any:
        return "" if value is None or (isinstance(value, float) and math.isnan(value)) else value

    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=columns, extrasaction="ignore")
        writer.writeheader()
        writer.writerows({k: cell(r.get(k)) for k in columns} for r in rows)


def copy_inputs(out: str | Path, data: str | Path) -> Path:
    """Copy what a suite's report reads (the plan, each job's result, config and metrics).

    The copy is a study folder of its own: its report is the same without the runs'
    checkpoints and logs.
    """
    out, data = Path(out), Path(data)
    if data.exists():
        shutil.rmtree(data)
    data.mkdir(parents=True)
    for name in (rp.PLAN, rp.STUDY):
        if (out / name).exists():
            shutil.copyfile(out / name, data / name)
    for folder in sorted((out / "jobs").glob("*/*")):
        for name in KEPT:
            if (folder / name).exists():
                target = data / folder.relative_to(out) / name
                target.parent.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(folder / name, target)
    return data
