"""Whether a results page still describes the code: rerun some of its jobs and compare.

A page's data folder (:mod:`tips_gym.study.page`) holds the study's plan, its tidy
tables and the fingerprint of the machine that ran it
(:func:`tips_gym.study.provenance.fingerprint`). :func:`check` reruns a few of the
plan's jobs with the current code and compares them with the recorded rows, at the
tables' own precision (six significant digits):

* on a machine with the same fingerprint, every episode row and the job's summary row
  must match: the same code on the same machine and libraries gives the same numbers;
* on another machine, only the first teaching episode (its return, steps and feedback
  steps) must match. Later episodes are compared but not required to match: a
  last-bit difference of one floating-point operation between CPUs or library builds
  grows, on a chaotic task such as LunarLander, into different episodes from the second
  or third episode on.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tips_gym.study import provenance, report
from tips_gym.study import reproduce as rp

__all__ = ["CHECKED", "Check", "check"]

#: The jobs rerun by default: short ones, each teacher model, both learning methods,
#: and one chaotic task.
CHECKED = (
    "TIPS_ReacherFixedTarget-v0/tips-seed0",
    "TIPS_ReacherFixedTarget-v0/dcoach-fair-seed0",
    "TIPS_ReacherFixedTarget-v0/tips-fair-seed0",
    "LunarLanderContinuous-v3/dcoach-seed0",
)
#: The columns of the first episode that must match on any machine.
FIRST_EPISODE = ("return", "steps", "feedback_steps")
#: The summary columns compared (to the digit on the same fingerprint).
SUMMARY = ("status", "final_return", "final_normalised_return", "auc_20", "key_presses")


@dataclass
class Check:
    """What :func:`check` compared.

    Attributes:
        same_machine: Whether the fingerprints match (every number is then required).
        jobs: The jobs rerun.
        required: Mismatches that make the page stale (``job: column: page vs now``).
        informative: Mismatches tolerated across machines (later episodes, summaries).

    """

    same_machine: bool
    jobs: list[str]
    required: list[str] = field(default_factory=list)
    informative: list[str] = field(default_factory=list)

    @property
    def stale(self) -> bool:
        """Whether the page no longer describes the code."""
        return bool(self.required)

    def __str__(self) -> str:
        mode = "to the digit (same machine)" if self.same_machine else "first episodes"
        head = f"{len(self.jobs)} job(s) rerun, compared {mode}: "
        head += "STALE" if self.stale else "the page matches"
        shown = [*(f"  differs: {m}" for m in self.required[:20])]
        shown += [f"  (another machine) {m}" for m in self.informative[:5]]
        return "\n".join([head, *shown])


def check(
    data: str | os.PathLike[str],
    jobs: Sequence[str] = CHECKED,
    out: str | os.PathLike[str] | None = None,
) -> Check:
    """Rerun ``jobs`` of the page's plan in ``data`` and compare them with its tables.

    Args:
        data: The page's data folder (``docs/data/results``).
        jobs: Job names (``<env>/<method>[-fair]-seed<k>``) from the plan.
        out: Where the reruns go (default: a temporary folder, removed afterwards).

    Raises:
        ValueError: A job the plan does not hold, or a data folder without a plan.

    """
    data = Path(data)
    plan = {job.name: job for job in rp.load_plan(data)}
    unknown = [name for name in jobs if name not in plan]
    if unknown:
        raise ValueError(f"{data}'s plan has no job {unknown}; it has e.g. {sorted(plan)[:4]}")
    study_path = data / rp.STUDY
    study = json.loads(study_path.read_text()) if study_path.is_file() else {}
    result = Check(
        provenance.same_fingerprint(study.get("fingerprint"), provenance.fingerprint()),
        list(jobs),
    )
    episodes = _rows(data / "episodes.csv")
    summary = _rows(data / "summary.csv")
    with tempfile.TemporaryDirectory(dir=out) as tmp:
        for name in jobs:
            _compare(result, plan[name], Path(tmp), episodes, summary)
    return result


def _rows(path: Path) -> list[dict[str, str]]:
    import csv

    with path.open(newline="") as handle:
        return list(csv.DictReader(handle))


def _compare(
    result: Check,
    job: rp.Job,
    tmp: Path,
    episodes: list[dict[str, str]],
    summary: list[dict[str, str]],
) -> None:
    """Rerun ``job`` into a one-job study below ``tmp`` and note what differs."""
    study = tmp / job.name.replace("/", "_")
    study.mkdir(parents=True)
    plan = {"study": "tips-gym reproduce", "jobs": [job.to_dict()]}
    (study / rp.PLAN).write_text(json.dumps(plan))
    rp.run_job(job, rp.job_folder(study, job))
    fresh_episodes, fresh_summary = report.collect(study)
    mine = (job.method, job.env_id, str(job.seed), job.teacher_model)
    recorded = [r for r in episodes if _key(r) == mine]
    recorded_summary = [r for r in summary if _key(r) == mine]

    def note(required: bool, text: str) -> None:
        (result.required if required else result.informative).append(f"{job.name}: {text}")

    if len(recorded) != len(fresh_episodes):
        note(
            result.same_machine, f"{len(recorded)} episodes on the page, {len(fresh_episodes)} now"
        )
    for index, (page_row, now) in enumerate(zip(recorded, fresh_episodes, strict=False)):
        for column in report.EPISODE_COLUMNS[4:]:
            if column in ("seconds", "teacher_model"):
                continue
            a, b = page_row.get(column, ""), _cell(now.get(column))
            if a != b:
                first = index == 0 and column in FIRST_EPISODE
                note(
                    first or result.same_machine, f"episode {index} {column}: page {a!r}, now {b!r}"
                )
    for page_row, now in zip(recorded_summary, fresh_summary, strict=False):
        for column in SUMMARY:
            a, b = page_row.get(column, ""), _cell(now.get(column))
            if a != b:
                note(result.same_machine, f"{column}: page {a!r}, now {b!r}")


def _key(row: dict[str, Any]) -> tuple[str, str, str, str]:
    model = row.get("teacher_model") or "oracle"
    return (row["method"], row["env_id"], str(row["seed"]), model)


def _cell(value: Any) -> str:
    """``value`` as the tables write it."""
    if value is None:
        return ""
    if isinstance(value, float):
        return str(report.cell(value))
    return str(value)
