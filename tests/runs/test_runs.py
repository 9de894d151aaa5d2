from __future__ import annotations

import csv
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tips_gym import presets, runs
from tips_gym.core.checkpoint import CheckpointError, load_checkpoint
from tips_gym.feedback import ReplayFeedback, read_log
from tips_gym.runs import episode_end

TAUGHT_SEED, TAUGHT_EPISODES = 3, 2  # the shared ``taught_run`` (conftest.py)


class Crash(Exception):
    pass


def metrics(run: Path) -> list[dict[str, str]]:
    with (run / runs.METRICS_FILE).open(newline="") as handle:
        return list(csv.DictReader(handle))


def without_seconds(rows: list[dict[str, str]]) -> list[dict[str, str]]:
    return [{k: v for k, v in row.items() if k != "seconds"} for row in rows]


def end_markers(run: Path) -> list[int]:
    """The episodes with an end marker in the feedback log, as often as they occur."""
    lines = (run / runs.LOG).read_text().splitlines()[1:]
    return [json.loads(line)["episode"] for line in lines if '"end"' in line]


def episodes_done(run: Path) -> int:
    return int(load_checkpoint(run / runs.CHECKPOINT)["counters"]["episodes"])


# ----------------------------------------------------------------------------- the folder


def test_teach_writes_a_complete_run_folder(taught_run: Path) -> None:
    names = {p.name for p in taught_run.iterdir()}
    assert names == {
        "config.json",
        "metrics.csv",
        "feedback.jsonl",
        "checkpoint.pt",
        "learning_curve.png",
        "demonstrations",
        "model.json",
    }
    model = json.loads((taught_run / runs.MODEL).read_text())
    assert [e["episode"] for e in model["episodes"]] == list(range(TAUGHT_EPISODES))
    assert model["explored"] == 500 and model["rounds"] == []  # the preset's fixed phase

    config = json.loads((taught_run / "config.json").read_text())
    assert config["env_id"] == "CartPole-v1"
    assert config["seed"] == TAUGHT_SEED
    assert config["episodes"] == TAUGHT_EPISODES
    assert config["teacher"] == "non_expert"
    assert config["feedback_space"] == ["pole_tip_velocity"]
    assert config["wrapper"]["n_exploration_steps"] == 500

    with (taught_run / "metrics.csv").open(newline="") as handle:
        reader = csv.DictReader(handle)
        rows = list(reader)
        assert reader.fieldnames == runs.METRICS
    assert [int(r["episode"]) for r in rows] == [0, 1]
    for row in rows:
        steps = int(row["steps"])
        assert 0 < steps <= 500
        assert float(row["return"]) == steps  # CartPole: +1 per step
        assert float(row["normalised_return"]) == pytest.approx(float(row["return"]) / 500)
        assert float(row["feedback_rate"]) == pytest.approx(
            int(row["feedback_steps"]) / steps, abs=1e-5
        )
        assert math.isfinite(float(row["fdm_loss"]))
        assert float(row["seconds"]) > 0
        assert row["eval_return_mean"] == ""  # no evaluation asked for
    assert int(rows[-1]["demonstrations"]) == sum(int(r["feedback_steps"]) for r in rows)

    log = read_log(taught_run / "feedback.jsonl")
    assert log["names"] == ["pole_tip_velocity"]
    assert log["ended"] == {0: int(rows[0]["steps"]), 1: int(rows[1]["steps"])}
    for episode, row in enumerate(rows):
        given = [h for h, _ in log["episodes"].get(episode, {}).values() if h.any()]
        assert len(given) == int(row["feedback_steps"])

    checkpoint = load_checkpoint(taught_run / "checkpoint.pt")
    assert checkpoint["counters"]["episodes"] == 2
    described = {k: v for k, v in checkpoint["run"].items() if k != "feedback_state"}
    assert described == {
        "env_id": "CartPole-v1",
        "teacher": "non_expert",
        "seed": 3,
        "method": "tips",
    }
    assert checkpoint["run"]["feedback_state"]["steps"] == sum(int(r["steps"]) for r in rows)

    png = (taught_run / "learning_curve.png").read_bytes()
    assert png.startswith(b"\x89PNG\r\n\x1a\n")
    assert len(png) > 1000
    from matplotlib import image

    assert image.imread(taught_run / "learning_curve.png").ndim == 3


