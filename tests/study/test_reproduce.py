"""``tips-gym reproduce``: plans, job folders, backends, resuming, tables, figures, page."""

from __future__ import annotations

import csv
import importlib.util
import json
import os
import sys
import warnings
from pathlib import Path
from typing import Any

import pytest

from tips_gym import cli, runs
from tips_gym.study import competence, provenance, report
from tips_gym.study import page as results_page
from tips_gym.study import reproduce as rp

pytestmark = pytest.mark.simulator

QUICK_ENVS = ["CartPole-v1", "TIPS/ReacherFixedTarget-v0"]


def available_methods() -> list[str]:
    """tips and dcoach, and the other methods once their runners exist."""
    methods = ["tips", "dcoach"]
    if {"teleop-action", "teleop-state"} <= set(runs.METHODS):
        methods += ["teleop-action", "teleop-state"]
        if importlib.util.find_spec("tips_gym.data.demonstrations") is not None:
            methods += [m for m in ("bc", "gail") if _has(f"tips_gym.baselines.{m}")]
    return methods


def _has(module: str) -> bool:
    try:
        return importlib.util.find_spec(module) is not None
    except ModuleNotFoundError:
        return False


def read_csv(path: Path) -> tuple[list[str], list[dict[str, str]]]:
    with path.open(newline="") as handle:
        reader = csv.DictReader(handle)
        rows = list(reader)
        return list(reader.fieldnames or []), rows


def result(out: Path, job: rp.Job) -> dict[str, Any]:
    return dict(json.loads((rp.job_folder(out, job) / "result.json").read_text()))


# ------------------------------------------------------------------- the quick study (CLI)


