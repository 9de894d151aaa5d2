"""``predict``: Stable-Baselines3's signature, and observations checked against the space."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from tips_gym import FeedbackSpace, TIPSWrapper
from tips_gym.core.observations import observation_rows
from tips_gym.feedback import NoFeedback
from tips_gym.tasks.evaluation import evaluate_policy


@pytest.fixture(scope="module")
def cartpole() -> TIPSWrapper:
    wrapper = TIPSWrapper(
        gym.make("CartPole-v1"),
        NoFeedback(1),
        FeedbackSpace.from_indices([3]),
        n_exploration_steps=50,
        fdm_initial_updates=5,
        seed=0,
        progress=False,
        error_constant=0.1,
    )
    wrapper.reset(seed=0)
    return wrapper


def test_predict_returns_action_and_state(cartpole: TIPSWrapper) -> None:
    obs = np.zeros(4, np.float32)
    action, state = cartpole.predict(obs)
    assert action in (0, 1) and isinstance(action, int) and state is None
    marker = object()
    assert cartpole.predict(obs, state=marker, episode_start=np.ones(1, bool))[1] is marker


def test_predict_of_a_batch_gives_one_action_per_row(cartpole: TIPSWrapper) -> None:
    batch = np.random.default_rng(0).normal(size=(5, 4)).astype(np.float32)
    actions, _ = cartpole.predict(batch)
    assert actions.shape == (5,)
    assert actions.tolist() == [cartpole.predict(row)[0] for row in batch]


@pytest.mark.parametrize(
    ("obs", "error", "match"),
    [
        (None, TypeError, r"numbers of shape \(4,\).*got None"),
        ("left", TypeError, r"got 'left'"),
        (0.0, ValueError, r"shape \(4,\).*got 0\.0 of shape \(\)"),
        (np.zeros(3), ValueError, r"of shape \(3,\)"),
        (np.zeros((2, 5)), ValueError, r"of shape \(2, 5\)"),
        ([0.0, np.nan, 0.0, 0.0], ValueError, r"finite.*nan"),
        ([0.0, np.inf, 0.0, 0.0], ValueError, r"finite.*inf"),
    ],
)
def test_predict_refuses_what_is_no_observation(
    cartpole: TIPSWrapper, obs: object, error: type[Exception], match: str
) -> None:
    with pytest.raises(error, match=match):
        cartpole.predict(obs)


def test_stable_baselines3_evaluate_policy_runs_the_wrapper(cartpole: TIPSWrapper) -> None:
    sb3 = pytest.importorskip("stable_baselines3", reason="stable-baselines3 (the baselines extra)")
    from stable_baselines3.common.evaluation import evaluate_policy as sb3_evaluate
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    vec = DummyVecEnv([lambda: Monitor(gym.make("CartPole-v1"))])
    vec.seed(5)
    rewards, lengths = sb3_evaluate(cartpole, vec, n_eval_episodes=1, return_episode_rewards=True)
    ours = evaluate_policy(cartpole, "CartPole-v1", episodes=1, seed=5)
    assert rewards == ours["returns"] and lengths[0] == ours["returns"][0] > 0
    assert sb3.__version__


def test_dict_observations_are_checked_per_key() -> None:
    space = spaces.Dict({"a": spaces.Box(-1.0, 1.0, (2,)), "b": spaces.Box(-1.0, 1.0, (1,))})
    rows, batched = observation_rows(space, {"a": np.zeros(2), "b": np.zeros(1)})
    assert not batched and set(rows[0]) == {"a", "b"}
    rows, batched = observation_rows(space, {"a": np.zeros((3, 2)), "b": np.zeros((3, 1))})
    assert batched and len(rows) == 3 and rows[2]["a"].shape == (2,)
    rows, batched = observation_rows(space, np.zeros(3))  # flattened (FlattenObservation)
    assert not batched and len(rows) == 1
    with pytest.raises(ValueError, match="neither a dict with keys"):
        observation_rows(space, np.zeros(4))
    with pytest.raises(TypeError, match="a dict with keys"):
        observation_rows(space, None)
    with pytest.raises(ValueError, match=r"lacks the key\(s\) \['b'\]"):
        observation_rows(space, {"a": np.zeros(2)})
    with pytest.raises(ValueError, match="same size"):
        observation_rows(space, {"a": np.zeros((3, 2)), "b": np.zeros(1)})
