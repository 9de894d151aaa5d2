"""Figures leave the user's matplotlib backend as it is (no pyplot, no backend switch)."""

from __future__ import annotations

import csv
import shutil
from collections.abc import Iterator
from pathlib import Path

import matplotlib
import pytest

from tips_gym import runs
from tips_gym.study import selection_bench, selection_studies

DATA = Path(__file__).resolve().parents[2] / "docs" / "data"


@pytest.fixture
def pdf_backend() -> Iterator[None]:
    """A user who chose a backend other than Agg (pdf: present everywhere, non-interactive)."""
    previous = matplotlib.get_backend()
    matplotlib.use("pdf")
    yield
    matplotlib.use(previous)


@pytest.mark.usefixtures("pdf_backend")
def test_the_learning_curve_keeps_the_users_backend(taught_run: Path, tmp_path: Path) -> None:
    run = shutil.copytree(taught_run, tmp_path / "run")
    (run / "learning_curve.png").unlink()
    assert runs.plot_learning_curve(run) == run / "learning_curve.png"
    assert (run / "learning_curve.png").read_bytes()[:4] == b"\x89PNG"
    assert matplotlib.get_backend() == "pdf"


@pytest.mark.usefixtures("pdf_backend")
def test_the_study_figures_keep_the_users_backend(tmp_path: Path) -> None:
    selection_bench.plot(DATA / "selection-bench.json", tmp_path / "bench.png")
    selection_studies.plot_exploration(
        sorted(DATA.glob("selection-exploration-*.json")), tmp_path / "exploration.png"
    )
    assert (tmp_path / "bench.png").is_file() and (tmp_path / "exploration.png").is_file()
    assert matplotlib.get_backend() == "pdf"


def test_a_run_taught_without_its_figure_draws_it_when_resumed(
    taught_run: Path, tmp_path: Path
) -> None:
    run = runs.teach(  # the shared ``taught_run``'s call (conftest.py), without its figure
        "CartPole-v1", episodes=2, seed=3, out=tmp_path / "run", quiet=True, figure=False
    )
    assert not (run / "learning_curve.png").exists()
    # the same run as with its figure (each episode's wall time aside)
    assert _untimed(run / "metrics.csv") == _untimed(taught_run / "metrics.csv")
    runs.resume(run, quiet=True, echo=lambda line: None)
    assert (run / "learning_curve.png").read_bytes()[:4] == b"\x89PNG"


def _untimed(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as handle:
        return [{k: v for k, v in row.items() if k != "seconds"} for row in csv.DictReader(handle)]
