"""``tips-gym reproduce --suite competence``: its plan, its pairing, its crossover, its command."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from tips_gym.cli.main import main
from tips_gym.study import competence_sweep as sweep
from tips_gym.study import reproduce as rp
from tips_gym.study.competence_page import BEGIN, END, results_section
from tips_gym.study.competence_sweep import CompetenceJob

CARTPOLE = "CartPole-v1"


def test_the_plan_has_one_tips_job_per_task_and_seed_and_one_dcoach_job_per_competence() -> None:
    jobs = sweep.plan(tasks=[CARTPOLE, "TIPS/ReacherFixedTarget-v0"], competences=[1, 0, 0.5],
                      seeds=2)  # fmt: skip
    tips = [j for j in jobs if j.method == "tips"]
    dcoach = [j for j in jobs if j.method == "dcoach"]
    assert len(tips) == 2 * 2 and len(dcoach) == 2 * 2 * 3
    assert {j.teacher_model for j in tips} == {"intention"}
    assert {j.teacher_model for j in dcoach} == {"intention-0", "intention-0.5", "intention-1"}
    names = {j.name for j in jobs}
    assert "CartPole-v1/tips-intention-seed1" in names
    assert "TIPS_ReacherFixedTarget-v0/dcoach-c0.5-seed0" in names
    assert len(names) == len(jobs)
    assert all(CompetenceJob.from_dict(j.to_dict()) == j for j in jobs)


def test_a_repeated_competence_is_one_job_and_quick_shortens_the_run() -> None:
    jobs = sweep.plan(tasks=[CARTPOLE], competences=[0.5, 0.5, 1.0], seeds=1, quick=True)
    assert [j.competence for j in jobs] == [None, 0.5, 1.0]
    assert {j.episodes for j in jobs} == {2}
    assert jobs[0].overrides["n_exploration_steps"] == 200
    assert "n_normalisation_steps" in jobs[1].overrides


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [({"competences": [1.5]}, "competence must be a number in \\[0, 1\\], got 1.5"),
     ({"competences": [-0.25]}, "got -0.25"), ({"competences": []}, "no competences"),
     ({"tasks": ["Pendulum-v1"]}, "unknown task 'Pendulum-v1'"), ({"seeds": 0}, "seeds"),
     ({"tasks": []}, "no tasks")],
)  # fmt: skip
def test_the_plan_refuses_what_the_sweep_does_not_measure(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        sweep.plan(**{"tasks": [CARTPOLE], "competences": [0.5], "seeds": 1, **kwargs})


def test_a_job_refuses_a_competence_on_tips_and_none_on_dcoach() -> None:
    with pytest.raises(ValueError, match="state interface"):
        CompetenceJob(CARTPOLE, "tips", 0, 0.5)
    with pytest.raises(TypeError, match="competence must be a number"):
        CompetenceJob(CARTPOLE, "dcoach", 0)
    with pytest.raises(ValueError, match="unknown method"):
        CompetenceJob(CARTPOLE, "bc", 0, 0.5)


def test_the_crossover_is_where_the_line_between_neighbours_meets_zero() -> None:
    assert sweep.crossovers([(0.0, -0.3), (0.25, -0.1), (0.5, 0.3), (1.0, 0.4)]) == [
        pytest.approx(0.25 + 0.25 * 0.1 / 0.4)
    ]
    assert sweep.crossovers([(1.0, -0.2), (0.0, 0.2)]) == [pytest.approx(0.5)]  # any order
    assert sweep.crossovers([(0.0, 0.2), (0.5, 0.0), (1.0, -0.1)]) == [0.5]
    assert sweep.crossovers([(0.0, 0.5), (0.5, 0.1), (1.0, 0.05)]) == []
    assert sweep.crossovers([(0.0, 0.0), (1.0, 0.0)]) == []


def _result(job: CompetenceJob, auc: float) -> dict:
    return {"name": job.name, "job": job.to_dict(), "status": "ok", "auc_20": auc,
            "final_normalised_return": auc / 2, "feedback_rate": 0.1,
            "wall_seconds": 1.0}  # fmt: skip


def _study(tmp_path: Path, auc: dict[float | None, list[float]]) -> Path:
    """A study folder on CartPole whose jobs finished with the given AUC20 per seed."""
    jobs = sweep.plan(tasks=[CARTPOLE], competences=[c for c in auc if c is not None], seeds=3)
    out = tmp_path / "study"
    out.mkdir()
    (out / rp.PLAN).write_text(json.dumps({"jobs": [j.to_dict() for j in jobs]}))
    for job in jobs:
        folder = rp.job_folder(out, job)  # type: ignore[arg-type]
        folder.mkdir(parents=True)
        (folder / rp.RESULT).write_text(json.dumps(_result(job, auc[job.competence][job.seed])))
    return out


#: TIPS's AUC20 per seed, and D-COACH's at competence 0 and 1: TIPS is ahead by 0.3 on
#: every seed at 0, behind by 0.15 to 0.25 at 1, so the difference crosses 0 at 0.6.
AUC = {None: [0.6, 0.7, 0.8], 0.0: [0.3, 0.4, 0.5], 1.0: [0.75, 0.9, 1.05]}


def test_the_sweep_pairs_every_competence_with_the_one_tips_job_seed_by_seed(
    tmp_path: Path,
) -> None:
    built = sweep.build(_study(tmp_path, AUC))
    rows = {(r["competence"], r["measure"]): r for r in built["comparisons"]}
    zero, one = rows[0.0, "auc_20"], rows[1.0, "auc_20"]
    assert zero["difference"] == pytest.approx(0.3) and zero["n"] == 3
    assert zero["tips_mean"] == pytest.approx(0.7) and zero["dcoach_mean"] == pytest.approx(0.4)
    assert zero["verdict"] == "yes"  # +0.3 on every seed: the interval is a point above 0
    assert one["difference"] == pytest.approx(-0.2)
    assert one["low"] < -0.2 < one["high"] < 0 and one["verdict"] == "no"
    assert zero["crossover"] == one["crossover"] == "0.6"
    assert rows[0.0, "final_normalised_return"]["difference"] == pytest.approx(0.15)


def test_the_csv_has_the_issue_s_columns_and_the_figure_is_drawn(tmp_path: Path) -> None:
    out = _study(tmp_path, AUC)
    sweep.build(out)
    with (out / "competence.csv").open() as handle:
        reader = csv.DictReader(handle)
        rows = list(reader)
    assert reader.fieldnames == [
        "env_id", "competence", "measure", "tips_mean", "dcoach_mean", "difference", "low",
        "high", "n", "verdict", "crossover",
    ]  # fmt: skip
    assert len(rows) == 2 * 2
    assert (out / "figures" / sweep.FIGURE).stat().st_size > 0


def test_a_missing_job_is_left_out_of_its_pairs(tmp_path: Path) -> None:
    out = _study(tmp_path, AUC)
    (rp.job_folder(out, CompetenceJob(CARTPOLE, "tips", 2)) / rp.RESULT).unlink()  # type: ignore[arg-type]
    built = sweep.build(out)
    assert [r["status"] for r in built["rows"]].count("missing") == 1
    assert {r["n"] for r in built["comparisons"]} == {2}


def _metrics(folder: Path, signals: list[int], curve: list[float]) -> None:
    """A run's metrics.csv with these feedback steps and policy-alone returns."""
    run = folder / "run"
    run.mkdir()
    columns = "episode,return,normalised_return,steps,feedback_steps,feedback_rate,fdm_loss," \
        "policy_loss,demonstrations,skipped_nonfinite,seconds,eval_return_mean," \
        "eval_return_std,eval_normalised_return"  # fmt: skip
    lines = [columns] + [
        f"{i},1,0.1,100,{n},{n / 100},0,0,{n},0,1,1,0,{value}"
        for i, (n, value) in enumerate(zip(signals, curve, strict=True))
    ]
    (run / "metrics.csv").write_text("\n".join(lines) + "\n")