@pytest.fixture(scope="module")
def quick_study(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """``tips-gym reproduce --quick`` on two tasks with the process backend, and a page."""
    root = tmp_path_factory.mktemp("study")
    out, page = root / "study", root / "docs" / "results.md"
    methods = available_methods()
    argv = [
        "reproduce", "--quick", "--envs", ",".join(QUICK_ENVS), "--methods", *methods,
        "--teacher-models", "oracle,fair", "--workers", "2", "--out", str(out),
        "--page", str(page), "--quiet",
    ]  # fmt: skip
    code = cli.main(argv)
    return {"out": out, "page": page, "methods": methods, "code": code, "argv": argv}


def test_quick_study_writes_every_job_and_the_tidy_tables(quick_study: dict[str, Any]) -> None:
    out, methods = quick_study["out"], quick_study["methods"]
    assert quick_study["code"] == 0
    jobs = rp.load_plan(out)
    fair = [m for m in methods if m in rp.FAIR_METHODS]
    assert [(j.teacher_model, j.env_id, j.method, j.seed) for j in jobs] == [
        ("oracle", e, m, 0) for e in QUICK_ENVS for m in methods
    ] + [("fair", e, m, 0) for e in QUICK_ENVS for m in fair]
    for job in jobs:
        assert job.episodes == 2 and job.final_eval_episodes == 2
        folder = rp.job_folder(out, job)
        assert json.loads((folder / "job.json").read_text()) == job.to_dict()
        res = result(out, job)
        if job.method in rp.IMITATION:
            assert res["status"] in ("ok", "no-demonstrations"), res["error"]
        else:
            assert res["status"] == "ok", res["error"]
        assert res["wall_seconds"] > 0
        if res["status"] == "ok":
            assert isinstance(res["final_normalised_return"], float)
        if job.method in rp.LEARNERS:
            assert job.eval_episodes == 1
            assert isinstance(res["auc_20"], float)
            assert (folder / "run" / "metrics.csv").is_file()

    columns, episodes = read_csv(out / "episodes.csv")
    assert columns == report.EPISODE_COLUMNS
    with_episodes = [m for m in methods if m not in rp.IMITATION]
    assert len(episodes) == len(QUICK_ENVS) * (len(with_episodes) + len(fair)) * 2
    assert {r["episode"] for r in episodes} == {"0", "1"}
    for row in episodes:
        if row["method"] in rp.LEARNERS:
            assert row["eval_normalised_return"] != ""
        # a press starts a signal, so there are no more presses than signal-steps x coords
        assert 0 <= int(row["key_presses"]) <= 4 * int(row["feedback_steps"])

    columns, summary = read_csv(out / "summary.csv")
    assert columns == report.SUMMARY_COLUMNS
    assert len(summary) == len(jobs)
    for row, job in zip(summary, jobs, strict=True):
        assert (row["method"], row["env_id"], row["seed"]) == (job.method, job.env_id, "0")
        assert row["teacher_model"] == job.teacher_model
        res = result(out, job)
        assert row["status"] == res["status"]
        if res["status"] == "ok":
            assert float(row["final_normalised_return"]) == pytest.approx(
                res["final_normalised_return"], rel=1e-5
            )
    tips = [r for r in summary if r["method"] == "tips"]
    assert all(float(r["auc_20"]) == float(r["auc_20"]) for r in tips)

    columns, claims = read_csv(out / "claims.csv")
    assert columns == report.CLAIM_COLUMNS
    assert [(c["teacher_model"], c["env_id"]) for c in claims if c["claim"] == "(i)"] == [
        (m, e) for m in ("oracle", "fair") for e in QUICK_ENVS
    ]
    assert all(c["holds"] in report.VERDICTS for c in claims)

    columns, paired = read_csv(out / "paired.csv")
    assert columns == report.PAIRED_COLUMNS
    assert [(r["teacher_model"], r["env_id"], r["measure"]) for r in paired] == [
        (m, e, k) for m in ("oracle", "fair") for e in QUICK_ENVS for k in ("auc_20", "final")
    ]
    for row in paired:  # one seed: a difference, no interval
        assert float(row["difference"]) == pytest.approx(
            float(row["tips_mean"]) - float(row["dcoach_mean"]), abs=2e-5
        )
        assert row["n"] == "1" and row["low"] == ""
    columns, effort = read_csv(out / "effort.csv")
    assert columns == report.EFFORT_COLUMNS
    assert {(r["teacher_model"], r["method"]) for r in effort} >= {
        ("fair", "tips"),
        ("oracle", "dcoach"),
    }

    for model in ("oracle", "fair"):
        for name in report.figure_names(model):
            assert (out / "figures" / name).stat().st_size > 1000
    study = json.loads((out / "study.json").read_text())
    session = study["sessions"][-1]
    assert session["backend"] == "process" and session["workers"] == 2
    assert session["command"].startswith("tips-gym reproduce --quick")
    assert session["source_digest"] == provenance.source_digest()
    assert "commit" in session and "dirty" in session
    assert provenance.same_fingerprint(study["fingerprint"], provenance.fingerprint())
    assert study["machine"]["cores"] >= 1


def test_quick_study_generates_the_results_page(quick_study: dict[str, Any]) -> None:
    out, page = quick_study["out"], quick_study["page"]
    text = page.read_text()
    assert "generated" in text.lower()
    assert f"tips-gym reproduce --report {out} --page {page}" in text
    assert "tips-gym reproduce --quick" in text  # the command that ran the study
    assert "cores" in text and "wall time" in text
    assert "| task | claim |" in text
    assert "## Oracle teachers" in text and "## Fair teachers" in text
    assert "### TIPS minus D-COACH, seed by seed" in text and "### Teacher effort" in text
    assert f"source digest `{provenance.source_digest()[:16]}`" in text
    for model in ("oracle", "fair"):
        for name in report.figure_names(model):
            assert f"images/results/{name}" in text
            assert (page.parent / "images" / "results" / name).is_file()
    data = page.parent / "data" / "results"
    for name in (*report.TABLES, "plan.json", "study.json", "page.json"):
        assert (data / name).is_file(), name
    # the page is a function of its data folder alone
    assert results_page.render(data) == text
    edited = text.replace("| Reacher |", "| Reacher (edited) |", 1)
    assert edited != text and results_page.render(data) != edited


def test_rerunning_the_study_skips_finished_jobs(
    quick_study: dict[str, Any], capsys: pytest.CaptureFixture[str]
) -> None:
    out = quick_study["out"]
    jobs = rp.load_plan(out)
    stamps = {j.name: (rp.job_folder(out, j) / "result.json").stat().st_mtime_ns for j in jobs}
    argv = [a for a in quick_study["argv"] if a != "--quiet"]
    assert cli.main(argv[: argv.index("--page")]) == 0
    captured = capsys.readouterr()
    ok = sum(result(out, j)["status"] == "ok" for j in jobs)
    assert f"{ok} of {len(jobs)} jobs already finished" in captured.err + captured.out
    for job in jobs:
        if result(out, job)["status"] == "ok":
            assert (rp.job_folder(out, job) / "result.json").stat().st_mtime_ns == stamps[job.name]
    assert "final normalised return" in captured.out and "the paper's claims" in captured.out
    assert len(json.loads((out / "study.json").read_text())["sessions"]) == 2
    # the report alone, from the folder
    assert cli.main(["reproduce", "--report", str(out)]) == 0


# ------------------------------------------------------------------- backends, failures


def tiny_job(method: str = "dcoach", **kwargs: Any) -> rp.Job:
    settings: dict[str, Any] = {"episodes": 2, "eval_episodes": 1, "final_eval_episodes": 2}
    return rp.Job(method, "TIPS/ReacherFixedTarget-v0", 0, **{**settings, **kwargs})


def inline_runner(ran: list[str]) -> Any:
    """A stand-in for the process pool: runs the pending jobs here, noting their names."""

    def run(
        pending: list[rp.Job], out: Path, workers: int, finished: Any, *_: Any, **__: Any
    ) -> None:
        for job in pending:
            ran.append(job.name)
            finished(rp.run_job(job, rp.job_folder(out, job)))

    return run


def numbers(res: dict[str, Any]) -> dict[str, Any]:
    keys = ("status", "final_return", "final_returns", "final_normalised_return", "auc_20")
    return {key: res.get(key) for key in keys}


def test_ray_backend_gives_the_process_backend_numbers(tmp_path: Path) -> None:
    ray = pytest.importorskip("ray")
    jobs = [tiny_job("dcoach")]
    by_process = rp.reproduce(jobs, tmp_path / "process", workers=1, progress=False)
    by_ray = rp.reproduce(jobs, tmp_path / "ray", workers=1, backend="ray", progress=False)
    assert not ray.is_initialized()
    assert [r["status"] for r in by_process] == ["ok"]
    assert [numbers(r) for r in by_ray] == [numbers(r) for r in by_process]
    _, process_rows = read_csv(_built(tmp_path / "process") / "summary.csv")
    _, ray_rows = read_csv(_built(tmp_path / "ray") / "summary.csv")
    drop = lambda rows: [{k: v for k, v in r.items() if k != "wall_seconds"} for r in rows]  # noqa: E731
    assert drop(ray_rows) == drop(process_rows)
    assert json.loads((tmp_path / "ray" / "study.json").read_text())["sessions"][0]["backend"] == (
        "ray"
    )


def _built(out: Path) -> Path:
    report.build(out)
    return out


def test_a_failing_job_is_recorded_and_the_others_finish(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = rp.Job("tips", "CartPole-v1", 0, episodes=1, overrides={"no_such_setting": 1})
    good = rp.Job("dcoach", "CartPole-v1", 0, episodes=1, eval_episodes=1, final_eval_episodes=1)
    out = tmp_path / "study"
    with pytest.raises(rp.JobsFailed, match="1 of 2 jobs failed") as raised:
        rp.reproduce([bad, good], out, workers=2, progress=False)
    results = raised.value.results
    assert [r["status"] for r in results] == ["failed", "ok"]
    assert [r["name"] for r in raised.value.failed] == [bad.name]
    failed = result(out, bad)
    assert failed["error"] and "Traceback" in failed["traceback"]
    assert failed["final_normalised_return"] is None
    assert result(out, good)["final_normalised_return"] is not None
    capsys.readouterr()
    assert cli.main(["reproduce", "--report", str(out)]) == 1
    captured = capsys.readouterr()
    assert "failed: tips on CartPole-v1 seed 0" in captured.out
    assert "1 job(s) failed" in captured.err
    # a rerun runs the failed job again, not the finished one
    stamp = (rp.job_folder(out, good) / "result.json").stat().st_mtime_ns
    again = rp.reproduce([bad, good], out, workers=1, progress=False, check=False)
    assert [r["status"] for r in again] == ["failed", "ok"]
    assert (rp.job_folder(out, good) / "result.json").stat().st_mtime_ns == stamp
    assert result(out, bad)["finished"] >= failed["finished"]


def test_the_last_pool_is_not_waited_for(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Its workers' interpreters shut down (about a second) while the caller reports."""
    from concurrent.futures import ProcessPoolExecutor

    waits: list[bool] = []
    shutdown = ProcessPoolExecutor.shutdown

    def spy(self: ProcessPoolExecutor, wait: bool = True, **kwargs: Any) -> None:
        waits.append(wait)
        shutdown(self, wait=wait, **kwargs)

    monkeypatch.setattr(ProcessPoolExecutor, "shutdown", spy)
    job = rp.Job("teleop-action", "CartPole-v1", 0, episodes=1, final_eval_episodes=1)
    [done] = rp.reproduce([job], tmp_path / "study", workers=1, progress=False)
    assert done["status"] == "ok" and waits == [False]


def test_jobs_that_share_a_model_learning_phase_compute_it_once(tmp_path: Path) -> None:
    """TIPS and tele-operation in state space explore and fit the same FDM: once, same numbers."""
    settings = {"episodes": 2, "final_eval_episodes": 1, "overrides": {"n_exploration_steps": 100}}
    jobs = [rp.Job(m, "CartPole-v1", 0, **settings) for m in ("teleop-state", "tips")]
    runs_of: dict[bool, list[dict[str, Any]]] = {}
    for share in (True, False):
        out = tmp_path / f"share-{share}"
        runs_of[share] = rp.reproduce(
            jobs, out, workers=1, progress=False, share_model_learning=share
        )
        for job in jobs:
            _, rows = read_csv(rp.job_folder(out, job) / "run" / "metrics.csv")
            runs_of[share].append({"metrics": [{**r, "seconds": ""} for r in rows]})
    shared, alone = runs_of[True], runs_of[False]
    assert [r["fits_loaded"] for r in alone[:2]] == [0, 0]
    # the longer job's phase first (teleop-state's projected cost is below tips's)
    assert shared[1]["fits_loaded"] == 0 and shared[0]["fits_loaded"] >= 1
    for a, b in zip(shared[:2], alone[:2], strict=True):
        assert a["status"] == "ok" and numbers(a) == numbers(b)
        assert (a["feedback_signals"], a["key_presses"]) == (
            b["feedback_signals"],
            b["key_presses"],
        )
    assert [r["metrics"] for r in shared[2:]] == [r["metrics"] for r in alone[2:]]


def test_a_worker_whose_shared_fits_folder_fails_runs_without_it(tmp_path: Path) -> None:
    """A folder that cannot be opened warns; one already removed (the study over) does not
    warn and is not made again."""
    from tips_gym.core import fit_memo

    blocker = tmp_path / "a file"
    blocker.write_text("not a folder")
    with pytest.warns(UserWarning, match="shared FDM fits are off in this worker"):
        rp._start_worker(str(blocker / "fits"))
    assert fit_memo.current_memo() is None
    with warnings.catch_warnings():  # a worker that starts after the study ended: silent
        warnings.simplefilter("error")
        rp._start_worker(str(tmp_path / "gone"))
    assert fit_memo.current_memo() is None and not (tmp_path / "gone").exists()
    (tmp_path / "fits").mkdir()
    rp._start_worker(str(tmp_path / "fits"))
    try:
        memo = fit_memo.current_memo()
        assert memo is not None and memo.folder == tmp_path / "fits"
    finally:
        fit_memo.activate(None)


def test_the_first_job_of_a_shared_model_learning_phase_starts_first() -> None:
    cartpole, reacher = "CartPole-v1", "TIPS/ReacherFixedTarget-v0"
    tasks = [(cartpole, "tips"), (cartpole, "teleop-state"), (cartpole, "gail")]
    tasks += [(reacher, "tips"), (reacher, "teleop-state"), (reacher, "dcoach")]
    jobs = [rp.Job(m, e, s, episodes=1) for s in (1, 0) for e, m in tasks]
    names = lambda jobs: [(j.seed, j.env_id[:4], j.method) for j in jobs]  # noqa: E731
    by_cost = ["gail", "teleop-state", "tips", "tips", "teleop-state", "dcoach"]  # rp._COST
    assert names(rp._order(jobs, False)) == [
        (s, e, m)
        for s in (0, 1)
        for e, m in zip(["Cart", "TIPS", "Cart", "TIPS", "Cart", "TIPS"], by_cost, strict=True)
    ]
    # each task's costliest job with a model-learning phase leads, then the rest by cost
    assert names(rp._order(jobs, True)) == [
        (s, e, m)
        for s in (0, 1)
        for e, m in [
            ("TIPS", "teleop-state"), ("Cart", "tips"), ("Cart", "gail"), ("TIPS", "tips"),
            ("Cart", "teleop-state"), ("TIPS", "dcoach"),
        ]
    ]  # fmt: skip


def test_no_successful_demonstrations_is_a_result_not_a_failure() -> None:
    assert rp._no_demonstrations(
        ValueError("no episode of the dataset reaches a normalised return of 0.4 (...)")
    )
    assert rp._no_demonstrations(rp.NoSuccessfulDemonstrations("no successful demonstrations"))
    assert not rp._no_demonstrations(ValueError("something else"))


def test_ctrl_c_keeps_finished_jobs_and_says_how_to_continue(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    jobs = [rp.Job("dcoach", "CartPole-v1", s, episodes=1, final_eval_episodes=1) for s in (0, 1)]
    out = tmp_path / "study"

    def interrupted(
        pending: list[rp.Job], out: Path, workers: int, finished: Any, *_: Any, **__: Any
    ) -> None:
        finished(rp.run_job(pending[0], rp.job_folder(out, pending[0])))
        raise KeyboardInterrupt

    monkeypatch.setattr(rp, "_run_processes", interrupted)
    with pytest.raises(KeyboardInterrupt):
        rp.reproduce(jobs, out, progress=False)
    assert "interrupted: 1 of 2 jobs are finished" in capsys.readouterr().err
    assert json.loads((out / "study.json").read_text())["sessions"][0]["interrupted"] is True
    ran: list[str] = []
    monkeypatch.setattr(rp, "_run_processes", inline_runner(ran))
    results = rp.reproduce(jobs, out, progress=False)
    assert len(ran) == 1 and [r["status"] for r in results] == ["ok", "ok"]


# ------------------------------------------------------------------- plans and arguments


def test_plan_defaults_are_the_full_study() -> None:
    jobs = rp.plan()
    assert len(jobs) == 3 * 6 * 5
    assert {j.method for j in jobs} == set(rp.METHODS)
    for job in jobs:
        assert job.episodes == 20 and job.final_eval_episodes == 10 and not job.overrides
        assert job.eval_episodes == (
            rp.DEFAULT_EVAL_EPISODES[job.env_id] if job.method in rp.LEARNERS else 0
        )
        assert job.gail_timesteps is None
        assert rp.Job.from_dict(json.loads(json.dumps(job.to_dict()))) == job
    quick = rp.plan(seeds=5, quick=True)
    assert len(quick) == 18 and {j.seed for j in quick} == {0}
    assert next(j for j in quick if j.method == "tips").overrides == {"n_exploration_steps": 200}
    assert next(j for j in quick if j.method == "gail").gail_timesteps == rp.QUICK["gail_timesteps"]


def test_a_teacher_that_fails_the_competence_check_is_left_out_of_the_plan(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    reacher = "TIPS/ReacherFixedTarget-v0"
    monkeypatch.setattr(competence, "FAILS", frozenset({(reacher, "state", "oracle")}))
    both = rp.plan(
        envs=[reacher], methods=["tips", "dcoach"], seeds=1, teacher_models=["oracle", "fair"]
    )
    assert [(j.method, j.teacher_model) for j in both] == [
        ("dcoach", "oracle"),
        ("tips", "fair"),
        ("dcoach", "fair"),
    ]
    lines = results_page._left_out([reacher], ["tips", "dcoach"], ["oracle", "fair"])
    assert len(lines) == 1 and "`tips` on Reacher with the oracle teacher" in lines[0]
    monkeypatch.setattr(competence, "FAILS", frozenset())
    assert len(rp.plan(envs=[reacher], methods=["tips", "dcoach"], seeds=1)) == 2
    assert not results_page._left_out([reacher], ["tips"], ["oracle"])


def test_parse_list_takes_commas_and_spaces() -> None:
    assert rp.parse_list(["tips,dcoach", "bc"], rp.METHODS) == ["tips", "dcoach", "bc"]
    assert rp.parse_list(None, ("a",)) == ["a"]
    assert rp.parse_list("a, b", ()) == ["a", "b"]


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--methods", "tips,ppo"], "unknown method 'ppo'"),
        (["--envs", "Pong-v5"], "unknown env 'Pong-v5'"),
        (["--seeds", "0"], "seeds must be an int >= 1"),
        (["--workers", "0"], "workers must be an int >= 1"),
        (["--methods", "tips,tips"], "methods name one twice"),
    ],
)
def test_bad_arguments_are_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], extra: list[str], message: str
) -> None:
    out = tmp_path / "study"
    assert cli.main(["reproduce", "--out", str(out), "--quiet", *extra]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_unknown_teacher_and_backend_are_refused_by_the_parser() -> None:
    for extra in (["--teacher", "lazy"], ["--backend", "dask"]):
        with pytest.raises(SystemExit) as exc:
            cli.main(["reproduce", *extra])
        assert exc.value.code == 2
    with pytest.raises(ValueError, match="unknown teacher"):
        rp.plan(teacher="lazy")
    with pytest.raises(ValueError, match="unknown backend"):
        rp.reproduce([tiny_job()], "unused", backend="dask")


def test_a_study_grows_with_more_jobs_and_keeps_the_finished_ones(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    ran: list[str] = []
    monkeypatch.setattr(rp, "_run_processes", inline_runner(ran))
    out = tmp_path / "study"
    first = tiny_job("teleop-action")
    second = rp.Job.from_dict({**first.to_dict(), "seed": 1})
    rp.reproduce([first], out, progress=False)
    rp.reproduce([first, second], out, progress=False)
    assert ran == [first.name, second.name]
    assert "the study grows from 1 to 2 jobs" in capsys.readouterr().err
    plan = json.loads((out / "plan.json").read_text())["jobs"]
    assert plan == [first.to_dict(), second.to_dict()]
    with pytest.raises(ValueError, match="holds a different study"):
        rp.reproduce([first], out, progress=False)  # a smaller plan is another study


def test_an_out_folder_of_another_study_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "study"
    out.mkdir()
    (out / "plan.json").write_text(json.dumps({"jobs": [tiny_job().to_dict()]}))
    assert cli.main(["reproduce", "--out", str(out), "--quiet"]) == 2
    assert "holds a different study" in capsys.readouterr().err
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("mine")
    with pytest.raises(ValueError, match="not empty and holds no study"):
        rp.reproduce([tiny_job()], other, progress=False)
    assert cli.main(["reproduce", "--report", str(out), "--seeds", "2"]) == 2
    assert "--report DIR runs nothing; drop --seeds" in capsys.readouterr().err
    assert cli.main(["reproduce", "--report", str(tmp_path / "none")]) == 2
    assert "not a study folder" in capsys.readouterr().err


def test_the_command_can_compute_every_model_learning_phase_alone(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    given: list[bool] = []

    def record(*args: Any, share_model_learning: bool = True, **kwargs: Any) -> list[Any]:
        given.append(share_model_learning)
        raise KeyboardInterrupt  # stop before any job runs

    monkeypatch.setattr("tips_gym.cli.reproduce.reproduce", record)
    for flags, share in (([], True), (["--no-shared-model-learning"], False)):
        argv = ["reproduce", "--quick", "--envs", "CartPole-v1", "--methods", "tips"]
        assert cli.main([*argv, "--out", str(tmp_path / str(share)), "--quiet", *flags]) == 130
        assert given[-1] is share
    capsys.readouterr()
    study = str(tmp_path / "True")
    assert cli.main(["reproduce", "--report", study, "--no-shared-model-learning"]) == 2
    assert "runs nothing; drop --no-shared-model-learning" in capsys.readouterr().err


def test_job_validation() -> None:
    with pytest.raises(ValueError, match="unknown method"):
        rp.Job("sarsa", "CartPole-v1", 0)
    with pytest.raises(ValueError, match="seed must be"):
        rp.Job("tips", "CartPole-v1", -1)
    with pytest.raises(ValueError, match="unknown job entries"):
        rp.Job.from_dict({**tiny_job().to_dict(), "colour": "red"})


def test_the_ray_backend_without_ray_says_how_to_install_it(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)
    with pytest.raises(ImportError, match=r"tips_gym\[ray\]"):
        rp.reproduce([tiny_job()], tmp_path / "study", backend="ray", progress=False)
    assert not (tmp_path / "study").exists()
    argv = ["reproduce", "--backend", "ray", "--out", str(tmp_path / "s"), "--quiet"]
    assert cli.main(argv) == 2
    assert "pip install 'tips_gym[ray]'" in capsys.readouterr().err


# ------------------------------------------------------------------- claims


def row(method: str, env_id: str, seed: int, final: float | None, auc: float | None = None) -> dict:
    status = "ok" if final is not None else "no-demonstrations"
    return {
        "method": method, "env_id": env_id, "seed": seed, "status": status,
        "final_return": final, "final_normalised_return": final, "auc_20": auc,
        "wall_seconds": 1.0, "error": "",
    }  # fmt: skip


def test_claims_are_judged_by_their_paired_intervals() -> None:
    cart, lunar = "CartPole-v1", "LunarLanderContinuous-v3"
    tips_auc, dcoach_auc = [0.6, 0.5, 0.7, 0.55], [0.4, 0.35, 0.5, 0.4]  # TIPS ahead on each
    summary = [row("tips", cart, s, 1.0, a) for s, a in enumerate(tips_auc)]
    summary += [row("dcoach", cart, s, 1.0, a) for s, a in enumerate(dcoach_auc)]
    summary += [row("teleop-action", cart, s, v) for s, v in enumerate([1.1, 0.9, 1.0, 0.95])]
    summary += [row("bc", cart, s, None) for s in range(4)]
    summary += [row("tips", lunar, s, v, 0.1) for s, v in enumerate([0.70, 0.72, 0.69, 0.71])]
    summary += [row("dcoach", lunar, s, v, 0.3) for s, v in enumerate([0.71, 0.70, 0.70, 0.72])]
    summary += [row("teleop-action", lunar, s, 0.2) for s in range(4)]
    summary += [row("bc", lunar, s, v) for s, v in enumerate([0.9, None, None, None])]
    claims = {(c["env_id"], c["method"]): c for c in report.claims(summary)}
    first = claims[(cart, "dcoach")]
    assert first["measure"] == "auc_20" and first["holds"] == "yes" and first["n"] == 4
    assert first["difference"] == pytest.approx(0.175) and first["low"] > 0
    assert first["tips_mean"] == pytest.approx(0.5875)
    # Means 1.0 against 0.9875: above on the mean, but the interval holds 0.
    assert claims[(cart, "teleop-action")]["holds"] == "not separated"
    assert claims[(cart, "bc")]["holds"] == "n/a"  # no successful demonstrations
    lander = claims[(lunar, "dcoach")]
    assert lander["measure"] == "final" and lander["margin"] == report.EQUIVALENCE_MARGIN
    assert lander["holds"] == "yes"  # within +-0.1 of D-COACH on every seed
    assert claims[(lunar, "teleop-action")]["holds"] == "yes"
    assert claims[(lunar, "bc")]["other_n"] == 1 and claims[(lunar, "bc")]["holds"] == "n/a"
    text = report.format_claims(report.claims(summary))
    assert "AUC₂₀: TIPS > D-COACH" in text and "TIPS ≈ D-COACH (± 0.1)" in text
    assert "+0.175 [" in text and "not separated" in text
    assert report.mean_se([1.0, None, float("nan")]) == (1.0, None, 1)


@pytest.mark.parametrize(
    ("low", "high", "margin", "verdict"),
    [(0.01, 0.2, None, "yes"), (-0.2, -0.01, None, "no"), (-0.03, 0.05, None, "not separated"),
     (None, None, None, "n/a"), (float("nan"), float("nan"), None, "n/a"),
     (-0.05, 0.08, 0.1, "yes"), (-0.3, -0.15, 0.1, "no"), (0.12, 0.3, 0.1, "no"),
     (-0.15, 0.02, 0.1, "not shown")],
)  # fmt: skip
def test_one_rule_judges_every_claim(
    low: float | None, high: float | None, margin: float | None, verdict: str
) -> None:
    assert report.judge(low, high, margin) == verdict


def test_interrupted_jobs_leave_no_stale_outputs(tmp_path: Path) -> None:
    job = rp.Job("dcoach", "CartPole-v1", 0, episodes=1, final_eval_episodes=1)
    folder = tmp_path / "job"
    (folder / "run").mkdir(parents=True)
    (folder / "run" / "config.json").write_text("{}")  # an attempt that died
    res = rp.run_job(job, folder)
    assert res["status"] == "ok", res["error"]
    assert res["auc_20"] is None  # no policy-alone evaluation: no learning curve
    assert sorted(os.listdir(folder)) == ["job.json", "log.txt", "result.json", "run"]
    assert "episode   1/1" in (folder / "log.txt").read_text()
    # a study draws its runs together (report.build): none draws its own learning curve
    assert (folder / "run" / "metrics.csv").is_file()
    assert not (folder / "run" / "learning_curve.png").exists()


def test_a_study_started_at_import_time_of_a_spawned_worker_is_refused(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A script without a main guard: its spawned workers import it and reach the study."""
    import sys
    import types

    monkeypatch.setitem(sys.modules, "__main__", types.ModuleType("__mp_main__"))
    with pytest.raises(RuntimeError, match='if __name__ == "__main__"'):
        rp.reproduce([tiny_job()], "unused", progress=False)


def test_a_script_without_a_main_guard_fails_with_a_nonzero_status(tmp_path: Path) -> None:
    import subprocess

    script = tmp_path / "study.py"
    script.write_text(
        "from tips_gym.study import reproduce as rp\n"
        "job = rp.Job('dcoach', 'CartPole-v1', 0, episodes=1, final_eval_episodes=1)\n"
        "rp.reproduce([job], 'study', workers=1, progress=False)\n"
    )
    root = Path(__file__).resolve().parents[2]
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(root), os.environ.get("PYTHONPATH", "")]),
    }
    done = subprocess.run(
        [sys.executable, str(script)], cwd=tmp_path, env=env, capture_output=True, text=True,
        timeout=300,
    )  # fmt: skip
    assert done.returncode != 0
    assert "JobsFailed: 1 of 1 jobs failed" in done.stderr
    assert 'if __name__ == "__main__"' in done.stderr


@pytest.mark.parametrize("damage", ["deleted", "torn"])
def test_the_report_refuses_an_ok_job_whose_metrics_are_not_whole(
    damage: str,
    quick_study: dict[str, Any],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    import shutil

    out = tmp_path / "study"
    shutil.copytree(quick_study["out"], out)
    job = next(j for j in rp.load_plan(out) if j.method in rp.LEARNERS)
    metrics = rp.job_folder(out, job) / "run" / "metrics.csv"
    if damage == "deleted":
        metrics.unlink()
    else:
        metrics.write_bytes(metrics.read_bytes()[:-40])
    capsys.readouterr()
    assert cli.main(["reproduce", "--report", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(metrics) in err[0] and "teach the job again" in err[0], err
