"""The simulated user study in the docs is what its data and the code give.

``docs/data/user-study-simulated/study/`` holds the files the report read (copied by
``tips-gym study report --copy-inputs``); ``report/`` is the report built from them.
A report built again from the data must match the committed one, and two of its blocks
taught again with today's code must give the same episodes and evaluation. The study
runs with pinned numerics (:mod:`tips_gym.core.numerics`), so the blocks reproduce on
any CPU: they are rerun in a subprocess that pins them too.
"""

from __future__ import annotations

import csv
import json
import tempfile
from pathlib import Path

import pytest
from rerun import explain, rerun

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
def test_the_committed_blocks_are_what_the_code_gives(block: str) -> None:
    # rerun with the numerics the study recorded; pinned numerics reproduce on any CPU
    record = json.loads((STUDY / user_report.STUDY_JSON).read_text())
    assert provenance.pinned(record["fingerprint"]), "the study was not run with pinned numerics"
    differences, again = rerun(record["fingerprint"], f"{__name__}:teach_block", block)
    committed = json.loads((STUDY / "S01" / block / session.EVALUATION).read_text())
    why = explain(record["fingerprint"], "tips-gym study run examples/studies/simulated.toml ...")
    assert differences == [], f"{differences[:3]}: {why}"
    assert again == committed, why


def teach_block(block: str) -> tuple[list[str], dict[str, object]]:
    """Teach participant S01's ``block`` again from its config: metric differences, evaluation."""
    folder = STUDY / "S01" / block
    config = json.loads((folder / "config.json").read_text())
    with tempfile.TemporaryDirectory() as tmp:
        run = runs.teach(
            config["env_id"],
            teacher=NoiseModel(**config["noise"]),
            teacher_model=config["teacher_model"],
            episodes=config["episodes"],
            seed=config["seed"],
            method=config["method"],
            overrides=config["overrides"],
            out=Path(tmp) / "run",
            quiet=True,
        )
        expected = MetricsFile.read(folder / "metrics.csv")
        differences = runs.compare_metrics(expected, MetricsFile.read(run / "metrics.csv"))
        committed = json.loads((folder / session.EVALUATION).read_text())
        again = session.evaluation(
            run, config["env_id"], config["method"], committed["episodes"],
            session.EVALUATION_SEED + config["seed"],
        )  # fmt: skip
    return differences, again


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
