"""TIPS/IiwaReach-v0: seven joints, a 3-D target, its expert, look-ahead and preset."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from tips_gym import presets

pytestmark = pytest.mark.simulator


@pytest.fixture(scope="module")
def env():
    pytest.importorskip("robosuite")
    try:
        made = gym.make("TIPS/IiwaReach-v0")
    except AssertionError as exc:  # robosuite 1.5.2 with MuJoCo >= 3.4 (joint types)
        pytest.skip(f"robosuite cannot build the iiwa with this MuJoCo: {exc!r}")
    yield made
    made.close()


def test_spaces_and_seeded_targets(env):
    assert env.action_space.shape == (7,) and env.observation_space.shape == (23,)
    first, _ = env.reset(seed=3)
    again, _ = env.reset(seed=3)
    other, _ = env.reset(seed=4)
    np.testing.assert_array_equal(first, again)
    assert not np.allclose(first[17:20], other[17:20])  # the target is drawn per reset
    assert env.observation_space.contains(first)
    np.testing.assert_allclose(first[20:23], first[17:20] - first[14:17], atol=1e-6)


def test_all_seven_joints_move(env):
    env.reset(seed=0)
    before = env.unwrapped.task.joint_positions()
    for _ in range(3):
        env.step(np.ones(7, np.float32))
    assert np.all(env.unwrapped.task.joint_positions() - before > 0.01)


def test_expert_reaches_the_target(env):
    expert = presets.get("TIPS/IiwaReach-v0").expert(env)
    for seed in range(3):
        obs, _ = env.reset(seed=seed)
        for _ in range(100):
            obs, reward, terminated, truncated, info = env.step(expert(obs))
            if terminated or truncated:
                break
        assert terminated and info["is_success"] and info["distance"] < 0.05
        assert reward == pytest.approx(-info["distance"])


def test_lookahead_is_exact(env):
    obs, _ = env.reset(seed=0)
    action = np.linspace(-1, 1, 7).astype(np.float32)
    ahead = env.unwrapped.lookahead(action)
    stepped, *_ = env.step(action)
    np.testing.assert_array_equal(ahead, stepped)
