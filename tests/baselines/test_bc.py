"""Behavioural cloning from Minari datasets recorded from the experts (some degraded)."""

from __future__ import annotations

import csv
import json
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import tips_gym  # noqa: F401  (registers TIPS/ReacherFixedTarget-v0)
from tips_gym import presets
from tips_gym.baselines import bc
from tips_gym.tasks.experts import CartPoleExpert, ReacherExpert

pytestmark = pytest.mark.simulator


def record_dataset(
    dataset_id: str,
    env_id: str,
    expert: Callable[[Any], Any],
    *,
    episodes: int,
    degraded: set[int] = frozenset(),  # type: ignore[assignment]
    epsilon: float = 1.0,
    seed: int = 0,
) -> Any:
    """A Minari dataset of ``episodes`` expert rollouts; in ``degraded`` ones a share
    ``epsilon`` of the actions is uniformly random. Needs MINARI_DATASETS_PATH set."""
    import minari
    from minari.data_collector import EpisodeBuffer

    env = presets.get(env_id).make_env()
    env.action_space.seed(seed)
    rng = np.random.default_rng(seed)
    buffers = []
    for i in range(episodes):
        obs, _ = env.reset(seed=seed + i)
        observations, actions, rewards, terms, truncs = [obs], [], [], [], []
        done = False
        while not done:
            noisy = i in degraded and rng.random() < epsilon
            action = env.action_space.sample() if noisy else expert(obs)
            obs, reward, terminated, truncated, _ = env.step(action)
            observations.append(obs)
            actions.append(action)
            rewards.append(float(reward))
            terms.append(bool(terminated))
            truncs.append(bool(truncated))
            done = terminated or truncated
        buffers.append(
            EpisodeBuffer(
                id=i,
                observations=np.asarray(observations),
                actions=np.asarray(actions),
                rewards=rewards,
                terminations=terms,
                truncations=truncs,
                infos={},
            )
        )
    env.close()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # author, permalink, description not set
        return minari.create_dataset_from_buffers(
            dataset_id, buffers, env=env_id, algorithm_name="expert", data_format="hdf5"
        )


@pytest.fixture(scope="module")
def minari_root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("minari")
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("MINARI_DATASETS_PATH", str(root))
        yield root


DEGRADED = {1, 4, 7}


@pytest.fixture(scope="module")
def cartpole_data(minari_root: Path) -> Any:
    env = gym.make("CartPole-v1")
    return record_dataset(
        "test/cartpole-expert-v0", "CartPole-v1", CartPoleExpert(env), episodes=10,
        degraded=DEGRADED,
    )  # fmt: skip


@pytest.fixture(scope="module")
def cartpole_run(cartpole_data: Any, tmp_path_factory: pytest.TempPathFactory) -> bc.BCResult:
    out = tmp_path_factory.mktemp("bc") / "cartpole"
    return bc.train_bc(cartpole_data, "CartPole-v1", out=out, eval_episodes=5, progress=False)


def test_bc_clones_cartpole_expert_and_drops_degraded(cartpole_run: bc.BCResult) -> None:
    result = cartpole_run.result
    assert result["episodes_in_dataset"] == 10
    assert result["episodes_used"] == 10 - len(DEGRADED)
    assert result["steps_used"] == 500 * (10 - len(DEGRADED))
    assert all(r < 0.4 for i, r in enumerate(result["dataset_normalised_returns"]) if i in DEGRADED)
    assert result["eval_return_mean"] >= 400, result["eval_returns"]
    assert len(result["eval_returns"]) == 5


