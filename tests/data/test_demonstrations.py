"""Demonstrations recorded by every teaching run, and their export as Minari datasets."""

from __future__ import annotations

import csv
import os
from pathlib import Path
from typing import Any

import gymnasium as gym
import minari
import numpy as np
import pytest

from tips_gym import cli, runs
from tips_gym.baselines.bc import successful_episodes
from tips_gym.data.demonstrations import (
    FOLDER,
    TrajectoryRecorder,
    load_demonstrations,
    read_episodes,
)
from tips_gym.feedback import read_log
from tips_gym.runs import episode_end, export_minari


class Crash(Exception):
    pass


def metrics(run: Path) -> list[dict[str, str]]:
    with (run / runs.METRICS_FILE).open(newline="") as handle:
        return list(csv.DictReader(handle))


@pytest.fixture(scope="module")
def teleop_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("teleop") / "run"
    return runs.teach("CartPole-v1", method="teleop-action", episodes=4, seed=0, out=out,
                      quiet=True)  # fmt: skip


def test_the_recorder_keeps_executed_transitions_only_while_recording() -> None:
    env = TrajectoryRecorder(gym.make("CartPole-v1"))
    env.reset(seed=0)
    env.step(0)
    assert env.steps == 0  # not armed
    env.recording = True
    obs, _ = env.reset(seed=1)
    seen = [obs]
    for action in (1, 0, 1):
        obs, *_ = env.step(action)
        seen.append(obs)
    episode = env.episode()
    np.testing.assert_array_equal(episode["observations"], np.stack(seen))
    assert episode["actions"].tolist() == [1, 0, 1]
    assert episode["truncations"][-1]  # not ended by the env: marked truncated
    assert "feedback" not in episode  # no wrapper above wrote info["tips"]
    assert int(episode["seed"]) == 1
    env.reset()
    assert env.steps == 0
    with pytest.raises(RuntimeError, match="no step"):
        env.episode()


def test_a_tips_run_records_the_substituted_actions(taught_run: Path) -> None:
    episodes = read_episodes(taught_run)
    rows = metrics(taught_run)
    assert len(episodes) == len(rows)
    log = read_log(taught_run / runs.LOG)
    for number, (episode, row) in enumerate(zip(episodes, rows, strict=True)):
        steps = int(row["steps"])
        assert episode["observations"].shape == (steps + 1, 4)
        assert episode["actions"].shape == (steps,)
        assert episode["rewards"].sum() == float(row["return"])
        assert int(episode["substituted"].sum()) == int(row["feedback_steps"])
        given = sorted(step for step, (h, _) in log["episodes"].get(number, {}).items() if h.any())
        assert np.flatnonzero(episode["feedback"].any(axis=1)).tolist() == given
        assert int(episode["episode"]) == number
        assert int(episode["seed"]) == runs.episode_seed(3, number)
        # consecutive observations are a trajectory (no model-learning steps in between)
        env = gym.make("CartPole-v1")
        obs, _ = env.reset(seed=int(episode["seed"]))
        np.testing.assert_array_equal(obs, episode["observations"][0])
        for t, action in enumerate(episode["actions"][:20]):
            obs, *_ = env.step(int(action))
            np.testing.assert_array_equal(obs, episode["observations"][t + 1])


@pytest.mark.parametrize("method", ["dcoach", "teleop-state"])
def test_every_method_records_its_episodes(tmp_path: Path, method: str) -> None:
    overrides = {"n_exploration_steps": 200} if method == "teleop-state" else None
    run = runs.teach("CartPole-v1", method=method, episodes=2, seed=1, out=tmp_path / "r",
                     quiet=True, overrides=overrides)  # fmt: skip
    episodes = read_episodes(run)
    assert [float(e["rewards"].sum()) for e in episodes] == [
        float(r["return"]) for r in metrics(run)
    ]
    assert [int(e["substituted"].sum()) for e in episodes] == [
        int(r["feedback_steps"]) for r in metrics(run)
    ]


