"""GAIL: files of a short run, the discriminator, and that PPO learns from its reward."""

from __future__ import annotations

import builtins
import csv
import json
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch

pytest.importorskip("stable_baselines3")

from test_bc import record_dataset

from tips_gym.baselines import bc, gail
from tips_gym.tasks.experts import CartPoleExpert


@pytest.fixture(scope="module")
def minari_root(tmp_path_factory: pytest.TempPathFactory) -> Any:
    root = tmp_path_factory.mktemp("minari")
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("MINARI_DATASETS_PATH", str(root))
        yield root


@pytest.fixture(scope="module")
def cartpole_data(minari_root: Path) -> Any:
    expert = CartPoleExpert(gym.make("CartPole-v1"))
    return record_dataset("test/cartpole-gail-v0", "CartPole-v1", expert, episodes=6, degraded={2})


@pytest.fixture(scope="module")
def short_run(cartpole_data: Any, tmp_path_factory: pytest.TempPathFactory) -> gail.GAILResult:
    out = tmp_path_factory.mktemp("gail") / "cartpole"
    return gail.train_gail(
        cartpole_data, "CartPole-v1", out=out, total_timesteps=20_000, eval_episodes=2,
        progress=False,
    )  # fmt: skip


def test_short_run_writes_its_files(short_run: gail.GAILResult) -> None:
    out = short_run.out
    assert out is not None
    assert {p.name for p in out.iterdir()} == {
        "policy.zip", "discriminator.pt", "training.csv", "result.json",
    }  # fmt: skip
    result = json.loads((out / "result.json").read_text())
    for key in (*bc.RESULT_KEYS, "total_timesteps"):
        assert key in result, key
    assert result["method"] == "gail" and result["env_id"] == "CartPole-v1"
    assert result["episodes_in_dataset"] == 6 and result["episodes_used"] == 5
    assert result["steps_used"] == 2500
    assert result["total_timesteps"] >= 20_000 and len(result["eval_returns"]) == 2
    assert result["discriminator_hidden"] == [16, 16]  # the CartPole FDM's sizes
    rows = list(csv.DictReader((out / "training.csv").open()))
    assert list(rows[0]) == gail.TRAINING_FIELDS
    assert len(rows) == len(short_run.history) == 20  # 8 envs x 128 steps a rollout
    assert int(rows[-1]["timesteps"]) == result["total_timesteps"]
    policy = gail.load_gail_policy(out)
    obs = np.array([0.0, 0.1, -0.02, 0.0], dtype=np.float32)
    assert policy.predict(obs)[0] == short_run.predict(obs)[0] in (0, 1)
    loaded = gail.load_discriminator(out)
    pairs = (np.tile(obs, (2, 1)), np.array([[0.0], [1.0]], dtype=np.float32))
    np.testing.assert_allclose(
        loaded.reward(*pairs), short_run.discriminator.reward(*pairs), rtol=1e-6
    )


def test_discriminator_separates_expert_from_random_actions(
    short_run: gail.GAILResult, cartpole_data: Any
) -> None:
    """Expert pairs against the pairs of a uniformly random policy, on held-out seeds."""
    demos = bc.successful_pairs(cartpole_data, "CartPole-v1")
    env = gym.make("CartPole-v1")
    env.action_space.seed(0)
    obs_rows, actions = [], []
    for episode in range(40):
        obs, _ = env.reset(seed=500 + episode)
        done = False
        while not done:
            action = env.action_space.sample()
            obs_rows.append(obs)
            actions.append([action])
            obs, _, terminated, truncated, _ = env.step(action)
            done = terminated or truncated
    d = short_run.discriminator
    expert = d.probability(demos.observations, demos.actions)
    random = d.probability(np.asarray(obs_rows), np.asarray(actions, dtype=np.float32))
    accuracy = (np.mean(expert > 0.5) + np.mean(random < 0.5)) / 2
    assert accuracy > 0.6, accuracy
    assert np.mean(expert) > np.mean(random) + 0.1


def test_reward_functions() -> None:
    logits = torch.tensor([-3.0, 0.0, 2.0, 50.0])
    d = torch.sigmoid(logits.clamp(-10, 10))
    np.testing.assert_allclose(gail.gail_reward(logits, "positive"), -torch.log(1 - d), rtol=1e-4)
    np.testing.assert_allclose(
        gail.gail_reward(logits, "logit"), torch.log(d) - torch.log(1 - d), rtol=1e-4
    )
    assert bool((gail.gail_reward(logits, "positive") > 0).all())
    with pytest.raises(ValueError, match="reward must be one of"):
        gail.gail_reward(logits, "env")


