"""Tests of ``TIPS/IiwaFishing-v0``: the env, its physics (a thread that swings and goes
slack), success, the scripted expert, the look-ahead and the preset."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("robosuite")

import tips_gym  # noqa: F401  (registers the TIPS/... ids)
from tips_gym import presets
from tips_gym.tasks import fishing
from tips_gym.tasks.fishing import FishingExpert, IiwaFishingEnv

pytestmark = pytest.mark.simulator

ENV_ID = "TIPS/IiwaFishing-v0"


@pytest.fixture(scope="module")
def env() -> Iterator[IiwaFishingEnv]:
    made = IiwaFishingEnv()
    yield made
    made.close()


def _rollout(env: gym.Env[Any, Any], seed: int, steps: int) -> np.ndarray:
    obs, _ = env.reset(seed=seed)
    actions = np.random.default_rng(seed).uniform(-1, 1, (steps, 2)).astype(np.float32)
    out = [obs]
    for action in actions:
        obs, *_ = env.step(action)
        out.append(obs)
    return np.array(out)


def test_check_env_passes() -> None:
    from gymnasium.utils.env_checker import check_env

    made = gym.make(ENV_ID)
    try:
        check_env(made.unwrapped, skip_render_check=True)
    finally:
        made.close()


def test_spaces_and_episode_length(env: IiwaFishingEnv) -> None:
    assert env.observation_space.shape == (len(fishing.OBS_NAMES),)
    assert env.observation_space.dtype == np.float32
    assert env.action_space.shape == (2,)
    assert env.task.control_freq == 10
    assert env.task.horizon == 300
    assert gym.spec(ENV_ID).entry_point == "tips_gym.tasks.fishing:IiwaFishingEnv"


def test_same_seed_same_trajectory_and_seeds_differ(env: IiwaFishingEnv) -> None:
    first = _rollout(env, seed=3, steps=15)
    second = _rollout(env, seed=3, steps=15)
    other = _rollout(env, seed=4, steps=15)
    np.testing.assert_array_equal(first, second)
    assert not np.array_equal(first[0], other[0])  # the start is randomised


def test_observations_finite_and_inside_the_space(env: IiwaFishingEnv) -> None:
    for seed in (0, 1):
        observations = _rollout(env, seed=seed, steps=60)
        assert np.isfinite(observations).all()
        assert all(env.observation_space.contains(obs) for obs in observations)


def test_observation_reports_joints_ball_and_end_effector(env: IiwaFishingEnv) -> None:
    obs, _ = env.reset(seed=0)
    task = env.task
    np.testing.assert_allclose(obs[0:2], task.moved_joint_positions(), atol=1e-6)
    np.testing.assert_allclose(obs[4:6], task.ball_xz(), atol=1e-6)
    np.testing.assert_allclose(obs[8:10], task.eef_xz(), atol=1e-6)
    # at the start the ball hangs still, one thread length below the tool
    np.testing.assert_allclose(obs[4], obs[8], atol=1e-6)
    np.testing.assert_allclose(obs[9] - obs[5], fishing.THREAD_LENGTH, atol=1e-6)


def test_start_geometry_follows_the_issue(env: IiwaFishingEnv) -> None:
    assert fishing.CUP_INNER_WIDTH <= 3 * (2 * fishing.BALL_RADIUS) + 1e-12
    for seed in range(5):
        obs, _ = env.reset(seed=seed)
        assert fishing.CUP_X - obs[4] >= 0.30  # the cup is at least 30 cm away in x
        assert obs[5] - fishing.BALL_RADIUS > fishing.CUP_RIM  # the ball hangs above the rim


def test_render_returns_frames_of_the_declared_size(offscreen_gl: None) -> None:
    made = gym.make(ENV_ID, render_mode="rgb_array", width=96, height=64)
    try:
        made.reset(seed=0)
        frame = made.render()
        assert frame is not None
        assert frame.shape == (64, 96, 3) and frame.dtype == np.uint8
        assert frame.std() > 0  # not a blank image
    finally:
        made.close()


def test_ball_lags_then_overshoots_after_a_sharp_x_move(env: IiwaFishingEnv) -> None:
    obs, _ = env.reset(seed=0)
    lag = []
    for step in range(40):
        action = np.array([0.0, 1.0 if step < 6 else 0.0], np.float32)  # joint 3: +x
        obs, *_ = env.step(action)
        lag.append(obs[4] - obs[8])  # ball x minus end effector x
    lag_arr = np.array(lag)
    assert lag_arr[:6].min() < -0.01  # while the tool moves in +x the ball trails it
    after = lag_arr[6:]
    assert after.max() > 0.01  # then it swings past the tool ...
    signs = np.sign(after[np.abs(after) > 0.003])
    assert np.count_nonzero(np.diff(signs)) >= 3  # ... and back again: it oscillates


def test_thread_goes_slack_when_the_ball_is_lifted(env: IiwaFishingEnv) -> None:
    env.reset(seed=0)
    task = env.task
    x, z = task.eef_xz()
    data = task.sim.data._data
    data.qpos[task._ball_qpos] = (x, z - fishing.THREAD_LENGTH / 2)
    data.qvel[task._ball_qvel] = 0.0
    task.sim.forward()
    assert task.thread_span() < fishing.THREAD_LENGTH - 0.05
    obs, *_ = env.step(np.zeros(2, np.float32))
    # a slack thread holds nothing: the ball falls freely for the whole 0.1 s step
    g, dt = 9.81, 0.1
    assert obs[7] == pytest.approx(-g * dt, rel=0.1)
    assert task.thread_span() < fishing.THREAD_LENGTH


def test_ball_placed_in_the_cup_is_a_success(env: IiwaFishingEnv) -> None:
    env.reset(seed=0)
    task = env.task
    data = task.sim.data._data
    assert not task._check_success()
    data.qpos[task._ball_qpos] = fishing.CUP_CENTRE
    task.sim.forward()
    assert task._check_success() and task.gym_info()["success"]
    data.qpos[task._ball_qpos] = fishing.CUP_CENTRE + np.array([fishing.CUP_INNER_WIDTH, 0.0])
    task.sim.forward()
    assert not task._check_success()  # beside the cup


def test_expert_puts_the_ball_in_the_cup_and_it_terminates(env: IiwaFishingEnv) -> None:
    expert = FishingExpert(env)
    for seed in (0, 1):
        obs, info = env.reset(seed=seed)
        total, terminated, truncated = 0.0, False, False
        while not (terminated or truncated):
            action = expert(obs)
            obs, reward, terminated, truncated, info = env.step(action)
            total += reward
            # the reward is minus the effort minus the ball's distance to the cup
            expected = -np.linalg.norm(action) - info["distance"]
            assert reward == pytest.approx(expected, abs=1e-5)
        assert terminated and info["success"]
        assert env.task.timestep < 100  # within 10 s
        assert total > fishing.RETURN_RANGE[0]


def test_lookahead_is_exact_and_leaves_the_env_unchanged(env: IiwaFishingEnv) -> None:
    obs, _ = env.reset(seed=2)
    for _ in range(5):
        obs, *_ = env.step(np.array([0.3, 0.8], np.float32))
    action = np.array([-0.5, 1.0], np.float32)
    ahead = env.lookahead(action)
    again = env.lookahead(action)
    stepped, *_ = env.step(action)
    np.testing.assert_array_equal(ahead, again)
    np.testing.assert_allclose(ahead, stepped, atol=1e-6)


def test_preset_matches_table_1_and_feeds_back_the_end_effector(env: IiwaFishingEnv) -> None:
    preset = presets.get(ENV_ID)
    assert preset.fps == 10.0
    assert preset.wrapper == {
        "error_constant": 0.05,
        "n_action_samples": 1000,
        "n_exploration_steps": 4000,
        "max_exploration_steps": 0,  # the paper's fixed model-learning phase
        "t_update": 10,
        "fdm_hidden": (32, 32),
        "policy_hidden": (32, 32),
        "learning_rate": 0.005,
        "batch_size": 32,
    }
    space = preset.space()
    assert space.names == ("ee_x", "ee_z") or list(space.names) == ["ee_x", "ee_z"]
    obs, _ = env.reset(seed=0)
    np.testing.assert_allclose(space(obs[None])[0], env.task.eef_xz(), atol=1e-6)
    low, high = preset.return_range
    assert low < high


def test_simulated_teacher_asks_for_the_experts_direction(env: IiwaFishingEnv) -> None:
    teacher = presets.make_teacher(env, ENV_ID, "expert", seed=0)
    obs, info = env.reset(seed=0)
    teacher.reset(obs, info)
    # the expert first carries the ball towards the cup (+x); an agent moving away is told +x
    h = teacher(obs, np.array([0.0, -1.0], np.float32), info)
    assert h[0] == 1
    assert teacher(obs, FishingExpert(env)(obs), info).tolist() == [0, 0]


def test_action_teacher_uses_the_same_expert(env: IiwaFishingEnv) -> None:
    from tips_gym.feedback.teachers import ActionTeacher

    preset = presets.get(ENV_ID)
    teacher = ActionTeacher(
        preset.expert(env), threshold=0.05, noise="expert", action_space=env.action_space
    )
    obs, info = env.reset(seed=0)
    expected = np.sign(FishingExpert(env)(obs)).astype(int).tolist()  # both joints move at first
    assert teacher(obs, np.zeros(2, np.float32), info).tolist() == expected == [1, 1]


@pytest.mark.filterwarnings("ignore:the feedback on")  # an FDM trained for 5 steps
def test_make_wrapper_runs_a_short_teaching_episode() -> None:
    wrapper = presets.make_wrapper(
        ENV_ID, "non_expert", seed=0, progress=False, n_exploration_steps=30,
        fdm_initial_updates=5, fdm_updates_per_episode=5, n_action_samples=50,
    )  # fmt: skip
    try:
        obs, _ = wrapper.reset(seed=0)
        substituted = 0
        for _ in range(10):
            obs, _, terminated, truncated, info = wrapper.step(wrapper.predict(obs)[0])
            substituted += info["tips"]["substituted"]
            assert not (terminated or truncated)
        assert substituted > 0 and len(wrapper.demonstrations) == substituted
    finally:
        wrapper.close()