def test_teaching_into_an_existing_run_raises(taught_run: Path) -> None:
    before = (taught_run / "metrics.csv").read_text()
    with pytest.raises(ValueError, match="--resume"):
        runs.teach("CartPole-v1", episodes=1, seed=3, out=taught_run, quiet=True)
    assert (taught_run / "metrics.csv").read_text() == before


def test_same_seed_gives_same_metrics(tmp_path: Path, taught_run: Path) -> None:
    a = runs.teach("CartPole-v1", episodes=2, seed=5, out=tmp_path / "a", quiet=True)
    b = runs.teach("CartPole-v1", episodes=2, seed=5, out=tmp_path / "b", quiet=True)
    assert without_seconds(metrics(a)) == without_seconds(metrics(b))
    assert (a / "feedback.jsonl").read_text() == (b / "feedback.jsonl").read_text()
    # seed 3 (the shared run) differs from seed 5
    assert without_seconds(metrics(taught_run)) != without_seconds(metrics(a))
    assert (taught_run / "feedback.jsonl").read_text() != (a / "feedback.jsonl").read_text()


def test_replaying_the_log_reproduces_the_run(tmp_path: Path, taught_run: Path) -> None:
    replay = runs.teach(
        "CartPole-v1",
        episodes=TAUGHT_EPISODES,
        seed=TAUGHT_SEED,
        out=tmp_path / "replay",
        quiet=True,
        feedback=ReplayFeedback(taught_run / "feedback.jsonl"),
    )
    original, replayed = metrics(taught_run), metrics(replay)
    assert [r["return"] for r in replayed] == [r["return"] for r in original]
    assert [r["feedback_steps"] for r in replayed] == [r["feedback_steps"] for r in original]
    assert without_seconds(replayed) == without_seconds(original)
    assert (replay / "feedback.jsonl").read_text() == (taught_run / "feedback.jsonl").read_text()
    assert json.loads((replay / "config.json").read_text())["teacher"] == "ReplayFeedback"
    with pytest.raises(ValueError, match="ReplayFeedback with first_episode=2"):
        runs.resume(replay, episodes=3, quiet=True)


def test_replay_through_make_wrapper_gives_the_same_returns(taught_run: Path) -> None:
    wrapper = presets.make_wrapper(
        "CartPole-v1",
        feedback=ReplayFeedback(taught_run / "feedback.jsonl"),
        seed=TAUGHT_SEED,
        progress=False,
    )
    seen = []
    for episode in range(TAUGHT_EPISODES):
        obs, _ = wrapper.reset(seed=runs.episode_seed(TAUGHT_SEED, episode))
        done = False
        while not done:
            obs, _, terminated, truncated, _ = wrapper.step(wrapper.predict(obs)[0])
            done = terminated or truncated
        seen.append((wrapper.last_episode["return"], wrapper.last_episode["feedback_steps"]))
    wrapper.close()
    expected = [(float(r["return"]), int(r["feedback_steps"])) for r in metrics(taught_run)]
    assert seen == expected


# ----------------------------------------------------------------------------- resuming


def test_resume_continues_to_the_new_total(tmp_path: Path) -> None:
    run = runs.teach("CartPole-v1", episodes=2, seed=1, out=tmp_path / "run", quiet=True)
    first = metrics(run)
    assert runs.resume(run, episodes=4, quiet=True) == run
    rows = metrics(run)
    assert [int(r["episode"]) for r in rows] == [0, 1, 2, 3]
    assert rows[:2] == first  # finished episodes are kept as they were
    assert episodes_done(run) == 4
    assert end_markers(run) == [0, 1, 2, 3]
    assert json.loads((run / "config.json").read_text())["episodes"] == 4
    assert int(rows[-1]["demonstrations"]) == sum(int(r["feedback_steps"]) for r in rows)


