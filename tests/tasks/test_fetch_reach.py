"""The FetchReach-v4 preset: feedback space, expert, look-ahead (Gymnasium-Robotics)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from tips_gym import presets
from tips_gym.core.selection import torch_coordinates
from tips_gym.core.spaces import batch_unflatten
from tips_gym.tasks.fetch_reach import GRIPPER_INDICES, FetchLookahead, FetchReachExpert, space

pytestmark = pytest.mark.simulator


def make_env():
    pytest.importorskip("gymnasium_robotics")
    try:
        return presets.get("FetchReach-v4").make_env()
    except AssertionError as exc:  # gymnasium-robotics 1.4.2 with MuJoCo >= 3.4 (joint types)
        pytest.skip(f"gymnasium-robotics cannot build FetchReach with this MuJoCo: {exc!r}")


def test_preset_is_registered_for_the_robotics_id():
    assert "FetchReach-v4" in presets.names()
    preset = presets.get("FetchReach-v4")
    assert preset.env_id == "FetchReach-v4" and preset.lookahead is FetchLookahead
    assert space().names == ("gripper_x", "gripper_y", "gripper_z")


def test_expert_steers_toward_the_goal_and_leaves_the_fingers():
    obs = {"observation": np.r_[1.0, 1.0, 0.5, np.zeros(7)], "desired_goal": np.r_[1.2, 1.0, 0.49]}
    action = FetchReachExpert()(obs)
    assert action.shape == (4,) and action[3] == 0
    assert action[0] == 1.0 and action[1] == 0 and -1 < action[2] < 0


def test_space_reads_the_gripper_from_the_flat_dict_observation():
    env = make_env()
    obs, _ = env.reset(seed=0)
    flat = np.asarray(gym.spaces.flatten(env.observation_space, obs))
    np.testing.assert_allclose(flat[list(GRIPPER_INDICES)], obs["observation"][:3])
    raw = {key: value[None] for key, value in obs.items()}  # the teacher's view
    np.testing.assert_allclose(space()(raw)[0], obs["observation"][:3])
    unflat = batch_unflatten(env.observation_space, flat[None])  # the wrapper's view
    np.testing.assert_allclose(space()(unflat)[0], obs["observation"][:3])
    assert torch_coordinates(env.observation_space, space()) is not None


def test_lookahead_predicts_the_step_and_leaves_the_env_unchanged():
    env = make_env()
    obs, _ = env.reset(seed=0)
    look = FetchLookahead(env)
    action = np.array([1.0, -0.5, 0.0, 0.0], np.float32)
    first, second = look(action), look(action)
    np.testing.assert_array_equal(first["observation"], second["observation"])
    stepped, *_ = env.step(action)
    np.testing.assert_allclose(first["observation"], stepped["observation"], atol=1e-9)
    assert first["observation"][0] > obs["observation"][0]  # moved toward +x


def test_wrapper_runs_on_fetch_reach_with_the_gradient_selector():
    env = make_env()
    env.close()
    wrapper = presets.make_wrapper(
        "FetchReach-v4", "expert", seed=0, progress=False, selector="gradient",
        n_exploration_steps=60, fdm_initial_updates=10,
    )  # fmt: skip
    obs, _ = wrapper.reset(seed=0)
    for _ in range(5):
        obs, _, _, _, info = wrapper.step(wrapper.predict(obs)[0])
    assert info["tips"]["action"].shape == (4,)
    assert len(wrapper.demonstrations) > 0