def test_effort_counts_signals_per_run_and_up_to_the_threshold(tmp_path: Path) -> None:
    out = _study(tmp_path, AUC)
    tips = [CompetenceJob(CARTPOLE, "tips", seed) for seed in range(3)]
    _metrics(rp.job_folder(out, tips[0]), [10, 20, 30], [0.5, 0.8, 1.0])  # type: ignore[arg-type]
    _metrics(rp.job_folder(out, tips[1]), [5, 5, 5], [0.1, 0.2, 0.3])  # type: ignore[arg-type]
    built = sweep.build(out)  # seed 2 has no metrics: left out of the effort
    row = next(r for r in built["effort"] if r["method"] == "tips")
    assert (row["n"], row["signals"], row["reached"]) == (2, 37.5, 1)
    assert (row["episodes_to_threshold"], row["signals_to_threshold"]) == (2, 30)
    with (out / "effort.csv").open() as handle:
        assert next(csv.reader(handle)) == sweep.EFFORT_COLUMNS
    page = results_section(built, out, "cmd", "f.png")
    assert "| CartPole-v1 | TIPS | — | 38 | 1 / 2 | 2.0 | 30 |" in page


def _taught_at_045(job: dict, folder: str) -> dict:
    """A worker that teaches nothing: every job ends at an AUC20 of 0.45."""
    result = _result(CompetenceJob.from_dict(job), 0.45)
    Path(folder).mkdir(parents=True, exist_ok=True)
    (Path(folder) / rp.RESULT).write_text(json.dumps(result))
    return result


