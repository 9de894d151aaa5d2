"""Checks shared by every TIPS/ robot env, and the iiwa base's velocity tracking."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("robosuite")

import tips_gym  # noqa: F401  (registers the TIPS/... ids)

pytestmark = pytest.mark.simulator

ROBOT_ENV_IDS = [
    "TIPS/IiwaLaserDrawing-v0",
    "TIPS/IiwaFishing-v0",
]


@pytest.fixture(scope="module", params=ROBOT_ENV_IDS)
def env(request: pytest.FixtureRequest) -> Any:
    env = gym.make(request.param, render_mode="rgb_array")
    yield env
    env.close()


def _rollout(env: Any, seed: int, steps: int) -> tuple[np.ndarray, np.ndarray]:
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    observations, rewards = [obs], []
    for _ in range(steps):
        obs, reward, terminated, truncated, _ = env.step(env.action_space.sample())
        observations.append(obs)
        rewards.append(reward)
        if terminated or truncated:
            break
    return np.array(observations), np.array(rewards)


def _random_action(env: Any, rng: np.random.Generator) -> np.ndarray:
    space = env.action_space
    return rng.uniform(space.low, space.high).astype(np.float32)


def test_check_env_passes(env: Any, offscreen_gl: None) -> None:
    from gymnasium.utils.env_checker import check_env

    check_env(env.unwrapped, skip_render_check=False)


def test_same_seed_same_trajectory_and_other_seed_differs(env: Any) -> None:
    first, rewards_1 = _rollout(env, seed=5, steps=15)
    second, rewards_2 = _rollout(env, seed=5, steps=15)
    other, _ = _rollout(env, seed=6, steps=15)
    np.testing.assert_array_equal(first, second)
    np.testing.assert_array_equal(rewards_1, rewards_2)
    assert not np.array_equal(first[0], other[0]), "the initial state should depend on the seed"


def test_observations_finite_and_inside_space_for_a_whole_episode(env: Any) -> None:
    obs, _ = env.reset(seed=1)
    env.action_space.seed(1)
    steps, truncated, terminated = 0, False, False
    while not (terminated or truncated):
        assert obs.dtype == np.float32 and np.isfinite(obs).all()
        assert env.observation_space.contains(obs), obs
        obs, _, terminated, truncated, _ = env.step(env.action_space.sample())
        steps += 1
    assert truncated and steps == env.unwrapped.task.horizon


def test_frames_have_the_declared_size(env: Any, offscreen_gl: None) -> None:
    env.reset(seed=0)
    env.step(env.action_space.sample())
    frame = env.render()
    unwrapped = env.unwrapped
    assert frame.shape == (unwrapped.height, unwrapped.width, 3) and frame.dtype == np.uint8
    assert frame.std() > 5, "the frame should show a scene, not one colour"


def test_lookahead_restores_the_state_exactly(env: Any) -> None:
    unwrapped = env.unwrapped
    env.reset(seed=2)
    rng = np.random.default_rng(0)
    for _ in range(5):
        env.step(_random_action(env, rng))
    action = _random_action(env, rng)
    predicted = unwrapped.lookahead(action)
    for _ in range(3):  # repeated look-aheads change nothing either
        unwrapped.lookahead(_random_action(env, rng))
    obs, reward, _, _, info = env.step(action)
    np.testing.assert_array_equal(predicted, obs)

    # The same step, from a fresh rollout without any look-ahead.
    env.reset(seed=2)
    rng = np.random.default_rng(0)
    for _ in range(5):
        env.step(_random_action(env, rng))
    obs_plain, reward_plain, _, _, info_plain = env.step(action)
    np.testing.assert_array_equal(obs, obs_plain)
    assert reward == reward_plain


def test_seeded_reset_does_not_touch_the_global_numpy_rng(env: Any) -> None:
    np.random.seed(123)  # noqa: NPY002  (the global RNG is what is checked)
    expected = np.random.random()  # noqa: NPY002
    np.random.seed(123)  # noqa: NPY002  (the global RNG is what is checked)
    env.reset(seed=9)
    env.step(env.action_space.sample())
    assert np.random.random() == expected  # noqa: NPY002


def test_velocity_command_is_tracked_by_the_iiwa_base() -> None:
    from tips_gym.tasks.adapter import RobosuiteEnv
    from tips_gym.tasks.iiwa import IiwaPlanarJointEnv

    speed = 0.5
    env = RobosuiteEnv(IiwaPlanarJointEnv, {"moved_joints": (1, 3), "max_joint_speed": 1.0})
    try:
        env.reset(seed=0)
        held = env.unwrapped.task.joint_positions()[[0, 2, 4, 5, 6]]
        previous = env.task.moved_joint_positions()
        measured = []
        for step in range(12):
            sign = 1.0 if step < 6 else -1.0
            env.step(np.array([sign * speed, sign * speed], np.float32))
            now = env.task.moved_joint_positions()
            measured.append((now - previous) * env.task.control_freq)
            previous = now
        measured = np.array(measured)
        commanded = np.array([[1.0, 1.0]] * 6 + [[-1.0, -1.0]] * 6) * speed
        # After two steps of lag the mean velocity over a step is within 5 % of the command.
        for start in (3, 9):
            np.testing.assert_allclose(
                measured[start : start + 3], commanded[start : start + 3], rtol=0.05
            )
        # The first step already moves the right way.
        assert (np.sign(measured[0]) == np.sign(commanded[0])).all()
        # The other joints hold their positions.
        drift = np.abs(env.task.joint_positions()[[0, 2, 4, 5, 6]] - held).max()
        assert drift < 1e-3
    finally:
        env.close()
