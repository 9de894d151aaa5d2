"""The competence sweep's page is what its data and the code give.

``docs/data/results/competence/`` holds the sweep's jobs as recorded (a copy of the
study folder); the page's results section built again from a copy of it must match the
committed one, and a recorded job taught again with today's code must give the same
numbers.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from rerun import explain, rerun

from tips_gym.study import competence_sweep as sweep
from tips_gym.study import reproduce as rp
from tips_gym.study.competence_page import BEGIN, END, results_section
from tips_gym.study.competence_sweep import CompetenceJob
from tips_gym.study.paired import paired_difference

DOCS = Path(__file__).resolve().parents[2] / "docs"
PAGE, DATA = DOCS / "competence.md", DOCS / "data" / "results" / "competence"
#: The recorded numbers the rerun must give.
MEASURES = ("auc_20", "final_normalised_return", "feedback_rate")


def _section(text: str) -> str:
    return text.split(BEGIN)[1].split(END)[0].strip("\n")


def test_the_page_s_results_are_built_from_the_committed_data(tmp_path: Path) -> None:
    section = _section(PAGE.read_text())
    command = section.split("`")[1]
    assert command.startswith("tips-gym reproduce --suite competence --report docs/data/")
    copy = tmp_path / "competence"
    shutil.copytree(DATA, copy)  # building writes its CSVs and figure beside the jobs
    built = results_section(sweep.build(copy), copy, command, "data/results/competence.png")
    assert built == section, f"{PAGE} is stale: rebuild it with `{command}`"
    assert (DATA.parent / "competence.csv").read_text() == (copy / "competence.csv").read_text()


def test_a_recorded_job_is_what_the_code_gives(tmp_path: Path) -> None:
    # rerun with the numerics the study recorded (see tests/rerun.py)
    study = json.loads((DATA / rp.STUDY).read_text())
    planned = CompetenceJob("TIPS/ReacherFixedTarget-v0", "dcoach", 3, 0.5)
    committed = json.loads((rp.job_folder(DATA, planned) / rp.RESULT).read_text())  # type: ignore[arg-type]
    job = CompetenceJob.from_dict(committed["job"])  # the task's evaluation episodes too
    assert (job.env_id, job.method, job.seed, job.competence) == ("TIPS/ReacherFixedTarget-v0",
                                                                  "dcoach", 3, 0.5)  # fmt: skip
    again = rerun(study["fingerprint"], f"{__name__}:run_job", job.to_dict(), str(tmp_path / "job"))
    assert again["status"] == "ok", again.get("error")
    why = explain(study["fingerprint"], _section(PAGE.read_text()).split("`")[3])
    for measure in MEASURES:
        assert again[measure] == committed[measure], f"{measure}: {why}"


def run_job(job: dict, folder: str) -> dict:
    """Run a sweep job from its dictionary; its status, error and :data:`MEASURES`."""
    result = sweep.run_job(CompetenceJob.from_dict(job), Path(folder))
    return {k: result.get(k) for k in ("status", "error", *MEASURES)}


def test_the_page_s_before_and_after_on_lunarlander_is_what_the_kept_jobs_give() -> None:
    # the page quotes TIPS's LunarLander jobs before and after the preset took the
    # authors' rules, paired by seed; both sets of jobs are in docs/data
    def results(folder: Path) -> dict[int, dict]:
        found = {}
        for path in folder.glob("tips-intention-seed*/result.json"):
            result = json.loads(path.read_text())
            found[int(result["job"]["seed"])] = result
        return found

    before = results(DOCS / "data" / "competence-lunarlander-before")
    after = results(DATA / "jobs" / "LunarLanderContinuous-v3")
    assert sorted(before) == sorted(after) == list(range(10))
    page = PAGE.read_text()
    for measure in ("auc_20", "final_normalised_return"):
        d = paired_difference(
            {s: r[measure] for s, r in before.items()}, {s: r[measure] for s, r in after.items()}
        )
        assert d is not None
        quoted = f"{d.mean:+.3f} [{d.low:+.3f}, {d.high:+.3f}]".replace("-", "−").lstrip("+")
        assert quoted in " ".join(page.split()), quoted
