"""The reaction-time page is what its data and the code give.

``docs/data/reaction/`` holds what ``tips-gym reproduce --suite reaction --report``
read (copied beside the page); the page built again from it must match the committed
one, and a recorded job taught again with today's code must give the same numbers.
"""

from __future__ import annotations

import json
from pathlib import Path

from rerun import explain, rerun

from tips_gym.study import reaction
from tips_gym.study import reproduce as rp
from tips_gym.study.reaction import ReactionJob

DOCS = Path(__file__).resolve().parents[2] / "docs"
PAGE, DATA = DOCS / "reaction-time.md", DOCS / "data" / "reaction"


def test_the_committed_page_is_built_from_the_committed_data(tmp_path: Path) -> None:
    command = PAGE.read_text().split("`")[1]
    assert command.startswith("tips-gym reproduce --suite reaction --report docs/data/reaction")
    built = reaction.write_page(DATA, tmp_path / "reaction-time.md", command=command)
    assert built.read_text() == PAGE.read_text(), (
        f"{PAGE} is stale: rebuild it with `{command}`"
    )


def test_a_recorded_job_is_what_the_code_gives(tmp_path: Path) -> None:
    # rerun with the numerics the study recorded (see tests/rerun.py)
    study = json.loads((DATA / rp.STUDY).read_text())
    job = ReactionJob("CartPole-v1", "dcoach", 0, 0.2, "control", credit=False)
    committed = json.loads((rp.job_folder(DATA, job) / rp.RESULT).read_text())  # type: ignore[arg-type]
    assert committed["job"] == job.to_dict()
    again = rerun(study["fingerprint"], f"{__name__}:run_job", job.to_dict(), str(tmp_path / "job"))
    assert again["status"] == "ok", again.get("error")
    why = explain(study["fingerprint"], PAGE.read_text().split("`")[3])  # the run command
    for measure in MEASURES:
        assert again[measure] == committed[measure], f"{measure}: {why}"


#: The recorded numbers the rerun must give.
MEASURES = ("auc_20", "final_normalised_return", "feedback_rate")


def run_job(job: dict, folder: str) -> dict:
    """Run a reaction job from its dictionary; its status, error and :data:`MEASURES`."""
    result = reaction.run_job(ReactionJob.from_dict(job), Path(folder))
    return {k: result.get(k) for k in ("status", "error", *MEASURES)}
