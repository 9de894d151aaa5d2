"""Runs side by side: groups by everything but the seed, bands over seeds, the table."""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tips_gym.cli.main import main
from tips_gym.runs import compare
from tips_gym.runs.folder import METRICS

CONFIG = {"env_id": "CartPole-v1", "method": "tips", "teacher": "non_expert", "episodes": 3}


def fake_run(
    folder: Path, seed: int, returns: list[float], rates: list[float], *,
    errors: list[float] | None = None, evals: list[float] | None = None, **config: Any,
) -> Path:  # fmt: skip
    """A run folder with config.json, metrics.csv and (with ``errors``) model.json."""
    folder.mkdir(parents=True)
    (folder / "config.json").write_text(json.dumps({**CONFIG, "seed": seed, **config}))
    with (folder / "metrics.csv").open("w", newline="") as handle:
        writer = csv.DictWriter(handle, METRICS)
        writer.writeheader()
        for i, (ret, rate) in enumerate(zip(returns, rates, strict=True)):
            row = {
                "episode": i,
                "return": ret,
                "normalised_return": ret / 500,
                "steps": 100,
                "demonstrations": i,
                "skipped_nonfinite": 0,
                "feedback_steps": int(rate * 100),
                "feedback_rate": rate,
                "seconds": 1.0,
            }
            if evals is not None:
                row |= {"eval_return_mean": evals[i], "eval_return_std": 0.0,
                        "eval_normalised_return": evals[i] / 500}  # fmt: skip
            writer.writerow(row)
    if errors is not None:  # e = 0.1: an error of 0.05 is 0.5 e
        episodes = [{"episode": i, "error": [x, x / 2]} for i, x in enumerate(errors)]
        model = {"error_constant": [0.1, 0.1], "episodes": episodes}
        (folder / "model.json").write_text(json.dumps(model))
    return folder


def test_runs_that_differ_in_their_seed_are_one_band(tmp_path: Path) -> None:
    a = fake_run(tmp_path / "a", 0, [100, 300, 500], [0.4, 0.2, 0.1], errors=[0.2, 0.1, 0.05])
    b = fake_run(tmp_path / "b", 1, [200, 500], [0.3, 0.1], errors=[0.1, 0.05])
    c = fake_run(tmp_path / "c", 0, [50, 60, 70], [0.5, 0.5, 0.5], method="dcoach",
                 evals=[10, 20, 30])  # fmt: skip
    groups = compare.group_runs([a, c, b])
    assert [g.label for g in groups] == ["tips non_expert", "dcoach non_expert"]
    assert [g.seeds for g in groups] == [[0, 1], [0]]
    done = compare.compare_runs([a, c, b], tmp_path / "side.png")
    assert done.figure.read_bytes()[:4] == b"\x89PNG"
    figure = compare._figure(groups)
    returns, rates, errors = figure.axes  # three panels: a method with an FDM is there
    np.testing.assert_allclose(returns.lines[0].get_ydata(), [150, 400, 500])  # mean of seeds
    np.testing.assert_allclose(returns.lines[2].get_ydata(), [10, 20, 30])  # policy alone
    np.testing.assert_allclose(rates.lines[0].get_ydata(), [35, 15, 10])
    np.testing.assert_allclose(errors.lines[0].get_ydata(), [1.5, 0.75, 0.5])
    assert len(returns.collections) == 1  # a band for the group of two seeds only
    with done.table.open(newline="") as handle:
        table = list(csv.DictReader(handle))
    assert [r["group"] for r in table] == ["tips non_expert", "dcoach non_expert"]
    tips, dcoach = table
    assert (tips["runs"], tips["seeds"], tips["episodes"]) == ("2", "0 1", "3 2")
    assert float(tips["final_return_mean"]) == 500 and float(tips["final_return_std"]) == 0
    assert float(tips["feedback_rate_mean"]) == pytest.approx(np.mean([0.4, 0.2, 0.1, 0.3, 0.1]))
    assert float(tips["final_model_error_e"]) == pytest.approx(0.5)
    assert tips["final_eval_return_mean"] == "" and float(dcoach["final_eval_return_mean"]) == 30
    assert dcoach["final_model_error_e"] == ""


def test_plot_prints_the_table_and_refuses_what_is_not_a_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    a = fake_run(tmp_path / "a", 0, [100, 200], [0.4, 0.2])
    b = fake_run(tmp_path / "b", 0, [0.5, 0.9], [0.4, 0.2], env_id="Other-v0", overrides={"k": 2})
    assert main(["plot", str(a), str(b), "--out", str(tmp_path / "out.svg")]) == 0
    out = capsys.readouterr().out
    assert "CartPole-v1 tips non_expert" in out and "Other-v0 tips non_expert k=2" in out
    assert (tmp_path / "out.svg").is_file() and (tmp_path / "out.csv").is_file()
    figure = compare._figure(compare.group_runs([a, b]))
    assert figure.axes[0].get_ylabel() == "normalised return" and len(figure.axes) == 2
    (tmp_path / "empty").mkdir()
    empty = fake_run(tmp_path / "none", 0, [], [])
    for argv, says in (
        ([str(tmp_path / "empty")], "not a run folder"),
        ([str(empty)], "no finished episodes"),
        ([str(a), "--out", str(tmp_path / "no" / "x.png")], "does not exist"),
    ):
        assert main(["plot", *argv]) == 2
        assert says in capsys.readouterr().err
