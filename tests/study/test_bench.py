from __future__ import annotations

import json
import math
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from tips_gym import FeedbackSpace, TIPSWrapper
from tips_gym.study.bench import (
    PointMassEnv,
    TimedEnv,
    _RandomFeedback,
    format_table,
    run_benchmark,
)
from tips_gym.study.latency import key_wait, teaching_latency, thread_comparison

N_SAMPLES = (10, 100)


@pytest.fixture(scope="module")
def bench(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict[str, Any], Path]:
    out = tmp_path_factory.mktemp("bench") / "b.json"
    result = run_benchmark(steps=120, n_samples=N_SAMPLES, out=out, progress=False, latency=False)
    return result, out


def test_point_mass_passes_the_env_checker() -> None:
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*render modes.*")
        check_env(PointMassEnv())


def test_point_mass_is_seeded_and_truncates_at_max_steps() -> None:
    env = PointMassEnv()
    first, _ = env.reset(seed=3)
    again, _ = env.reset(seed=3)
    np.testing.assert_array_equal(first, again)
    truncated = False
    for step in range(1, env.max_steps + 1):
        obs, reward, terminated, truncated, _ = env.step(np.ones(2, dtype=np.float32))
        assert not terminated
        assert truncated == (step == env.max_steps)
        assert env.observation_space.contains(obs)
        assert float(reward) == pytest.approx(-np.hypot(obs[0], obs[1]), rel=1e-5)
    assert truncated


def test_point_mass_rejects_no_damping() -> None:
    with pytest.raises(ValueError, match="damping"):
        PointMassEnv(damping=0.0)


def test_timed_env_records_each_inner_step() -> None:
    env = TimedEnv(PointMassEnv())
    env.reset(seed=0)
    for _ in range(3):
        env.step(env.action_space.sample())
    assert len(env.durations) == 3
    assert all(d >= 0 for d in env.durations)


def test_json_written_with_the_expected_keys(bench: tuple[dict[str, Any], Path]) -> None:
    result, out = bench
    assert json.loads(out.read_text()) == json.loads(json.dumps(result))
    assert {"machine", "settings", "notes", "point_mass", "cartpole"} <= set(result)
    machine = result["machine"]
    for key in ("platform", "python", "torch", "torch_threads", "cpu_count", "date"):
        assert key in machine
    modes = {(r["n_action_samples"], r["feedback"]) for r in result["point_mass"]}
    assert modes == {(n, fb) for n in N_SAMPLES for fb in (True, False)}
    cart = result["cartpole"]
    assert cart["n_exploration_steps"] > 0 and cart["fdm_initial_updates"] > 0


def _positive(value: Any) -> bool:
    return isinstance(value, float) and math.isfinite(value) and value > 0


def test_times_are_positive_and_p95_at_least_median(
    bench: tuple[dict[str, Any], Path],
) -> None:
    result, _ = bench
    for record in result["point_mass"]:
        assert record["steps_measured"] == 120 - 50
        for key in ("wrapper_ms", "predict_ms", "inner_env_ms"):
            stats = record[key]
            assert _positive(stats["median"]) and _positive(stats["p95"]), (key, stats)
            assert stats["p95"] >= stats["median"]
        assert _positive(record["ratio"])
        assert _positive(record["initial_training_s"])
        ends = record["episode_end_ms"]
        assert ends["count"] == 0 and ends["median"] is None  # 120 steps < one episode
    assert _positive(result["cartpole"]["initial_training_s"])


def test_table_mentions_each_n_a(bench: tuple[dict[str, Any], Path]) -> None:
    result, _ = bench
    table = format_table(result)
    rows = [line.split()[0] for line in table.splitlines() if line.strip()]
    for n in N_SAMPLES:
        assert str(n) in rows
    assert "CartPole-v1" in table
    assert max(len(line) for line in table.splitlines()) <= 100


def test_rejects_too_few_steps() -> None:
    with pytest.raises(ValueError, match="warm-up"):
        run_benchmark(steps=50, out=None, progress=False)


def test_env_bench_times_each_env_without_rendering(tmp_path, capsys) -> None:
    import json

    from tips_gym.cli import main

    out = tmp_path / "envs.json"
    assert (
        main(["bench", "--envs", "CartPole-v1", "Pendulum-v1", "--steps", "40", "--out", str(out)])
        == 0
    )
    records = json.loads(out.read_text())
    assert [r["env_id"] for r in records] == ["CartPole-v1", "Pendulum-v1"]
    assert all(r["steps"] == 40 and r["step_ms"]["median"] > 0 for r in records)
    assert records[0]["reset_ms"]["count"] >= 1
    printed = capsys.readouterr().out
    assert "CartPole-v1" in printed and "step median" in printed


def test_env_bench_refuses_zero_steps() -> None:
    import pytest

    from tips_gym.study.env_bench import time_env

    with pytest.raises(ValueError, match="steps"):
        time_env("CartPole-v1", steps=0)


def _small_wrapper() -> TIPSWrapper:
    space = FeedbackSpace.from_indices([2, 3])
    return TIPSWrapper(
        PointMassEnv(max_steps=40), _RandomFeedback(2, seed=0), space, 0.02,
        n_action_samples=50, n_exploration_steps=100, fdm_initial_updates=10,
        fdm_updates_per_episode=20, fdm_hidden=(8,), policy_hidden=(8,), batch_size=8,
        seed=0, progress=False,
    )  # fmt: skip


@pytest.fixture(scope="module")
def latency() -> dict[str, Any]:
    runs = [
        {"config": "point mass N_a=50", **teaching_latency(_small_wrapper, 100, overlap=o)}
        for o in (True, False)
    ]
    return {"runs": runs, "threads": thread_comparison(30, _small_wrapper)}


def test_a_teaching_run_times_every_step_episode_ends_included(latency: dict[str, Any]) -> None:
    on, off = latency["runs"]
    assert (on["overlap"], off["overlap"]) == (True, False)
    for row in (on, off):
        assert row["steps"] == 100 and row["episodes"] == 2 and row["feedback_steps"] == 100
        for key in ("step_ms", "step_episode_end_ms", "predict_ms", "loop_ms"):
            stats = row[key]
            assert _positive(stats["median"]), (key, stats)
            assert stats["median"] <= stats["p99"] <= stats["max"]
        assert row["loop_ms"]["max"] >= row["step_ms"]["max"]
    threads = latency["threads"]
    assert [row["torch_threads"] for row in threads] == [None, 1]
    assert threads[1]["threads_used"] == 1 and _positive(threads[0]["run_s"])


def test_the_table_shows_the_latency_rows_and_the_thread_rows(latency: dict[str, Any]) -> None:
    table = format_table({"latency": latency})
    assert "point mass N_a=50" in table and "paper's loop" in table
    assert "torch's default" in table and "one thread" in table
    assert max(len(line) for line in table.splitlines()) <= 100


@pytest.mark.filterwarnings("ignore:the feedback on")  # a short model-learning phase
def test_the_window_key_wait_counts_posted_presses_until_their_action() -> None:
    row = key_wait(2, overrides={"n_exploration_steps": 100, "fdm_initial_updates": 20})
    assert row["episodes"] == 2 and row["presses"] > 0
    wait = row["wait_ms"]
    assert 0 < wait["median"] <= wait["p99"] <= wait["max"]
    table = format_table({"latency": {"runs": [], "key_wait": [{"schedule": "paper", **row}]}})
    assert "Key press to executed action" in table and "presses over 2 episodes" in table