def test_bc_writes_its_files_and_the_policy_loads(cartpole_run: bc.BCResult) -> None:
    out = cartpole_run.out
    assert out is not None
    result = json.loads((out / "result.json").read_text())
    for key in bc.RESULT_KEYS:
        assert key in result
    assert result["method"] == "bc" and result["env_id"] == "CartPole-v1" and result["seed"] == 0
    rows = list(csv.DictReader((out / "training.csv").open()))
    assert [list(r) for r in rows[:1]] == [["epoch", "train_loss", "val_loss"]]
    assert len(rows) == result["epochs"] == len(cartpole_run.history)
    assert float(rows[-1]["train_loss"]) < float(rows[0]["train_loss"])
    loaded = bc.load_bc_policy(out)
    obs = np.array([0.01, -0.2, 0.03, 0.3], dtype=np.float32)
    assert loaded.predict(obs)[0] == cartpole_run.predict(obs)[0]
    assert bc.load_bc_policy(out / "policy.pt").policy.config["hidden"] == [16, 16]
    assert not list(out.glob(".*tmp"))


def test_bc_is_deterministic(cartpole_data: Any) -> None:
    kwargs: dict[str, Any] = {"max_epochs": 2, "eval_episodes": 0, "progress": False}
    a = bc.train_bc(cartpole_data, "CartPole-v1", seed=3, **kwargs)
    b = bc.train_bc(cartpole_data, "CartPole-v1", seed=3, **kwargs)
    assert a.history == b.history
    c = bc.train_bc(cartpole_data, "CartPole-v1", seed=4, **kwargs)
    assert c.history != a.history


def test_dataset_argument_forms(cartpole_data: Any, minari_root: Path) -> None:
    by_id = bc.successful_pairs("test/cartpole-expert-v0", "CartPole-v1")
    folder = minari_root / "test" / "cartpole-expert-v0"
    by_path = bc.successful_pairs(folder, "CartPole-v1")
    by_data = bc.successful_pairs(str(folder / "data"), "CartPole-v1")
    assert by_id.steps == by_path.steps == by_data.steps == 3500
    np.testing.assert_array_equal(by_id.actions, by_path.actions)
    with pytest.raises(ValueError, match="no Minari dataset 'test/missing-v0'"):
        bc.successful_pairs("test/missing-v0", "CartPole-v1")
    with pytest.raises(ValueError, match="neither a Minari dataset folder nor the id"):
        bc.successful_pairs(minari_root, "CartPole-v1")
    with pytest.raises(TypeError, match="MinariDataset, a dataset id"):
        bc.successful_pairs(42, "CartPole-v1")
    with (
        pytest.raises(ValueError, match="action space"),
        pytest.warns(UserWarning, match="recorded on"),
    ):
        bc.successful_pairs(cartpole_data, "TIPS/ReacherFixedTarget-v0")


def test_no_successful_episode_is_a_clear_error(cartpole_data: Any) -> None:
    with pytest.raises(ValueError, match=r"episodes: 10, best normalised return: 1\.000"):
        bc.train_bc(cartpole_data, "CartPole-v1", success_threshold=1.5, progress=False)


def test_interrupted_training_leaves_a_readable_log_and_no_result(
    cartpole_data: Any, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def interrupt(*args: Any) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(bc, "_evaluate", interrupt)
    with pytest.raises(KeyboardInterrupt):
        bc.train_bc(cartpole_data, "CartPole-v1", out=tmp_path, max_epochs=2, progress=False)
    assert len(list(csv.DictReader((tmp_path / "training.csv").open()))) == 2
    assert not (tmp_path / "result.json").exists()
    assert not list(tmp_path.glob(".*tmp"))


def test_bc_on_reacher_beats_zero_torque(minari_root: Path) -> None:
    data = record_dataset(
        "test/reacher-expert-v0", "TIPS/ReacherFixedTarget-v0", ReacherExpert(), episodes=20,
        degraded={0, 5},
    )  # fmt: skip
    run = bc.train_bc(data, "TIPS/ReacherFixedTarget-v0", eval_episodes=5, progress=False)
    assert run.result["episodes_used"] == 18
    zero = presets.get("TIPS/ReacherFixedTarget-v0").return_range[0]  # zero torque's return
    assert run.result["eval_return_mean"] > zero + 1.0, run.result["eval_returns"]
    action = run.predict(np.zeros(10, dtype=np.float32))[0]
    assert action.shape == (2,) and np.all(np.abs(action) <= 1.0)
