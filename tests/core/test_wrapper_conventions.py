"""What the wrapper refuses up front, what it clips, and how it sits among other wrappers."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.wrappers import (
    AddRenderObservation,
    FlattenObservation,
    NormalizeObservation,
    RecordEpisodeStatistics,
)

from tips_gym import FeedbackSpace, TIPSWrapper
from tips_gym.core.spaces import MAX_OBSERVATION_SIZE
from tips_gym.feedback import NoFeedback

SMALL = {"n_exploration_steps": 30, "fdm_initial_updates": 2, "progress": False, "seed": 0}


def _cartpole(env: gym.Env | None = None, **kwargs) -> TIPSWrapper:
    env = env if env is not None else gym.make("CartPole-v1")
    return TIPSWrapper(
        env,
        NoFeedback(1),
        FeedbackSpace.from_indices([3]),
        **{"error_constant": 0.1, **SMALL, **kwargs},
    )


def test_image_observations_are_refused_up_front() -> None:
    env = AddRenderObservation(gym.make("CartPole-v1", render_mode="rgb_array"))
    with pytest.raises(ValueError, match="holds images; TIPS models a low-dimensional state"):
        TIPSWrapper(
            env, NoFeedback(1), FeedbackSpace.from_indices([3]), **{"error_constant": 0.1, **SMALL}
        )


def test_a_huge_box_is_refused_before_any_buffer_is_allocated() -> None:
    class Huge(gym.Env):
        observation_space = gym.spaces.Box(-1, 1, (MAX_OBSERVATION_SIZE + 1,), np.float32)
        action_space = gym.spaces.Discrete(2)

    with pytest.raises(ValueError, match=f"has {MAX_OBSERVATION_SIZE + 1} entries"):
        TIPSWrapper(
            Huge(),
            NoFeedback(1),
            FeedbackSpace.from_indices([0]),
            **{"error_constant": 0.1, **SMALL},
        )


@pytest.mark.skipif(torch.cuda.is_available(), reason="CUDA is available here")
def test_cuda_without_cuda_says_that_cuda_is_not_available() -> None:
    with pytest.raises(ValueError, match=r"CUDA is not available.*use device='cpu'"):
        _cartpole(device="cuda")


def test_an_agent_action_outside_the_box_is_clipped_executed_and_stored_clipped() -> None:
    env = gym.make("Pendulum-v1")  # Box(-2, 2)
    wrapper = TIPSWrapper(
        env, NoFeedback(1), FeedbackSpace.from_indices([2]), **{"error_constant": 0.1, **SMALL}
    )
    wrapper.reset(seed=0)
    before = len(wrapper.experience)
    _, _, _, _, info = wrapper.step(np.array([5.0], dtype=np.float32))
    np.testing.assert_array_equal(info["tips"]["action"], [2.0])
    assert len(wrapper.experience) == before + 1
    np.testing.assert_array_equal(wrapper.experience.all().actions[-1], [2.0])
    _, _, _, _, info = wrapper.step(np.array([-0.5], dtype=np.float32))  # inside: unchanged
    np.testing.assert_array_equal(info["tips"]["action"], [-0.5])


def test_predict_through_an_outer_wrapper_is_reached_with_get_wrapper_attr() -> None:
    env = RecordEpisodeStatistics(_cartpole())
    obs, _ = env.reset(seed=0)
    with pytest.raises(AttributeError):
        env.predict  # noqa: B018  (Gymnasium 1.x wrappers forward no attributes)
    predict = env.get_wrapper_attr("predict")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        obs, *_ = env.step(predict(obs)[0])
        env.step(predict(obs)[0])


def test_an_inner_record_episode_statistics_counts_the_exploration_episodes_too() -> None:
    inner = RecordEpisodeStatistics(gym.make("CartPole-v1"))
    wrapper = _cartpole(inner, n_exploration_steps=100)
    wrapper.learn_model()
    explored = inner.episode_count
    assert explored >= 1  # 100 random CartPole steps end several episodes
    obs, _ = wrapper.reset(seed=0)
    done = False
    while not done:
        obs, _, terminated, truncated, _ = wrapper.step(wrapper.predict(obs)[0])
        done = terminated or truncated
    assert inner.episode_count == explored + 1 and wrapper.episodes == 1


def test_flatten_observation_outside_a_dict_wrapper_then_predict_works() -> None:
    obs_space = gym.spaces.Dict(
        {"a": gym.spaces.Box(-1, 1, (2,)), "b": gym.spaces.Box(-1, 1, (1,))}
    )

    class DictEnv(gym.Env):
        observation_space = obs_space
        action_space = gym.spaces.Box(-1, 1, (1,), np.float32)

        def reset(self, *, seed=None, options=None):
            super().reset(seed=seed)
            return self.observation_space.sample(), {}

        def step(self, action):
            return self.observation_space.sample(), 0.0, False, False, {}

    env = FlattenObservation(
        TIPSWrapper(
            DictEnv(),
            NoFeedback(1),
            FeedbackSpace.from_indices([0]),
            **{"error_constant": 0.1, **SMALL},
        )
    )
    obs, _ = env.reset(seed=0)
    assert obs.shape == (3,)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        action, _ = env.get_wrapper_attr("predict")(obs)
    assert action.shape == (1,)
    with pytest.raises(ValueError, match=r"observation of shape \(2,\)"):
        env.get_wrapper_attr("predict")(obs[:2])


def test_normalize_observation_outside_then_predict_warns_once() -> None:
    env = NormalizeObservation(_cartpole())
    obs, _ = env.reset(seed=0)
    predict = env.get_wrapper_attr("predict")
    with pytest.warns(RuntimeWarning, match="put such wrappers inside"):
        obs, *_ = env.step(predict(obs)[0])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        predict(obs)  # once is enough


def test_predicting_on_another_env_during_an_episode_is_silent() -> None:
    wrapper = _cartpole()
    other = gym.make("CartPole-v1")
    obs, _ = wrapper.reset(seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        other_obs, _ = other.reset(seed=5)  # an evaluation between two steps of an episode
        for _ in range(5):
            other_obs, *_ = other.step(wrapper.predict(other_obs)[0])
        obs, *_ = wrapper.step(wrapper.predict(obs)[0])
    with pytest.warns(RuntimeWarning, match="step\\(\\) follows a predict\\(\\)"):
        wrapper.step(wrapper.predict(other_obs)[0])  # stepping on another env's prediction


def test_record_video_outside_writes_the_taught_episodes(tmp_path) -> None:
    pytest.importorskip("moviepy", reason="moviepy: pip install 'tips_gym[video]'")
    from gymnasium.wrappers import RecordVideo

    tips = _cartpole(gym.make("CartPole-v1", render_mode="rgb_array"))
    env = RecordVideo(tips, str(tmp_path / "videos"), episode_trigger=lambda episode: True)
    predict = env.get_wrapper_attr("predict")
    obs, _ = env.reset(seed=0)
    for _ in range(5):
        obs, *_ = env.step(predict(obs)[0])
    env.close()  # ends the open recording
    videos = list((tmp_path / "videos").glob("*.mp4"))
    assert len(videos) == 1 and videos[0].stat().st_size > 1000
