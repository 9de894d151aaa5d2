"""The published results page describes the code: rendered from its data, and the data
matches fresh runs of some of its jobs (:mod:`tips_gym.study.staleness`)."""

from __future__ import annotations

import csv
import re
import shutil
from pathlib import Path

import pytest

from tips_gym.study import page as results_page
from tips_gym.study import report, staleness

pytestmark = pytest.mark.simulator

ROOT = Path(__file__).resolve().parents[2]
PAGE = ROOT / "docs" / "results.md"
DATA = ROOT / "docs" / "data" / "results"
#: The cheapest job of the study, for the tests that edit a copy of the data.
CHEAP = "TIPS_ReacherFixedTarget-v0/dcoach-fair-seed0"


def test_the_page_is_its_data_rendered() -> None:
    # a page edited by hand, or data changed without regenerating the page, fails here
    assert results_page.render(DATA) == PAGE.read_text(), (
        "docs/results.md is not what its data renders: regenerate it with the command on "
        "the page instead of editing it"
    )


def test_the_intention_section_is_the_competence_sweep_s_data(tmp_path: Path) -> None:
    # the section shows each AUC20 row of competence.csv and each row of its effort.csv
    text = results_page.render(DATA)
    section = text.split("## Intention teachers")[1].split("\n## ")[0]
    with (DATA / "competence.csv").open(newline="") as handle:
        rows = [r for r in csv.DictReader(handle) if r["measure"] == "auc_20"]
    assert rows and all(f"| {r['env_id']} | {float(r['competence']):g} |" in section for r in rows)
    with (DATA / "competence" / "effort.csv").open(newline="") as handle:
        effort = list(csv.DictReader(handle))
    methods = re.findall(r"^\| [^|]+ \| (?:TIPS|D-COACH) \|", section, flags=re.M)
    assert effort and len(methods) == len(effort)
    copy = tmp_path / "data" / "results"
    shutil.copytree(DATA, copy)
    (copy / "competence.csv").unlink()
    assert "## Intention teachers" not in results_page.render(copy)  # no sweep, no section


def test_the_claims_table_is_what_the_summary_gives() -> None:
    summary = results_page._read(DATA / "summary.csv")
    fresh = report.claims(summary)
    committed = results_page._read(DATA / "claims.csv")
    assert len(committed) == len(fresh)
    for old, new in zip(committed, fresh, strict=True):
        assert old["holds"] == new["holds"], (old, new)
        for key in ("difference", "low", "high"):
            assert float(old[key]) == pytest.approx(new[key], abs=1e-5), key
    assert all(r["holds"] != "yes" or float(r["low"]) > 0 or r["margin"] for r in committed)


def test_a_generated_page_records_its_commands_as_text_without_test_markers() -> None:
    text = PAGE.read_text()
    assert "docs-test:" not in text  # the page is a user's too: no marker of this project's
    how = text.split("## How it was run", 1)[1]
    assert how.lstrip().startswith("```text\n$ tips-gym reproduce")


def test_a_study_run_from_a_script_records_python_and_the_script(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from tips_gym.study import reproduce

    monkeypatch.setattr("sys.argv", ["st.py", "--fast"])
    assert reproduce._script_command() == "python st.py --fast"
    monkeypatch.setattr("sys.argv", ["/usr/bin/tips-gym", "reproduce"])
    assert reproduce._script_command() == "/usr/bin/tips-gym reproduce"


@pytest.mark.slow
def test_the_pages_numbers_come_from_the_current_code(tmp_path: Path) -> None:
    result = staleness.check(DATA, out=tmp_path)
    assert result.jobs == list(staleness.CHECKED)
    assert not result.stale, f"{result}\nthe page is stale: rerun the study it names"


def _edited_copy(tmp_path: Path) -> Path:
    data = tmp_path / "data" / "results"
    shutil.copytree(DATA, data)
    path = data / "episodes.csv"
    with path.open(newline="") as handle:
        reader = csv.DictReader(handle)
        columns, rows = list(reader.fieldnames or []), list(reader)
    method, model = "dcoach", "fair"
    row = next(
        r
        for r in rows
        if (r["method"], r["teacher_model"], r["seed"], r["episode"]) == (method, model, "0", "0")
        and r["env_id"] == "TIPS/ReacherFixedTarget-v0"
    )
    row["return"] = str(float(row["return"]) + 1.0)
    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, columns)
        writer.writeheader()
        writer.writerows(rows)
    return data


def test_an_edited_number_makes_the_page_stale(tmp_path: Path) -> None:
    data = _edited_copy(tmp_path)
    result = staleness.check(data, jobs=[CHEAP], out=tmp_path)
    assert result.stale
    assert any("episode 0 return" in line for line in result.required), result.required
    assert "STALE" in str(result)


def test_a_job_the_plan_lacks_is_refused() -> None:
    with pytest.raises(ValueError, match="plan has no job"):
        staleness.check(DATA, jobs=["CartPole-v1/tips-seed99"])