def test_a_crashed_episode_is_recorded_again_on_resume(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    real, calls = episode_end.save_checkpoint, []

    def crash_on_second(path: Any, content: Any) -> Any:
        calls.append(path)
        if len(calls) == 2:
            raise Crash
        return real(path, content)

    monkeypatch.setattr(episode_end, "save_checkpoint", crash_on_second)
    run = tmp_path / "run"
    with pytest.raises(Crash):
        runs.teach("CartPole-v1", method="teleop-action", episodes=3, seed=2, out=run, quiet=True)
    monkeypatch.undo()
    assert len(list((run / FOLDER).glob("*.npz"))) == 2  # episode 1 written, not checkpointed
    runs.resume(run, quiet=True)
    straight = runs.teach("CartPole-v1", method="teleop-action", episodes=3, seed=2,
                          out=tmp_path / "straight", quiet=True)  # fmt: skip
    got, want = read_episodes(run), read_episodes(straight)
    assert len(got) == 3
    for a, b in zip(got, want, strict=True):
        np.testing.assert_array_equal(a["actions"], b["actions"])
        np.testing.assert_array_equal(a["observations"], b["observations"])


# ----------------------------------------------------------------------------- Minari


def test_an_exported_run_loads_back_with_minari(
    teleop_run: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    before = os.environ.get("MINARI_DATASETS_PATH")
    path = export_minari(teleop_run, "tips/cartpole-teleop-v0", root=tmp_path)
    assert os.environ.get("MINARI_DATASETS_PATH") == before  # restored
    assert path == tmp_path.resolve() / "tips" / "cartpole-teleop-v0"
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    dataset = minari.load_dataset("tips/cartpole-teleop-v0")
    recorded, rows = read_episodes(teleop_run), metrics(teleop_run)
    assert dataset.total_episodes == len(recorded) == len(rows)
    assert dataset.total_steps == sum(int(r["steps"]) for r in rows)
    assert dataset.spec.env_spec is not None and dataset.spec.env_spec.id == "CartPole-v1"
    assert dataset.storage.metadata["algorithm_name"] == "tips_gym/teleop-action"
    for episode, mine, row in zip(dataset.iterate_episodes(), recorded, rows, strict=True):
        np.testing.assert_array_equal(episode.observations, mine["observations"])
        np.testing.assert_array_equal(episode.actions, mine["actions"])
        np.testing.assert_array_equal(episode.rewards, mine["rewards"])
        np.testing.assert_array_equal(episode.terminations, mine["terminations"])
        np.testing.assert_array_equal(episode.truncations, mine["truncations"])
        assert float(np.sum(episode.rewards)) == float(row["return"])
        np.testing.assert_array_equal(episode.infos["feedback"][1:], mine["feedback"])
        assert not episode.infos["feedback"][0].any()
        assert int(episode.infos["substituted"].sum()) == int(row["feedback_steps"])
    scores = minari.get_normalized_score(dataset, np.array([float(r["return"]) for r in rows]))
    np.testing.assert_allclose(scores, [float(r["normalised_return"]) for r in rows], atol=1e-5)
    same = load_demonstrations(path)  # by folder
    assert same.total_steps == dataset.total_steps
    assert load_demonstrations("tips/cartpole-teleop-v0", root=tmp_path).total_episodes == 4


def test_bad_names_and_existing_datasets_are_refused(teleop_run: Path, tmp_path: Path) -> None:
    for bad in ("cartpole", "tips/", "with space-v0", "a/b-vx"):
        with pytest.raises(ValueError, match="not a Minari dataset id"):
            export_minari(teleop_run, bad, root=tmp_path)
    export_minari(teleop_run, "cartpole-v1", root=tmp_path)
    with pytest.raises(ValueError, match="already exists"):
        export_minari(teleop_run, "cartpole-v1", root=tmp_path)
    with pytest.raises(FileNotFoundError, match="no Minari dataset"):
        load_demonstrations("other-v0", root=tmp_path)


def test_only_successful_episodes_are_exported_when_asked(teleop_run: Path, tmp_path: Path) -> None:
    rows = metrics(teleop_run)
    threshold = float(np.median([float(r["normalised_return"]) for r in rows]))
    path = export_minari(teleop_run, "best-v0", root=tmp_path, successful_only=True,
                         threshold=threshold)  # fmt: skip
    dataset = load_demonstrations(path)
    kept = [r for r in rows if float(r["normalised_return"]) >= threshold]
    assert 0 < dataset.total_episodes == len(kept) < len(rows)
    assert [int(e.infos["teaching_episode"][0]) for e in dataset.iterate_episodes()] == [
        int(r["episode"]) for r in kept
    ]
    assert len(successful_episodes(dataset, threshold=threshold)) == len(kept)
    assert len(successful_episodes(dataset, "CartPole-v1", threshold=2.0)) == 0
    with pytest.raises(ValueError, match="nothing to export"):
        export_minari(teleop_run, "none-v0", root=tmp_path, successful_only=True, threshold=2.0)
    assert not (tmp_path / "none-v0").exists()


def test_the_cli_exports_a_run(teleop_run: Path, tmp_path: Path, capsys: Any) -> None:
    code = cli.main(["export", str(teleop_run), "--minari", "tips/cli-v0", "--dir", str(tmp_path)])
    assert code == 0
    assert "4 episodes" in capsys.readouterr().out
    assert (tmp_path / "tips" / "cli-v0" / "data").is_dir()
    bad = ["export", str(teleop_run), "--minari", "bad name", "--dir", str(tmp_path)]
    assert cli.main(bad) == 2
    assert "not a Minari dataset id" in capsys.readouterr().err


def test_a_run_without_recordings_says_so(tmp_path: Path) -> None:
    run = runs.teach("CartPole-v1", method="teleop-action", episodes=1, out=tmp_path / "r",
                     quiet=True)  # fmt: skip
    for path in (run / FOLDER).iterdir():
        path.unlink()
    with pytest.raises(ValueError, match="no recorded episodes"):
        export_minari(run, "x-v0", root=tmp_path)
