"""The learning-curve figure says which curve is the policy alone."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from tips_gym.runs import figures
from tips_gym.runs.folder import METRICS_FILE, MetricsFile


def draw(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, evaluated: bool) -> Any:
    rows = []
    for episode, learnt in enumerate([14.0, 80.0, 500.0]):
        row: dict[str, Any] = {
            "episode": episode, "return": 500.0, "normalised_return": 1.0, "steps": 500,
            "feedback_steps": 50, "feedback_rate": 0.1, "demonstrations": 50,
            "skipped_nonfinite": 0, "seconds": 1.0,
        }  # fmt: skip
        if evaluated:
            row.update(eval_return_mean=learnt, eval_return_std=1.0, eval_normalised_return=0.0)
        rows.append(row)
    metrics = MetricsFile(tmp_path / METRICS_FILE, keep=0)
    for row in rows:
        metrics.append(row)
    drawn: list[Any] = []
    monkeypatch.setattr(figures.atomic, "save_figure", lambda fig, path, **kw: drawn.append(fig))
    figures.plot_learning_curve(tmp_path)
    return drawn[0]


def test_with_evaluations_the_figure_names_the_policy_alone(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    fig = draw(tmp_path, monkeypatch, evaluated=True)
    top = fig.axes[0]
    labels = [t.get_text() for t in top.get_legend().get_texts()]
    assert labels == ["teaching episode (teacher helps)", "policy alone (evaluation, mean ± std)"]
    assert "policy alone" in fig._suptitle.get_text()
    assert list(top.containers[0].lines[0].get_ydata()) == [14.0, 80.0, 500.0]


def test_without_evaluations_the_title_says_the_teacher_helps(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    fig = draw(tmp_path, monkeypatch, evaluated=False)
    assert "include the teacher's help" in fig._suptitle.get_text()
