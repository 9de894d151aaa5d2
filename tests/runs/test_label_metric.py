"""``teach(label_share=...)``: label quality checked during teaching, one row per episode."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from tips_gym import runs
from tips_gym.runs.labels import LABEL_COLUMNS, LABELS_FILE

#: A short CartPole model-learning phase and short episodes' worth of teaching.
SMALL = {"n_exploration_steps": 300, "fdm_initial_updates": 200}


def _rows(run: Path) -> list[dict[str, str]]:
    with (run / LABELS_FILE).open(newline="") as handle:
        return list(csv.DictReader(handle))


def test_a_checked_run_writes_each_episodes_agreement_and_resume_goes_on(
    tmp_path: Path,
) -> None:
    lines: list[str] = []
    run = runs.teach(
        "CartPole-v1", teacher="expert", episodes=2, out=tmp_path / "run", quiet=True,
        echo=lines.append, overrides=SMALL, label_share=1.0, figure=False,
    )  # fmt: skip
    assert json.loads((run / "config.json").read_text())["label_share"] == 1.0
    rows = _rows(run)
    assert [r["episode"] for r in rows] == ["0", "1"]
    assert list(rows[0]) == ["episode", *LABEL_COLUMNS]
    for row in rows:
        assert int(row["label_steps"]) > 0
        assert 0.0 <= float(row["label_agreement"]) <= 1.0
    assert all("labels agree" in line for line in lines)
    with (run / "metrics.csv").open(newline="") as handle:
        assert csv.DictReader(handle).fieldnames == runs.METRICS  # the metrics file as it was
    runs.resume(run, episodes=3, quiet=True, echo=lines.append)
    assert [r["episode"] for r in _rows(run)] == ["0", "1", "2"]
    assert int(_rows(run)[2]["label_steps"]) > 0


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"label_share": 0.0}, "label_share must be a number in \\(0, 1\\]"),
        ({"label_share": 1.5}, "label_share must be a number in \\(0, 1\\]"),
        ({"label_share": 0.5, "method": "dcoach"}, "method 'dcoach'"),
    ],
)
def test_label_checks_outside_tips_with_a_simulated_teacher_are_refused(
    tmp_path: Path, kwargs: dict[str, object], match: str
) -> None:
    with pytest.raises(ValueError, match=match):
        runs.teach("CartPole-v1", teacher="expert", out=tmp_path / "r", quiet=True, **kwargs)
    assert not (tmp_path / "r").exists()
