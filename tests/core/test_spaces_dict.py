"""Dict observations: an index means the same entry to the wrapper and to a teacher."""

from __future__ import annotations

from collections import OrderedDict

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from tips_gym import FeedbackSpace, TIPSWrapper
from tips_gym.core.spaces import batch_of_one
from tips_gym.feedback import NoFeedback

SMALL = {"n_exploration_steps": 30, "fdm_initial_updates": 2, "progress": False, "seed": 0}


def test_indices_count_in_gymnasiums_flattening_order_on_a_raw_dict() -> None:
    obs_space = spaces.Dict({"pos": spaces.Box(-1, 1, (2,)), "goal": spaces.Box(-1, 1, (1,))})
    obs = {"pos": np.array([0.1, 0.2]), "goal": np.array([0.9])}  # the env's key order
    flat = spaces.flatten(obs_space, obs)  # goal first: Gymnasium sorts the keys
    space = FeedbackSpace.from_indices([0, 1, 2])
    np.testing.assert_allclose(space(batch_of_one(obs))[0], flat, rtol=1e-6)


def test_a_dict_space_that_keeps_its_own_order_binds_the_indices_to_it() -> None:
    obs_space = spaces.Dict(OrderedDict(pos=spaces.Box(-1, 1, (2,)), goal=spaces.Box(-1, 1, (1,))))
    obs = {"goal": np.array([0.9]), "pos": np.array([0.1, 0.2])}
    space = FeedbackSpace.from_indices([0], observation_space=obs_space)
    assert space(batch_of_one(obs))[0, 0] == pytest.approx(spaces.flatten(obs_space, obs)[0])
    assert space(batch_of_one(obs))[0, 0] == pytest.approx(0.1)  # "pos" first, as declared
    other = spaces.Dict({"pos": spaces.Box(-1, 1, (2,)), "goal": spaces.Box(-1, 1, (1,))})
    with pytest.raises(ValueError, match="one FeedbackSpace per observation layout"):
        space.validate(other, other.sample())


def test_a_batch_missing_an_entry_is_refused_by_name() -> None:
    space = FeedbackSpace.from_indices([0])
    space.validate(
        spaces.Dict({"a": spaces.Box(0, 1, (1,)), "b": spaces.Box(0, 1, (1,))}),
        {"a": np.zeros(1, np.float32), "b": np.zeros(1, np.float32)},
    )
    with pytest.raises(KeyError, match=r"no entries \['b'\]"):
        space({"a": np.zeros((1, 1))})


@pytest.mark.simulator
@pytest.mark.parametrize("env_id", ["FetchPush-v4", "FetchReach-v4"])
def test_teacher_and_wrapper_see_the_same_numbers_on_fetch(env_id: str) -> None:
    gymnasium_robotics = pytest.importorskip("gymnasium_robotics")
    gym.register_envs(gymnasium_robotics)
    space = FeedbackSpace.from_indices([0, 1, 2])
    wrapper = TIPSWrapper(
        gym.make(env_id), NoFeedback(3), space, **{"error_constant": 0.1, **SMALL}
    )
    obs, _ = wrapper.reset(seed=0)
    for _ in range(3):
        teacher_sees = space(batch_of_one(obs))  # as the simulated teachers call it
        realiser = wrapper.realiser
        wrapper_sees = realiser.coordinates(realiser.flatten(obs)[None])
        np.testing.assert_allclose(teacher_sees, wrapper_sees, rtol=1e-6)
        np.testing.assert_allclose(teacher_sees[0], obs["achieved_goal"], rtol=1e-6)
        obs, *_ = wrapper.step(wrapper.predict(obs)[0])
    wrapper.close()
