"""``tips-gym teachers --check`` and ``teach --teacher-model intention --competence C``."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tips_gym import cli


def test_teachers_check_prints_a_row_per_competence(capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["teachers", "--check", "--envs", "CartPole-v1", "--steps", "40", "--competence",
            "0,1", "--quiet"]  # fmt: skip
    assert cli.main(argv) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert lines[0].split()[:3] == ["task", "c", "believed=a*"]
    rows = [line.split() for line in lines[1:]]
    assert [r[:2] for r in rows] == [["CartPole-v1", "0"], ["CartPole-v1", "1"]]
    assert rows[1][2] == "100%"  # the exact inverse is the expert on CartPole
    assert rows[0][2] != "100%"
    assert rows[0][-3:] == rows[1][-3:] == ["0%", "/", "0%"]  # silent at the expert's action


def test_teachers_without_check_is_an_error(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["teachers"]) == 2
    assert "--check" in capsys.readouterr().err


def test_a_competence_without_the_intention_teacher_is_refused(
    capsys: pytest.CaptureFixture[str],
) -> None:
    with pytest.raises(SystemExit) as exited:
        cli.main(["teach", "CartPole-v1", "--feedback", "teacher", "--competence", "0.5"])
    assert exited.value.code == 2
    assert "--teacher-model intention" in capsys.readouterr().err


def test_teach_records_the_intention_teacher_with_its_competence(tmp_path: Path) -> None:
    out = tmp_path / "run"
    argv = ["teach", "CartPole-v1", "--feedback", "teacher", "--method", "dcoach",
            "--teacher-model", "intention", "--competence", "0.5", "--episodes", "1",
            "--quiet", "--out", str(out)]  # fmt: skip
    assert cli.main(argv) == 0
    assert json.loads((out / "config.json").read_text())["teacher_model"] == "intention-0.5"
