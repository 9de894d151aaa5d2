"""Callbacks on the teaching loop, TensorBoard scalars, and success rates in evaluations."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from tips_gym import runs
from tips_gym.cli.main import main
from tips_gym.tasks.evaluation import evaluate_policy

# a model trained this briefly cannot realise every feedback; the wrapper says so
pytestmark = pytest.mark.filterwarnings("ignore:the feedback on")

SHORT = {"n_exploration_steps": 100, "fdm_initial_updates": 10}


class Recorder:
    def __init__(self, stop_after: int | None = None) -> None:
        self.steps: list[tuple[int, int, bool]] = []
        self.rows: list[dict[str, Any]] = []
        self.stop_after = stop_after

    def on_step(self, wrapper: Any, episode: int, step: int, tips: Any) -> None:
        self.steps.append((episode, step, bool(tips["substituted"])))

    def on_episode(self, wrapper: Any, row: dict[str, Any]) -> bool:
        self.rows.append(row)
        return self.stop_after is None or len(self.rows) < self.stop_after


def rows(run: Path) -> list[dict[str, str]]:
    with (run / runs.METRICS_FILE).open(newline="") as handle:
        return list(csv.DictReader(handle))


def test_callbacks_see_every_step_and_episode_and_tensorboard_gets_the_metrics(
    tmp_path: Path,
) -> None:
    pytest.importorskip("tensorboard", reason="tensorboard: pip install 'tips_gym[tensorboard]'")
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    recorder = Recorder()
    run = runs.teach(
        "CartPole-v1", episodes=2, out=tmp_path / "run", quiet=True, overrides=SHORT,
        callbacks=[recorder], tensorboard=tmp_path / "tb",
    )  # fmt: skip
    written = rows(run)
    assert [r["episode"] for r in recorder.rows] == [0, 1]
    assert [int(r["episode"]) for r in written] == [0, 1]
    for row, seen in zip(written, recorder.rows, strict=True):
        episode_steps = [s for s in recorder.steps if s[0] == seen["episode"]]
        assert [s[1] for s in episode_steps] == list(range(int(row["steps"])))
        assert sum(s[2] for s in episode_steps) == round(
            float(row["feedback_rate"]) * int(row["steps"])
        )
    events = EventAccumulator(str(tmp_path / "tb" / "run_1"))  # the run's own subfolder
    events.Reload()
    returns = events.Scalars("teaching/return")
    assert [e.step for e in returns] == [1, 2]
    assert [e.value for e in returns] == [float(r["return"]) for r in written]
    assert "teaching/feedback_rate" in events.Tags()["scalars"]


def _steps(folder: Path) -> list[int]:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(str(folder))
    events.Reload()
    return [e.step for e in events.Scalars("teaching/return")]


def test_runs_into_one_tensorboard_folder_are_separate_runs(tmp_path: Path) -> None:
    pytest.importorskip("tensorboard", reason="tensorboard: pip install 'tips_gym[tensorboard]'")
    tb = tmp_path / "tb"
    common: dict[str, Any] = {"quiet": True, "overrides": SHORT, "figure": False}
    first = runs.teach("CartPole-v1", episodes=1, out=tmp_path / "a", tensorboard=tb, **common)
    runs.teach("CartPole-v1", episodes=1, out=tmp_path / "a2", tensorboard=tb, **common)
    main(["teach", "--resume", str(first), "--episodes", "2", "--quiet", "--tensorboard", str(tb)])
    assert sorted(p.name for p in tb.iterdir()) == ["a2_1", "a_1"]
    assert _steps(tb / "a_1") == [1, 2]  # resumed: in its latest subfolder, the steps go on
    assert _steps(tb / "a2_1") == [1]
    (tb / "a_7").mkdir()  # an older run of that name: the next takes the number after it
    (tb / "a_x").mkdir()
    callback = runs.TensorBoardCallback(tb, "a")
    callback.on_episode(None, {"episode": 0, "return": 1.0})
    callback.close()
    assert callback.run_dir == tb / "a_8" and _steps(tb / "a_8") == [1]
    with pytest.raises(ValueError, match="without separators"):
        runs.TensorBoardCallback(tb, "x/y")


def test_an_episode_callback_returning_false_stops_teaching(tmp_path: Path) -> None:
    recorder = Recorder(stop_after=1)
    run = runs.teach(
        "CartPole-v1", episodes=3, out=tmp_path / "run", quiet=True, overrides=SHORT,
        callbacks=[recorder],
    )  # fmt: skip
    assert len(rows(run)) == 1 and (run / runs.CHECKPOINT).exists()


def test_a_callback_without_the_methods_is_refused(tmp_path: Path) -> None:
    with pytest.raises(TypeError, match=r"on_step.*on_episode"):
        runs.teach("CartPole-v1", episodes=1, out=tmp_path / "run", callbacks=[object()])
    assert not (tmp_path / "run").exists()


def test_a_refused_teach_writes_no_tensorboard_folder(taught_run: Path, tmp_path: Path) -> None:
    pytest.importorskip("tensorboard", reason="tensorboard: pip install 'tips_gym[tensorboard]'")
    with pytest.raises(ValueError, match="already holds a run"):
        runs.teach("CartPole-v1", out=taught_run, tensorboard=tmp_path / "tb")
    assert not (tmp_path / "tb").exists()


class Goal(gym.Env[np.ndarray, int]):
    """Reaches its goal in episodes with an even reset seed; says so as ``key``."""

    observation_space = gym.spaces.Box(-1.0, 1.0, (1,))
    action_space = gym.spaces.Discrete(2)

    def __init__(self, key: str) -> None:
        self.key = key
        self._seed = 0

    def reset(self, *, seed: int | None = None, options: Any = None) -> Any:
        self._seed = int(seed or 0)
        return np.zeros(1, np.float32), {}

    def step(self, action: int) -> Any:
        return np.zeros(1, np.float32), 1.0, True, False, {self.key: self._seed % 2 == 0}


@pytest.mark.parametrize("key", ["success", "is_success"])
def test_evaluate_policy_reports_the_success_rate(key: str) -> None:
    result = evaluate_policy(lambda obs: 0, "Goal", episodes=4, seed=0, env=Goal(key))
    assert result["successes"] == [True, False, True, False]
    assert result["success_rate"] == 0.5


def test_evaluate_policy_without_success_info_reports_none() -> None:
    result = evaluate_policy(lambda obs: 0, "CartPole-v1", episodes=1)
    assert "success_rate" not in result and result["returns"][0] > 0


def test_cli_evaluate_prints_the_success_rate(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    result = {
        "env_id": "FetchReach-v4", "teaching_episodes": 5, "return_mean": -3.0,
        "return_std": 1.0, "normalised_return": 0.9, "return_range": [-50.0, 0.0],
        "successes": [True, True, False, True], "success_rate": 0.75,
    }  # fmt: skip
    monkeypatch.setattr(runs, "evaluate", lambda *a, **k: result)
    assert main(["evaluate", "RUN", "--episodes", "4"]) == 0
    assert "success rate 75% (3 of 4 episodes)" in capsys.readouterr().out
