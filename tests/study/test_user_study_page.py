"""The simulated user study in the docs is what its data and the code give.

``docs/data/user-study-simulated/study/`` holds the files the report read (copied by
``tips-gym study report --copy-inputs``); ``report/`` is the report built from them.
A report built again from the data must match the committed one, and two of its blocks
taught again with today's code must give the same episodes and evaluation.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from tips_gym import runs
from tips_gym.feedback.teachers import NoiseModel
from tips_gym.runs.folder import MetricsFile
from tips_gym.study import provenance, session, user_report

DATA = Path(__file__).resolve().parents[2] / "docs" / "data" / "user-study-simulated"
STUDY, REPORT = DATA / "study", DATA / "report"
TABLES = ("blocks.csv", "summary.csv", "comparisons.csv", "order.csv", "report.md")


def test_the_committed_report_is_built_from_the_committed_data(tmp_path: Path) -> None:
    built = user_report.build(STUDY, tmp_path)
    assert built["participants"] == 12 and built["incomplete"] == 0
    for name in TABLES:
        assert (tmp_path / name).read_text() == (REPORT / name).read_text(), (
            f"{REPORT / name} is stale: rebuild it with the command in {STUDY / 'study.json'}"
        )


@pytest.mark.parametrize("block", ["CartPole-v1/tips", "CartPole-v1/dcoach"])
def test_the_committed_blocks_are_what_the_code_gives(tmp_path: Path, block: str) -> None:
    record = json.loads((STUDY / user_report.STUDY_JSON).read_text())
    if not provenance.same_fingerprint(record["fingerprint"], provenance.fingerprint()):
        pytest.skip("the study's data came from another CPU or library build")
    folder = STUDY / "S01" / block
    config = json.loads((folder / "config.json").read_text())
    run = runs.teach(
        config["env_id"],
        teacher=NoiseModel(**config["noise"]),
        teacher_model=config["teacher_model"],
        episodes=config["episodes"],
        seed=config["seed"],
        method=config["method"],
        overrides=config["overrides"],
        out=tmp_path / "run",
        quiet=True,
    )
    expected = MetricsFile.read(folder / "metrics.csv")
    assert runs.compare_metrics(expected, MetricsFile.read(run / "metrics.csv")) == []
    committed = json.loads((folder / session.EVALUATION).read_text())
    again = session.evaluation(
        run, config["env_id"], config["method"], committed["episodes"],
        session.EVALUATION_SEED + config["seed"],
    )  # fmt: skip
    assert again == committed


def test_the_medians_quoted_on_the_user_study_page_are_the_reports() -> None:
    page = (DATA.parents[1] / "user-study.md").read_text()
    with (REPORT / "summary.csv").open(newline="") as handle:
        summary = {(r["task"], r["condition"], r["measure"]): r for r in csv.DictReader(handle)}
    tasks = {"CartPole": "CartPole-v1", "Reacher": "TIPS/ReacherFixedTarget-v0"}
    measures = {"final": "final", "feedback signals": "feedback_signals"}
    conditions = ["teleop-action", "teleop-state", "dcoach", "tips"]
    quoted = 0
    for line in page.splitlines():
        cells = [c.strip() for c in line.strip("|").split("|")]
        task, _, measure = cells[0].partition(", ")
        if task in tasks and measure in measures:
            for condition, cell in zip(conditions, cells[1:], strict=True):
                median = float(summary[(tasks[task], condition, measures[measure])]["median"])
                assert float(cell.replace("−", "-")) == pytest.approx(median, abs=0.0006), line
                quoted += 1
    assert quoted == 16