def test_a_resumed_run_continues_as_an_uninterrupted_one(tmp_path: Path) -> None:
    straight = runs.teach("CartPole-v1", episodes=3, seed=4, out=tmp_path / "a", quiet=True)
    split = runs.teach("CartPole-v1", episodes=2, seed=4, out=tmp_path / "b", quiet=True)
    runs.resume(split, episodes=3, quiet=True)
    # the teacher's random state, the wrapper's and the env seeds all continue exactly
    assert without_seconds(metrics(split)) == without_seconds(metrics(straight))
    assert (split / "feedback.jsonl").read_text() == (straight / "feedback.jsonl").read_text()


def test_resume_after_a_crash_between_metrics_and_checkpoint(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # The narrowest crash window: episode 1's metrics row and log lines are on disk but
    # its checkpoint is not. Resuming must drop them and teach episode 1 again.
    real = episode_end.save_checkpoint
    calls = []

    def crash_on_second(path: Any, content: Any) -> Any:
        calls.append(path)
        if len(calls) == 2:
            raise Crash
        return real(path, content)

    monkeypatch.setattr(episode_end, "save_checkpoint", crash_on_second)
    run = tmp_path / "run"
    with pytest.raises(Crash):
        runs.teach("CartPole-v1", episodes=3, seed=2, out=run, quiet=True)
    monkeypatch.undo()
    assert len(metrics(run)) == 2 and end_markers(run) == [0, 1]
    assert episodes_done(run) == 1

    runs.resume(run, quiet=True)
    assert [int(r["episode"]) for r in metrics(run)] == [0, 1, 2]
    assert end_markers(run) == [0, 1, 2]
    assert episodes_done(run) == 3
    log_episodes = [
        json.loads(line)["episode"] for line in (run / runs.LOG).read_text().splitlines()[1:]
    ]
    assert log_episodes == sorted(log_episodes)  # no stale lines of the lost episode 1


def test_resume_survives_a_torn_metrics_row(tmp_path: Path) -> None:
    # A crash (power cut, full disk) in the middle of writing the next episode's row.
    run = runs.teach("CartPole-v1", episodes=1, seed=0, out=tmp_path / "run", quiet=True)
    with (run / "metrics.csv").open("a") as handle:
        handle.write("1,500,1,5")
    runs.resume(run, episodes=2, quiet=True)
    assert [int(r["episode"]) for r in metrics(run)] == [0, 1]
    assert all(r["seconds"] for r in metrics(run))


def test_resume_survives_a_torn_feedback_log_line(tmp_path: Path) -> None:
    run = runs.teach("CartPole-v1", episodes=1, seed=0, out=tmp_path / "run", quiet=True)
    with (run / "feedback.jsonl").open("a") as handle:
        handle.write('{"episode": 1, "st')
    runs.resume(run, episodes=2, quiet=True)
    assert [int(r["episode"]) for r in metrics(run)] == [0, 1]
    assert end_markers(run) == [0, 1]


def start_teaching(run: Path, *, episodes: int, seed: int) -> subprocess.Popen[bytes]:
    """``tips-gym teach CartPole-v1`` in a child process (headless variables from conftest)."""
    command = [sys.executable, "-m", "tips_gym.cli", "teach", "CartPole-v1", "--quiet"]
    command += ["--episodes", str(episodes), "--seed", str(seed), "--out", str(run)]
    return subprocess.Popen(
        command, env=dict(os.environ), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
    )


def wait_for_episodes(process: subprocess.Popen[bytes], run: Path, n: int) -> None:
    """Poll until the child has written ``n`` metric rows (at most 120 s)."""
    deadline = time.monotonic() + 120
    while not ((run / "metrics.csv").exists() and len(metrics(run)) >= n):
        assert process.poll() is None, process.stderr.read().decode()  # type: ignore[union-attr]
        assert time.monotonic() < deadline, f"fewer than {n} episodes within 120 s"
        time.sleep(0.05)


def test_sigkill_loses_at_most_the_episode_in_progress(tmp_path: Path) -> None:
    run = tmp_path / "killed"
    process = start_teaching(run, episodes=8, seed=1)
    try:
        wait_for_episodes(process, run, 2)
        time.sleep(0.2)  # inside the next episode
        # Freeze the process, and kill it only at a moment where the checkpoint is as far
        # as the metrics; in the few milliseconds between the two (the window tested by
        # the test above) let it go on a little.
        for _ in range(100):
            process.send_signal(signal.SIGSTOP)
            if episodes_done(run) == len(metrics(run)):
                break
            process.send_signal(signal.SIGCONT)
            time.sleep(0.05)
        assert process.poll() is None, "the run finished before it could be killed"
        os.kill(process.pid, signal.SIGKILL)
        process.wait(timeout=30)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
        assert process.stderr is not None
        process.stderr.close()
    assert process.returncode == -signal.SIGKILL

    rows = metrics(run)
    done = episodes_done(run)
    assert 2 <= done < 8
    assert done == len(rows)
    assert [int(r["episode"]) for r in rows] == list(range(done))
    assert end_markers(run) == list(range(done))
    log = read_log(run / "feedback.jsonl")
    assert set(log["episodes"]) <= set(range(done))  # nothing of the interrupted episode
    assert not [p.name for p in run.iterdir() if p.name.endswith(".tmp")]

    runs.resume(run, quiet=True)
    rows = metrics(run)
    assert [int(r["episode"]) for r in rows] == list(range(8))
    assert episodes_done(run) == 8
    assert end_markers(run) == list(range(8))
    assert (run / "learning_curve.png").exists()


def test_ctrl_c_exits_130_and_keeps_every_finished_episode(tmp_path: Path) -> None:
    run = tmp_path / "interrupted"
    process = start_teaching(run, episodes=50, seed=2)
    try:
        wait_for_episodes(process, run, 1)
        process.send_signal(signal.SIGINT)
        _, err = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    assert process.returncode == 130
    assert b"--resume" in err and b"Traceback" not in err
    done = episodes_done(run)
    assert done >= 1
    assert [int(r["episode"]) for r in metrics(run)] == list(range(done))
    assert end_markers(run) == list(range(done))
    assert (run / "learning_curve.png").exists()


def test_resume_without_a_checkpoint_starts_over(tmp_path: Path) -> None:
    run = tmp_path / "fresh"
    runs.teach("CartPole-v1", episodes=1, seed=4, out=run, quiet=True)
    (run / "checkpoint.pt").unlink()
    runs.resume(run, quiet=True)
    assert [int(r["episode"]) for r in metrics(run)] == [0]
    assert end_markers(run) == [0]
    assert episodes_done(run) == 1


# ----------------------------------------------------------------------------- learning


@pytest.mark.slow
def test_cartpole_is_learned_from_a_non_expert(tmp_path: Path) -> None:
    run = runs.teach(
        "CartPole-v1",
        teacher="non_expert",
        episodes=10,
        seed=0,
        eval_episodes=10,
        out=tmp_path / "learn",
        quiet=True,
    )
    rows = metrics(run)
    assert len(rows) == 10
    evals = [float(r["eval_return_mean"]) for r in rows]
    assert max(evals) >= 475, evals
    rates = [float(r["feedback_rate"]) for r in rows]
    assert max(rates) <= 0.5, rates
    for row in rows:
        assert float(row["eval_normalised_return"]) == pytest.approx(
            float(row["eval_return_mean"]) / 500, abs=1e-4
        )


# ----------------------------------------------------------------------------- evaluating


def test_evaluate_summarises_its_returns(taught_run: Path) -> None:
    result = runs.evaluate(taught_run, episodes=3)
    returns = result["returns"]
    assert len(returns) == 3
    assert all(0 < r <= 500 for r in returns)
    assert result["return_mean"] == pytest.approx(np.mean(returns))
    assert result["return_std"] == pytest.approx(np.std(returns))
    assert result["normalised_return"] == pytest.approx(result["return_mean"] / 500)
    assert result["env_id"] == "CartPole-v1"
    assert result["teaching_episodes"] == TAUGHT_EPISODES
    assert result["return_range"] == [0.0, 500.0]
    # deterministic, and the checkpoint file itself can be evaluated too
    again = runs.evaluate(taught_run / "checkpoint.pt", episodes=3)
    assert again["returns"] == returns


@pytest.mark.filterwarnings("error:TIPSWrapper")  # its predict() and step() warnings
def test_teaching_with_evaluations_warns_about_nothing(tmp_path: Path) -> None:
    # the evaluation after an episode runs on its own env after the next reset
    run = runs.teach(
        "CartPole-v1", episodes=2, eval_episodes=1, out=tmp_path / "run", quiet=True,
        overrides={"n_exploration_steps": 100, "fdm_initial_updates": 50}, figure=False,
    )  # fmt: skip
    assert [row["eval_return_mean"] != "" for row in metrics(run)] == [True, True]


def test_evaluate_policy_runs_the_policy_alone() -> None:
    result = runs.evaluate_policy(lambda obs: 0, "CartPole-v1", episodes=2, seed=0)
    assert len(result["returns"]) == 2
    assert all(r < 20 for r in result["returns"])  # always pushing left falls quickly


def test_load_run_without_checkpoint_raises(tmp_path: Path) -> None:
    with pytest.raises(CheckpointError, match="checkpoint") as exc:
        runs.load_run(tmp_path)
    assert str(tmp_path) in str(exc.value)


def test_load_run_gives_a_wrapper_with_the_runs_policy(taught_run: Path) -> None:
    wrapper, info = runs.load_run(taught_run)
    assert info["env_id"] == "CartPole-v1" and info["seed"] == TAUGHT_SEED
    assert wrapper.episodes == TAUGHT_EPISODES
    assert wrapper.model_ready
    obs = np.zeros(4, dtype=np.float32)
    assert wrapper.predict(obs)[0] in (0, 1)


def test_resume_on_a_folder_that_is_not_a_run_raises(tmp_path: Path) -> None:
    (tmp_path / "notes.txt").write_text("hello")
    with pytest.raises(ValueError, match="not a run folder"):
        runs.resume(tmp_path, quiet=True)


def test_resume_with_a_broken_config_raises(tmp_path: Path) -> None:
    (tmp_path / "config.json").write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        runs.resume(tmp_path, quiet=True)
    (tmp_path / "config.json").write_text(json.dumps({"env_id": "CartPole-v1"}))
    with pytest.raises(ValueError, match="lacks"):
        runs.resume(tmp_path, quiet=True)


# ----------------------------------------------------------------------------- bad input


def test_unknown_env_lists_the_presets(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="CartPole-v1") as exc:
        runs.teach("NoSuchEnv-v0", out=tmp_path / "x", quiet=True)
    assert "NoSuchEnv-v0" in str(exc.value)
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize("episodes", [0, -1, 2.5, True])
def test_bad_episode_counts_are_refused(tmp_path: Path, episodes: Any) -> None:
    with pytest.raises(ValueError, match="episodes"):
        runs.teach("CartPole-v1", episodes=episodes, out=tmp_path / "x", quiet=True)
    assert not (tmp_path / "x").exists()


def test_negative_eval_episodes_are_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="eval_episodes"):
        runs.teach("CartPole-v1", eval_episodes=-1, out=tmp_path / "x", quiet=True)


