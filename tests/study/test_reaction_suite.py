"""``tips-gym reproduce --suite reaction``: its plan, its comparisons, its command."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tips_gym.cli.main import main
from tips_gym.study import reaction
from tips_gym.study import reproduce as rp
from tips_gym.study.reaction import ReactionJob


def test_the_plan_has_a_credit_and_a_no_credit_arm_per_reaction_time() -> None:
    jobs = reaction.plan(tasks=["CartPole-v1"], methods=["tips"], reaction_times=[0, 0.3],
                         paces=["people", "control"], seeds=2)  # fmt: skip
    names = sorted(job.name for job in jobs)
    assert len(jobs) == 2 * (1 + 2 * 2)  # per seed: zero delay once, then 2 paces x 2 arms
    assert "CartPole-v1/tips-people-rt300-none-seed1" in names
    assert "CartPole-v1/tips-control-rt300-credit-seed0" in names
    assert sum("rt0-" in name for name in names) == 2


def test_a_job_s_teacher_answers_late_at_its_pace() -> None:
    job = ReactionJob("CartPole-v1", "dcoach", 0, 0.3, "control")
    noise = job.noise()
    assert (noise.reaction_time, noise.reaction_spread) == (0.3, 0.075)
    assert noise.step_seconds == pytest.approx(0.02)
    assert noise.feedback_probability == 0.5 and noise.one_key
    assert ReactionJob.from_dict(job.to_dict()) == job


@pytest.mark.parametrize(
    ("fields", "match"),
    [({"env_id": "Pendulum-v1"}, "task"), ({"pace": "slow"}, "pace"),
     ({"reaction_time": 3.0}, "reaction_time"), ({"method": "bc"}, "method")],
)  # fmt: skip
def test_a_job_refuses_what_the_suite_does_not_measure(fields: dict, match: str) -> None:
    base = {"env_id": "CartPole-v1", "method": "tips", "seed": 0, "reaction_time": 0.3,
            "pace": "people"}  # fmt: skip
    with pytest.raises(ValueError, match=match):
        ReactionJob(**{**base, **fields})


def _study(tmp_path: Path, aucs: dict[str, list[float]], pace: str = "control") -> Path:
    """A study folder whose jobs finished with the given AUC20 per arm and seed."""
    jobs = reaction.plan(tasks=["CartPole-v1"], methods=["tips"], reaction_times=[0, 0.3],
                         paces=[pace], seeds=3)  # fmt: skip
    out = tmp_path / "study"
    out.mkdir()
    (out / rp.PLAN).write_text(json.dumps({"jobs": [j.to_dict() for j in jobs]}))
    for job in jobs:
        arm = "zero" if not job.reaction_time else ("credit" if job.credit else "none")
        folder = rp.job_folder(out, job)  # type: ignore[arg-type]
        folder.mkdir(parents=True)
        auc = aucs[arm][job.seed]
        (folder / rp.RESULT).write_text(json.dumps({
            "name": job.name, "job": job.to_dict(), "status": "ok", "auc_20": auc,
            "final_normalised_return": auc, "feedback_rate": 0.1, "wall_seconds": 1.0,
        }))  # fmt: skip
    return out


def test_the_comparisons_pair_the_arms_seed_by_seed(tmp_path: Path) -> None:
    out = _study(tmp_path, {"zero": [0.8, 0.9, 1.0], "credit": [0.7, 0.9, 0.8],
                            "none": [0.1, 0.2, 0.3]})  # fmt: skip
    built = reaction.build(out)
    rows = {(r["comparison"], r["measure"]): r for r in built["comparisons"]}
    credit = rows["credit", "auc_20"]
    assert credit["difference"] == pytest.approx(0.6) and credit["n"] == 3
    assert credit["low"] > 0  # the same +0.6 on every seed
    kept = rows["kept", "auc_20"]
    assert kept["kept"] == pytest.approx(0.8 / 0.9)
    assert kept["difference"] == pytest.approx(-0.1)
    assert (out / "figures" / reaction.FIGURE).stat().st_size > 0
    assert (out / "comparisons.csv").read_text().count("\n") == 1 + 4


def test_zero_delay_is_compared_with_a_person_s_pace_alone(tmp_path: Path) -> None:
    out = _study(tmp_path, {"zero": [0.8, 0.9, 1.0], "credit": [0.7, 0.9, 0.8],
                            "none": [0.1, 0.2, 0.3]}, pace="people")  # fmt: skip
    kept = [r for r in reaction.build(out)["comparisons"]
            if (r["comparison"], r["measure"]) == ("kept", "auc_20")]  # fmt: skip
    assert len(kept) == 1 and kept[0]["pace"] == "people" and kept[0]["n"] == 3
    assert kept[0]["kept"] == pytest.approx(0.8 / 0.9)


def test_the_page_shows_every_arm_s_mean_by_reaction_time(tmp_path: Path) -> None:
    out = _study(tmp_path, {"zero": [0.8, 0.9, 1.0], "credit": [0.7, 0.9, 0.8],
                            "none": [0.1, 0.2, 0.3]})  # fmt: skip
    page = reaction.write_page(out, tmp_path / "docs" / "reaction.md", command="x")
    lines = page.read_text().splitlines()
    assert "| task | method | pace | credit | 0 ms | 300 ms |" in lines
    assert "| CartPole-v1 | tips | control | yes | 0.900 | 0.800 |" in lines
    assert "| CartPole-v1 | tips | control | no | 0.900 | 0.200 |" in lines


def test_a_missing_job_is_listed_not_counted(tmp_path: Path) -> None:
    out = _study(tmp_path, {"zero": [0.8, 0.9, 1.0], "credit": [0.7, 0.9, 0.8],
                            "none": [0.1, 0.2, 0.3]})  # fmt: skip
    job = ReactionJob("CartPole-v1", "tips", 2, 0.3, "control", credit=False)
    (rp.job_folder(out, job) / rp.RESULT).unlink()  # type: ignore[arg-type]
    built = reaction.build(out)
    assert [r["status"] for r in built["rows"]].count("missing") == 1
    credit = next(r for r in built["comparisons"] if r["comparison"] == "credit")
    assert credit["n"] == 2


def test_the_report_runs_nothing_and_refuses_running_options(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = _study(tmp_path, {"zero": [0.8, 0.9, 1.0], "credit": [0.7, 0.9, 0.8],
                            "none": [0.1, 0.2, 0.3]})  # fmt: skip
    page = tmp_path / "docs" / "reaction.md"
    assert main(["reproduce", "--suite", "reaction", "--report", str(out),
                 "--page", str(page)]) == 0  # fmt: skip
    assert "| credit |" in page.read_text()
    assert (page.parent / "images" / "reaction" / reaction.FIGURE).exists()
    data = page.parent / "data" / "reaction"
    assert f"--report {data}" in page.read_text()  # the page is rebuilt from its own data
    again = tmp_path / "again.md"
    reaction.write_page(data, again, command=page.read_text().split("`")[1])
    assert again.read_text() == page.read_text()
    assert not list(data.glob("jobs/*/*/run/checkpoint.pt"))
    assert main(["reproduce", "--suite", "reaction", "--report", str(out), "--seeds", "3"]) == 2
    assert "--seeds" in capsys.readouterr().err
    assert main(["reproduce", "--reaction-times", "0.3", "--report", str(out)]) == 2


def _taught_at_half(job: dict, folder: str) -> dict:
    """A worker that teaches nothing: every job it runs ends at an AUC20 of 0.5."""
    result = {"name": ReactionJob.from_dict(job).name, "job": job, "status": "ok",
              "auc_20": 0.5, "final_normalised_return": 0.5, "feedback_rate": 0.1,
              "wall_seconds": 1.0}  # fmt: skip
    Path(folder).mkdir(parents=True, exist_ok=True)
    (Path(folder) / rp.RESULT).write_text(json.dumps(result))
    return result


def test_the_study_grows_by_another_grid_and_keeps_what_it_holds(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = _study(tmp_path, {"zero": [0.8, 0.9, 1.0], "credit": [0.7, 0.9, 0.8],
                            "none": [0.1, 0.2, 0.3]})  # fmt: skip
    monkeypatch.setattr(reaction, "_worker", _taught_at_half)
    more = reaction.plan(tasks=["CartPole-v1"], methods=["tips"], reaction_times=[0, 0.3],
                         paces=["people"], seeds=4)  # fmt: skip
    reaction.run(more, out, progress=False)
    planned = json.loads((out / rp.PLAN).read_text())["jobs"]
    assert len(planned) == 3 * 3 + 1 + 4 * 2  # the control-rate arms are kept
    built = reaction.build(out)
    assert all(r["status"] == "ok" for r in built["rows"])
    ran = sorted(f"{r['pace']}-{r['reaction_time']}-{r['seed']}" for r in built["rows"]
                 if r["auc_20"] == 0.5)  # fmt: skip
    # Seeds 0-2 at zero delay were done; run: seed 3 at zero delay, 0-3 at a person's pace.
    assert ran == sorted(["control-0.0-3"] + [f"people-0.3-{s}" for s in range(4)] * 2)
    assert not [r for r in built["rows"] if r["pace"] == "people" and not r["reaction_time"]]
    kept = [r for r in built["comparisons"] if r["comparison"] == "kept"]
    assert {(r["pace"], r["n"]) for r in kept} == {("control", 3), ("people", 4)}
    cells = {(r["pace"], r["reaction_time"], r["credit"]): r["n"] for r in built["summary"]}
    assert cells["control", 0.3, False] == 3 and cells["people", 0.3, False] == 4
    assert cells["control", 0.0, True] == 4  # zero delay: one arm for both paces
    changed = [ReactionJob("CartPole-v1", "tips", 0, 0.3, "people", episodes=5)]
    with pytest.raises(ValueError, match="different study"):
        reaction.run(changed, out, progress=False)


def test_a_job_s_projected_cost_is_its_task_s_and_method_s_and_scales_with_episodes() -> None:
    jobs = reaction.plan(seeds=1)
    assert {(j.env_id, j.method) for j in jobs} <= set(reaction.COST)
    tips = ReactionJob("CartPole-v1", "tips", 0, 0.3, "people")
    dcoach = ReactionJob("CartPole-v1", "dcoach", 0, 0.3, "people")
    assert tips.cost() > dcoach.cost()
    half = ReactionJob("CartPole-v1", "tips", 0, 0.3, "people", episodes=10)
    assert half.cost() == pytest.approx(tips.cost() / 2)
