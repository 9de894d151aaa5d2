"""``tips-gym reproduce --suite robots``: the plan, the tables, the page, the CLI, one real job."""

from __future__ import annotations

import csv
import importlib.util
import json
from pathlib import Path
from typing import Any

import pytest

from tips_gym.cli.main import main
from tips_gym.study import reproduce as rp
from tips_gym.study import robots
from tips_gym.tasks.characters import CHARACTERS


def read_csv(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as handle:
        return list(csv.DictReader(handle))


# ----------------------------------------------------------------------------- the plan


def test_the_full_plan_is_fishing_and_every_character_with_three_seeds() -> None:
    jobs = robots.plan()
    assert len(jobs) == 3 * (1 + len(CHARACTERS))
    assert len({j.name for j in jobs}) == len(jobs)
    fishing = [j for j in jobs if j.task == "fishing"]
    assert [j.seed for j in fishing] == [0, 1, 2]
    assert fishing[0].checkpoints() == [10, 20, 30, 40, 50, 60]
    assert fishing[0].eval_episodes == 20
    laser = [j for j in jobs if j.task == "laser"]
    assert {j.character for j in laser} == set(CHARACTERS)
    assert {tuple(j.checkpoints()) for j in laser} == {(80,)}
    assert robots.is_full(jobs)
    # Fishing: 154 s + 60 x 5 s + 120 x 1.5 s; laser: 90 s + 80 x 3.4 s + 5 x 1.1 s.
    assert sum(j.cost() for j in jobs) == pytest.approx(3 * 634 + 24 * 367.5)


def test_the_quick_plan_is_reduced_and_says_so() -> None:
    jobs = robots.plan(quick=True)
    assert [j.name for j in jobs] == [
        "fishing/tips-seed0",
        "laser-L/tips-seed0",
        "laser-S/tips-seed0",
    ]
    assert jobs[0].checkpoints() == [10, 20]
    assert not robots.is_full(jobs)


def test_a_job_survives_json_and_checkpoints_end_at_the_last_episode() -> None:
    job = robots.RobotJob("fishing", 2, 25, 10, 3, overrides={"n_exploration_steps": 50})
    assert robots.RobotJob.from_dict(json.loads(json.dumps(job.to_dict()))) == job
    assert job.checkpoints() == [10, 20, 25]
    assert job.env_id == robots.FISHING and job.method == "tips"


@pytest.mark.parametrize(
    ("kwargs", "phrase"),
    [
        ({"task": "juggling"}, "unknown robot task 'juggling'"),
        ({"task": "laser"}, "needs a character"),
        ({"task": "laser", "character": "Q"}, "unknown character 'Q'"),
        ({"teacher": "oracle"}, "unknown teacher 'oracle'"),
        ({"episodes": 0}, "episodes must be an int >= 1"),
    ],
)
def test_bad_jobs_are_refused_by_name(kwargs: dict[str, Any], phrase: str) -> None:
    args = {"task": "fishing", "seed": 0, "episodes": 2, "eval_every": 1, "eval_episodes": 1}
    with pytest.raises(ValueError, match=phrase):
        robots.RobotJob(**{**args, **kwargs})


def test_bad_plans_are_refused() -> None:
    with pytest.raises(ValueError, match="seeds must be an int >= 1"):
        robots.plan(seeds=0)
    with pytest.raises(ValueError, match="name one twice"):
        robots.plan(characters=["L", "L"])
    with pytest.raises(ValueError, match="no jobs"):
        robots.plan(characters=[], fishing=False)
    with pytest.raises(ValueError, match="unknown robot job entries"):
        robots.RobotJob.from_dict({**robots.plan()[0].to_dict(), "colour": "red"})


# ----------------------------------------------------------------------------- the report


def fake_suite(out: Path, jobs: list[robots.RobotJob], score: Any) -> None:
    """A finished suite without running it: ``score(job, after)`` gives each checkpoint."""
    out.mkdir(parents=True)
    (out / rp.PLAN).write_text(json.dumps({"jobs": [j.to_dict() for j in jobs]}))
    for job in jobs:
        points = []
        for after in job.checkpoints():
            value = score(job, after)
            point: dict[str, Any] = {"after": after, "episodes": job.eval_episodes}
            if job.task == "fishing":
                point.update(success_mean=value, return_mean=-50.0)
            else:
                point.update(hausdorff_ratio_mean=value, hausdorff_mean=0.2 * value)
                point.update(character_height_mean=0.2, return_mean=-1.0)
            points.append(point)
        folder = rp.job_folder(out, job)  # type: ignore[arg-type]
        folder.mkdir(parents=True)
        result = {"job": job.to_dict(), "name": job.name, "status": "ok", "checkpoints": points}
        result.update(commit="abc123", wall_seconds=60.0)
        (folder / rp.RESULT).write_text(json.dumps(result))


def full_score(job: robots.RobotJob, after: int) -> float:
    if job.task == "fishing":
        return [0.0, 0.9, 0.5][job.seed] if after < 60 else [1.0, 0.85, 0.4][job.seed]
    return {"L": 0.05, "S": 0.085}.get(job.character or "", 0.2) + 0.01 * job.seed


def test_tables_intervals_and_verdicts_of_a_finished_suite(tmp_path: Path) -> None:
    out = tmp_path / "suite"
    fake_suite(out, robots.plan(), full_score)
    built = robots.build(out)
    rows = read_csv(out / "fishing-summary.csv")
    assert [int(r["after"]) for r in rows] == [10, 20, 30, 40, 50, 60]
    last = rows[-1]
    assert float(last["success_mean"]) == pytest.approx((1.0 + 0.85 + 0.4) / 3)
    assert float(last["success_low"]) < float(last["success_mean"]) < float(last["success_high"])
    assert last["seeds_at_80_percent"] == "2"
    assert robots.fishing_verdict(built) == (2, 3)  # seeds 0 and 1 reach 80 %
    laser = {r["character"]: r for r in read_csv(out / "laser-summary.csv")}
    assert set(laser) == set(CHARACTERS)
    assert laser["L"]["meets_10_percent"] == "True" and laser["S"]["seeds_within_10_percent"] == "2"
    assert laser["Z"]["meets_10_percent"] == "False"
    assert float(laser["L"]["ratio_mean"]) == pytest.approx(0.06)
    assert len(read_csv(out / "laser.csv")) == 24
    assert all((out / "figures" / name).stat().st_size > 1000 for name in robots.FIGURES)

    page = robots.write_page(out, tmp_path / "docs" / "robots.md", command="tips-gym reproduce")
    text = page.read_text()
    assert "A reduced run" not in text
    assert "**2 of 3 seed(s)** reach ≥ 80 % success" in text and "**met**" in text
    assert "within 10 % (mean over seeds): `L`, `S`" in text
    assert "`abc123`" in text
    for name in robots.DATA:
        assert (tmp_path / "docs" / "data" / "robots" / name).read_bytes() == (
            out / name
        ).read_bytes()
    assert (tmp_path / "docs" / "images" / "robots" / robots.FIGURES[0]).is_file()


def test_a_reduced_suite_is_marked_and_decides_nothing(tmp_path: Path) -> None:
    out = tmp_path / "suite"
    fake_suite(
        out, robots.plan(quick=True), lambda job, after: 1.0 if job.task == "fishing" else 0.3
    )
    text = robots.write_page(out, tmp_path / "robots.md").read_text()
    assert '!!! warning "A reduced run"' in text and "3.0 CPU hours" in text
    assert "not decided (the target needs 3 seeds)" in text
    assert "not within 10 %: `L`, `S`" in text


def test_a_job_without_a_result_is_reported_missing(tmp_path: Path) -> None:
    out = tmp_path / "suite"
    jobs = robots.plan(quick=True)
    fake_suite(out, jobs, lambda job, after: 0.5)
    (rp.job_folder(out, jobs[1]) / rp.RESULT).unlink()  # type: ignore[arg-type]
    built = robots.build(out)
    assert built["results"][jobs[1].name]["status"] == "missing"
    laser = {r["character"]: r for r in built["laser_summary"]}
    assert laser["L"]["seeds"] == 0 and laser["S"]["seeds"] == 1


def test_the_report_refuses_a_folder_of_the_paper_study(tmp_path: Path) -> None:
    (tmp_path / rp.PLAN).write_text(
        json.dumps({"jobs": [rp.Job("tips", "CartPole-v1", 0).to_dict()]})
    )
    with pytest.raises(ValueError, match="holds no robot suite"):
        robots.build(tmp_path)


# ----------------------------------------------------------------------------- the CLI


@pytest.mark.parametrize(
    ("argv", "phrase"),
    [
        (
            ["--suite", "robots", "--envs", "CartPole-v1"],
            "--suite robots runs its own tasks; drop --envs",
        ),
        (
            ["--suite", "robots", "--report", "x", "--seeds", "2"],
            "--report DIR runs nothing; drop --seeds",
        ),
        (["--suite", "robots", "--quick", "--characters", "L"], "--quick chooses the seeds"),
        (["--suite", "robots", "--characters", "Q"], "unknown character 'Q'"),
        (["--characters", "L"], "--characters is for --suite robots"),
    ],
)
def test_bad_robot_suite_options_are_one_line_and_exit_2(
    argv: list[str], phrase: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:  # fmt: skip
    monkeypatch.chdir(tmp_path)
    assert main(["reproduce", *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("tips-gym: error: ") and phrase in err[0], err
    assert not (tmp_path / "runs").exists()


def test_an_unknown_suite_names_the_accepted_ones(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit:
        main(["reproduce", "--suite", "cooking"])
    assert exit.value.code == 2
    err = capsys.readouterr().err
    assert "invalid choice: 'cooking'" in err and "'paper', 'robots'" in err


def test_the_cli_rebuilds_the_page_of_a_finished_suite(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "suite"
    fake_suite(out, robots.plan(), full_score)
    page = tmp_path / "robots.md"
    assert main(["reproduce", "--suite", "robots", "--report", str(out), "--page", str(page)]) == 0
    printed = capsys.readouterr().out
    assert "2 of 3 seed(s) reach >= 80 % success" in printed
    assert "L:   6.0 %" in printed and "meets 10 %" in printed
    assert f"--suite robots --report {out} --page {page}" in page.read_text()


# ----------------------------------------------------------------------------- a real job

needs_robosuite = pytest.mark.skipif(
    importlib.util.find_spec("robosuite") is None, reason="robosuite is not installed"
)


@needs_robosuite
@pytest.mark.simulator
def test_one_short_laser_job_runs_on_the_pool_and_resumes(tmp_path: Path) -> None:
    job = robots.RobotJob(
        "laser", 0, 2, 1, 1, character="L", overrides={"n_exploration_steps": 100}
    )
    out = tmp_path / "suite"
    first = robots.run([job], out, progress=False)
    assert first[0]["status"] == "ok", first[0].get("traceback")
    folder = rp.job_folder(out, job)  # type: ignore[arg-type]
    assert [p["after"] for p in first[0]["checkpoints"]] == [1, 2]
    episodes = read_csv(folder / "episodes.csv")
    assert [int(r["episode"]) for r in episodes] == [0, 1]
    assert all(0.0 < float(r["hausdorff_ratio"]) for r in episodes)
    evaluations = read_csv(folder / "evaluations.csv")
    assert [int(r["after"]) for r in evaluations] == [1, 2]
    ratio = first[0]["checkpoints"][-1]["hausdorff_ratio_mean"]
    assert ratio == pytest.approx(float(evaluations[-1]["hausdorff_ratio"]))
    # The same call again skips the finished job: its result is not rewritten.
    stamp = (folder / rp.RESULT).stat().st_mtime_ns
    again = robots.run([job], out, progress=False)
    assert again[0]["wall_seconds"] == first[0]["wall_seconds"]
    assert (folder / rp.RESULT).stat().st_mtime_ns == stamp
    assert robots.build(out)["laser_summary"][0]["ratio_mean"] == pytest.approx(ratio)


def test_the_laser_summary_scores_the_policy_after_the_last_episode(tmp_path: Path) -> None:
    out = tmp_path / "suite"
    job = robots.RobotJob("laser", 0, 80, 40, 5, character="Z")
    fake_suite(out, [job], lambda job, after: 0.3 if after < 80 else 0.07)
    built = robots.build(out)
    assert [r["hausdorff_ratio"] for r in built["laser"]] == [0.3, 0.07]  # both in laser.csv
    (row,) = built["laser_summary"]
    assert row["after"] == 80 and row["ratio_mean"] == 0.07 and row["meets_10_percent"]


def test_jobs_start_seed_by_seed_the_longest_of_a_seed_first(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    order: list[str] = []

    class Stop(Exception):
        pass

    def capture(pending: list[Any], *_: Any, **__: Any) -> None:
        order.extend(job.name for job in pending)
        raise Stop

    jobs = robots.plan(seeds=2, characters=["L", "S"])
    monkeypatch.setattr(rp, "_run_processes", capture)
    with pytest.raises(Stop):
        rp.reproduce(list(reversed(jobs)), tmp_path / "suite", progress=False)
    # Fishing's projected cost (robots.COST) is above a character's
    assert order[0] == "fishing/tips-seed0" and order[3] == "fishing/tips-seed1"
    assert [name[-1] for name in order] == ["0", "0", "0", "1", "1", "1"]


def test_the_pages_intervals_are_cut_at_the_measures_bounds() -> None:
    assert robots._range(-0.768, 2.101, 0, most=1.0) == "0 % – 100 %"
    assert robots._range(-0.068, 0.221, 1) == "0.0 % – 22.1 %"
    assert robots._range(None, 0.2, 1) == "—"