def test_resume_refuses_a_bad_new_total(taught_run: Path) -> None:
    config = (taught_run / "config.json").read_text()
    with pytest.raises(ValueError, match="episodes"):
        runs.resume(taught_run, episodes=0, quiet=True)
    assert (taught_run / "config.json").read_text() == config


def test_ctrl_c_while_an_episode_is_written_waits_for_the_writes() -> None:
    written = []
    with pytest.raises(KeyboardInterrupt):
        with episode_end.interrupts_deferred():
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)
            written.append("checkpoint")  # still reached: the interrupt was held back
    assert written == ["checkpoint"]
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


# ----------------------------------------------------------------------------- teacher models


# On Reacher the fair state teacher and the oracle (the expert 25 steps ahead) mostly
# agree, both pointing at the target, and on CartPole the fair action teacher gives the
# oracle's feedback: each method is checked where its two teachers differ.
@pytest.mark.parametrize(
    ("method", "env"), [("tips", "CartPole-v1"), ("dcoach", "TIPS/ReacherFixedTarget-v0")]
)
def test_a_fair_teacher_is_recorded_and_a_resumed_run_keeps_it(
    tmp_path: Path, method: str, env: str
) -> None:
    kwargs: dict[str, Any] = {"method": method, "seed": 4, "quiet": True}
    kwargs["overrides"] = {"n_exploration_steps": 200} if method == "tips" else None
    straight = runs.teach(env, episodes=3, out=tmp_path / "a", teacher_model="fair", **kwargs)
    split = runs.teach(env, episodes=2, out=tmp_path / "b", teacher_model="fair", **kwargs)
    oracle = runs.teach(env, episodes=3, out=tmp_path / "c", **kwargs)
    assert json.loads((straight / "config.json").read_text())["teacher_model"] == "fair"
    assert json.loads((oracle / "config.json").read_text())["teacher_model"] == "oracle"
    runs.resume(split, episodes=3, quiet=True)
    assert without_seconds(metrics(split)) == without_seconds(metrics(straight))
    # the fair teacher answers otherwise than the oracle
    assert (straight / "feedback.jsonl").read_text() != (oracle / "feedback.jsonl").read_text()


