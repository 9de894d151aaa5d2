"""A wrapper pickles (to a subprocess worker, say) and the copy goes on teaching."""

from __future__ import annotations

import pickle

import gymnasium as gym
import numpy as np
import pytest
import torch

from tips_gym import FeedbackSpace, TIPSWrapper
from tips_gym.feedback import NoFeedback

pytestmark = pytest.mark.filterwarnings("ignore:the feedback on:RuntimeWarning")

SMALL = {"n_exploration_steps": 40, "fdm_initial_updates": 5, "progress": False, "seed": 1}


class PushRight:
    """A picklable source: +1 on the pole's angular velocity every other step."""

    def __init__(self) -> None:
        self.steps = 0

    def reset(self, obs, info) -> None:
        self.steps = 0

    def __call__(self, obs, action, info) -> np.ndarray:
        self.steps += 1
        return np.array([self.steps % 2], dtype=np.int8)

    def close(self) -> None:
        pass


@pytest.mark.parametrize("selector", ["uniform", "gradient"])
def test_a_pickled_wrapper_round_trips_and_steps_like_the_original(selector: str) -> None:
    wrapper = TIPSWrapper(
        gym.make("CartPole-v1"), PushRight(), FeedbackSpace.from_indices([3]),
        selector=selector, **{"error_constant": 0.1, **SMALL},
    )  # fmt: skip
    obs, _ = wrapper.reset(seed=0)
    for _ in range(3):
        obs, *_ = wrapper.step(wrapper.predict(obs)[0])
    copy = pickle.loads(pickle.dumps(wrapper))
    assert copy is not wrapper and copy.config == wrapper.config
    assert len(copy.demonstrations) == len(wrapper.demonstrations) > 0
    for name, value in wrapper.policy.state_dict().items():
        torch.testing.assert_close(copy.policy.state_dict()[name], value)
    copy_obs = obs.copy()
    for _ in range(4):  # the same steps, with feedback, from the same state
        obs, _, _, _, info = wrapper.step(wrapper.predict(obs)[0])
        copy_obs, _, _, _, copy_info = copy.step(copy.predict(copy_obs)[0])
        np.testing.assert_array_equal(copy_obs, obs)
        assert copy_info["tips"]["substituted"] == info["tips"]["substituted"]
    assert copy.total_steps == wrapper.total_steps == 7


def test_a_wrapper_on_dict_observations_pickles() -> None:
    pytest.importorskip("gymnasium_robotics")
    from tips_gym import presets

    wrapper = presets.make_wrapper("FetchReach-v4", feedback=NoFeedback(3), **SMALL)
    obs, _ = wrapper.reset(seed=0)
    copy = pickle.loads(pickle.dumps(wrapper))
    np.testing.assert_array_equal(copy.predict(obs)[0], wrapper.predict(obs)[0])
    # Gymnasium-Robotics' envs pickle by their constructor arguments (EzPickle): the
    # copy's simulation starts anew, so its episode starts with a reset.
    obs, _ = copy.reset(seed=0)
    _, _, _, _, info = copy.step(copy.predict(obs)[0])
    assert info["tips"]["substituted"] is False
    wrapper.close()
    copy.close()


def test_feedback_spaces_from_indices_pickle_and_keep_their_layout() -> None:
    obs_space = gym.spaces.Dict({"b": gym.spaces.Box(0, 1, (2,)), "a": gym.spaces.Box(0, 1, (1,))})
    space = FeedbackSpace.from_indices([0, 2], observation_space=obs_space)
    copy = pickle.loads(pickle.dumps(space))
    batch = {"a": np.array([[0.1]]), "b": np.array([[0.2, 0.3]])}
    np.testing.assert_array_equal(copy(batch), space(batch))
    assert copy.names == space.names and copy.indices == space.indices