def test_a_finished_job_is_not_run_again_and_the_study_grows(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = _study(tmp_path, AUC)
    monkeypatch.setattr(sweep, "_worker", _taught_at_045)
    sweep.run(sweep.plan(tasks=[CARTPOLE], competences=[0.5], seeds=3), out, progress=False)
    built = sweep.build(out)
    assert len(built["rows"]) == 3 * 4  # the competences 0 and 1 of the folder are kept
    ran = sorted((r["method"], r["competence"]) for r in built["rows"] if r["auc_20"] == 0.45)
    assert ran == [("dcoach", 0.5)] * 3  # TIPS seeds 0-2 were done (their AUC20 0.6, 0.7, 0.8)
    half = next(r for r in built["comparisons"] if r["competence"] == 0.5)
    assert half["difference"] == pytest.approx(0.25) and half["n"] == 3


def test_the_report_runs_nothing_and_refuses_running_options(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    out = _study(tmp_path, AUC)

    def refuse(*args: object, **kwargs: object) -> None:
        raise AssertionError("--report ran a job")

    monkeypatch.setattr(sweep, "run", refuse)
    data = tmp_path / "data"
    assert main(["reproduce", "--suite", "competence", "--report", str(out), "--data",
                 str(data)]) == 0  # fmt: skip
    assert "crosses 0 at c=0.6" in capsys.readouterr().out
    assert (data / "competence.csv").read_text() == (out / "competence.csv").read_text()
    assert (data / sweep.FIGURE).exists() and (data / "competence" / rp.PLAN).exists()
    for extra in (["--seeds", "3"], ["--competences", "0.5"], ["--quick"]):
        assert main(["reproduce", "--suite", "competence", "--report", str(out), *extra]) == 2
        assert extra[0] in capsys.readouterr().err


@pytest.mark.parametrize(
    ("argv", "message"),
    [(["--competences", "1.5"], "got 1.5"), (["--competences", "high"], "must be numbers"),
     (["--envs", "Pendulum-v1"], "unknown task"), (["--seeds", "0"], "seeds"),
     (["--methods", "bc"], "--methods"),
     (["--page", "x.md"], "--page with --suite competence needs --data")],
)  # fmt: skip
def test_the_command_refuses_bad_input_before_running(
    argv: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "never"
    assert main(["reproduce", "--suite", "competence", "--out", str(out), *argv]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_the_other_suites_refuse_the_sweep_s_options(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["reproduce", "--suite", "reaction", "--competences", "0.5"]) == 2
    assert "--competences is for --suite competence" in capsys.readouterr().err
    assert main(["reproduce", "--data", "somewhere"]) == 2


def test_a_job_s_projected_cost_scales_with_its_episodes() -> None:
    jobs = sweep.plan(seeds=1)
    assert {(j.env_id, j.method) for j in jobs} <= set(sweep.COST)
    full = CompetenceJob("LunarLanderContinuous-v3", "dcoach", 0, 0.5)
    quick = CompetenceJob("LunarLanderContinuous-v3", "dcoach", 0, 0.5, episodes=2)
    assert quick.cost() == pytest.approx(full.cost() / 10)


def test_a_quick_sweep_on_cartpole_runs_through_the_command(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out, data = tmp_path / "sweep", tmp_path / "data"
    argv = ["reproduce", "--suite", "competence", "--quick", "--envs", CARTPOLE, "--seeds", "1",
            "--competences", "0,1", "--out", str(out), "--quiet"]  # fmt: skip
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert "3 jobs, projected" in printed
    results = sorted(p.parent.name for p in out.glob("jobs/*/*/result.json"))
    assert results == ["dcoach-c0-seed0", "dcoach-c1-seed0", "tips-intention-seed0"]
    rows = list(csv.DictReader((out / "competence.csv").open()))
    assert {(r["competence"], r["measure"]) for r in rows} == {
        (c, m) for c in ("0.0", "1.0") for m in sweep.MEASURES
    }
    assert {r["n"] for r in rows} == {"1"} and {r["verdict"] for r in rows} == {"n/a"}
    tips = out / "jobs" / "CartPole-v1" / "tips-intention-seed0" / rp.RESULT
    stamp = tips.stat().st_mtime_ns
    assert main([*argv, "--data", str(data)]) == 0  # resumed: nothing runs again
    assert tips.stat().st_mtime_ns == stamp
    assert (data / "competence.csv").exists()


_PAGE = f"# The sweep\n\nProse kept as written.\n\n{BEGIN}\nold numbers\n{END}\n\nMore prose.\n"


def test_the_page_s_results_section_is_rebuilt_from_the_data_and_its_prose_kept(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out, data, page = _study(tmp_path, AUC), tmp_path / "data", tmp_path / "competence.md"
    page.write_text(_PAGE)
    argv = ["reproduce", "--suite", "competence", "--report", str(out), "--data", str(data),
            "--page", str(page)]  # fmt: skip
    assert main(argv) == 0
    text = page.read_text()
    assert text.startswith("# The sweep\n\nProse kept as written.\n") and "More prose." in text
    assert "old numbers" not in text
    assert "| CartPole-v1 | 0 | 0.700 | 0.400 | +0.300 [+0.300, +0.300] | 3 | yes |" in text
    assert "CartPole-v1 AUC20 at c = 0.6" in text  # the crossover, in words
    assert "](data/competence.png)" in text and (data / sweep.FIGURE).exists()
    command = f"--report {data / 'competence'} --data {data} --page {page}"
    assert command in text  # the command that rebuilds it from the data
    again = main(["reproduce", "--suite", "competence", *command.split()])
    assert again == 0 and page.read_text() == text  # rebuilt from its data: the same page


@pytest.mark.parametrize(
    ("page", "extra", "message"),
    [(_PAGE, [], "needs --data"), ("# no markers\n", ["--data", "d"], "must exist and hold"),
     (_PAGE + BEGIN + "\n", ["--data", "d"], "once each")],
)  # fmt: skip
def test_a_page_without_its_markers_or_data_is_refused_before_anything_runs(
    page: str, extra: list[str], message: str, tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:  # fmt: skip
    path, out = tmp_path / "page.md", tmp_path / "never"
    path.write_text(page)
    argv = ["reproduce", "--suite", "competence", "--out", str(out), "--page", str(path)]
    assert main([*argv, *extra]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists() and path.read_text() == page