def test_an_unknown_teacher_model_and_a_fair_action_demonstrator_are_refused(
    tmp_path: Path,
) -> None:
    with pytest.raises(ValueError, match="unknown teacher model 'human'; choose from oracle, fair"):
        runs.teach("CartPole-v1", teacher_model="human", out=tmp_path / "a", quiet=True)
    with pytest.raises(ValueError, match=r"teacher_model 'fair' is for tips, dcoach, teleop-state"):
        runs.teach(
            "CartPole-v1", method="teleop-action", teacher_model="fair", out=tmp_path / "b",
            quiet=True,
        )  # fmt: skip
    assert not (tmp_path / "b" / "config.json").exists()


def test_a_teacher_with_noise_of_its_own_is_recorded_and_resumed(tmp_path: Path) -> None:
    from tips_gym.feedback.teachers import NoiseModel

    noise = NoiseModel(feedback_probability=0.4, wrong_sign_probability=0.05, one_key=True)
    common: dict[str, Any] = {"seed": 2, "quiet": True, "overrides": {"n_exploration_steps": 200}}
    straight = runs.teach("CartPole-v1", teacher=noise, episodes=3, out=tmp_path / "a", **common)
    config = json.loads((straight / "config.json").read_text())
    assert config["teacher"] == "custom"
    assert config["noise"] == {
        "feedback_probability": 0.4, "decay": 0.0, "wrong_sign_probability": 0.05,
        "delay": 0, "one_key": True, "reaction_time": 0.0, "reaction_spread": 0.0,
        "step_seconds": None,
    }  # fmt: skip
    split = runs.teach("CartPole-v1", teacher=noise, episodes=2, out=tmp_path / "b", **common)
    runs.resume(split, episodes=3, quiet=True)
    assert without_seconds(metrics(split)) == without_seconds(metrics(straight))
    expert = runs.teach("CartPole-v1", teacher="expert", episodes=1, out=tmp_path / "c", **common)
    assert metrics(expert)[0]["feedback_steps"] != metrics(straight)[0]["feedback_steps"]
    config["noise"]["delay"] = -1
    (split / "config.json").write_text(json.dumps(config))
    with pytest.raises(ValueError, match="noise is not a NoiseModel"):
        runs.resume(split, episodes=4, quiet=True)