def test_ppo_learns_from_the_discriminator_reward_not_the_env_reward(cartpole_data: Any) -> None:
    """The rollout buffer PPO updates on holds D's rewards, and GAE is computed from them."""
    from stable_baselines3.common.callbacks import BaseCallback

    demos = bc.successful_pairs(cartpole_data, "CartPole-v1")
    model, disc, trainer, settings = gail.build_gail(demos, "CartPole-v1", seed=1)
    seen: list[tuple[np.ndarray, ...]] = []

    class Check(BaseCallback):  # runs before the GAIL callback updates D
        def _on_step(self) -> bool:
            return True

        def _on_rollout_end(self) -> None:
            buf = self.model.rollout_buffer
            obs = buf.observations.reshape(-1, 4)
            expected = disc.reward(obs, buf.actions.reshape(-1, 1)).reshape(buf.rewards.shape)
            last_values = self.locals["values"].numpy().reshape(-1)
            seen.append(
                (buf.rewards.copy(), expected, buf.advantages.copy(), gae(buf, last_values))
            )

    def gae(buf: Any, last_values: np.ndarray) -> np.ndarray:
        gamma, lam = model.gamma, model.gae_lambda
        advantages, running = np.zeros_like(buf.rewards), 0.0
        for t in reversed(range(buf.buffer_size)):
            if t == buf.buffer_size - 1:
                nonterminal, next_values = 1.0 - model._last_episode_starts, last_values
            else:
                nonterminal, next_values = 1.0 - buf.episode_starts[t + 1], buf.values[t + 1]
            delta = buf.rewards[t] + gamma * next_values * nonterminal - buf.values[t]
            running = delta + gamma * lam * nonterminal * running
            advantages[t] = running
        return advantages

    from stable_baselines3.common.callbacks import CallbackList

    callback = gail._make_callback(trainer, lambda row: None, 2048, False, "")
    model.learn(total_timesteps=2048, callback=CallbackList([Check(), callback]))
    assert len(seen) == 2 and len(callback.history) == 2
    rewards, expected, advantages, recomputed = seen[1]  # rewards of the D trained once
    # Every step's reward is D's (plus gamma V(s_T) at time-limit truncations: none here).
    np.testing.assert_allclose(rewards, expected, rtol=1e-5, atol=1e-6)
    assert not np.allclose(rewards, 1.0)  # CartPole's own reward is 1 every step
    # PPO's advantages are GAE over exactly these rewards.
    np.testing.assert_allclose(advantages, recomputed, rtol=1e-4, atol=1e-4)
    assert settings["reward"] == "positive" and bool((rewards > 0).all())


def test_missing_stable_baselines3_is_a_clear_error(
    cartpole_data: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    real_import = builtins.__import__

    def no_sb3(name: str, *args: Any, **kwargs: Any) -> Any:
        if name == "stable_baselines3" or name.startswith("stable_baselines3."):
            raise ImportError(f"No module named {name!r}")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_sb3)
    with pytest.raises(ImportError, match=r"pip install 'tips_gym\[baselines\]'"):
        gail.train_gail(cartpole_data, "CartPole-v1", total_timesteps=10, progress=False)


def test_gail_rejects_a_dataset_without_successes(cartpole_data: Any) -> None:
    with pytest.raises(ValueError, match="episodes: 6"):
        gail.train_gail(cartpole_data, "CartPole-v1", success_threshold=2.0, progress=False)


def test_gail_writes_nothing_to_the_temp_folder_and_its_bar_has_a_total(
    cartpole_data: Any,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """SB3's default logger makes an SB3-<date> folder in the temp folder at every learn."""
    import tempfile

    temp = tmp_path / "temp"
    temp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(temp))
    gail.train_gail(cartpole_data, "CartPole-v1", total_timesteps=1024, eval_episodes=0)
    assert list(temp.iterdir()) == []
    # stderr is not a terminal here: the bar's summary line, with its total
    last = capsys.readouterr().err.strip().splitlines()[-1]
    assert last.startswith("GAIL CartPole-v1: 100%") and "1024/1024" in last, last


def test_gail_logs_ppo_and_the_discriminator_into_a_tensorboard_subfolder(
    cartpole_data: Any, tmp_path: Path
) -> None:
    pytest.importorskip("tensorboard", reason="tensorboard: pip install 'tips_gym[tensorboard]'")
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    tb = tmp_path / "tb"
    for steps in (1024, 2048):  # two runs of one name: two TensorBoard runs
        gail.train_gail(
            cartpole_data, "CartPole-v1", total_timesteps=steps, eval_episodes=0, progress=False,
            tensorboard=tb,
        )  # fmt: skip
    assert sorted(p.name for p in tb.iterdir()) == ["gail_1", "gail_2"]
    events = EventAccumulator(str(tb / "gail_2"))
    events.Reload()
    tags = set(events.Tags()["scalars"])
    assert {"gail/disc_loss", "train/policy_gradient_loss", "time/fps"} <= tags, sorted(tags)
    # a rollout of 8 envs x 128 steps; PPO's losses are written with the next rollout's
    assert [e.step for e in events.Scalars("gail/disc_loss")] == [1024, 2048]


def test_imitate_refuses_tensorboard_for_bc(capsys: pytest.CaptureFixture[str]) -> None:
    from tips_gym.cli.main import main

    with pytest.raises(SystemExit) as exit_:
        main(["imitate", "x", "--env", "CartPole-v1", "--out", "y", "--tensorboard", "tb"])
    assert exit_.value.code == 2
    assert "--tensorboard is for --method gail" in capsys.readouterr().err
