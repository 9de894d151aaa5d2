"""TIPS/IiwaLaserDrawing-v0: laser geometry, scoring, characters, expert and preset."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("robosuite")

import tips_gym  # noqa: F401  (registers the TIPS/... ids)
from tips_gym.tasks.characters import CHARACTERS, character_path

pytestmark = pytest.mark.simulator

ENV_ID = "TIPS/IiwaLaserDrawing-v0"


@pytest.fixture(scope="module")
def env() -> Any:
    env = gym.make(ENV_ID, character="L")
    yield env
    env.close()


def _displacement(env: Any, action: np.ndarray, steps: int = 3) -> tuple[np.ndarray, np.ndarray]:
    obs, info = env.reset(seed=0)
    start = info["laser_point"]
    for _ in range(steps):
        obs, *_, info = env.step(action.astype(np.float32))
    return info["laser_point"] - start, obs


@pytest.mark.parametrize("joint", [0, 1])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_laser_point_moves_along_each_joints_jacobian_column(
    env: Any, joint: int, sign: float
) -> None:
    task = env.unwrapped.task
    env.reset(seed=0)
    column = task.laser_jacobian(task.joint_positions())[:, joint]
    action = np.zeros(2)
    action[joint] = sign
    moved, obs = _displacement(env, action)
    assert np.linalg.norm(moved) > 0.02, "three steps at full speed should move the point > 2 cm"
    cosine = moved @ (sign * column) / (np.linalg.norm(moved) * np.linalg.norm(column))
    assert cosine > 0.95
    # The observation's laser coordinates are the ones in info.
    np.testing.assert_allclose(obs[4:6], task.laser_point(), atol=1e-6)


def test_the_two_joints_move_the_point_in_independent_directions(env: Any) -> None:
    task = env.unwrapped.task
    env.reset(seed=0)
    singular = np.linalg.svd(task.laser_jacobian(task.joint_positions()), compute_uv=False)
    assert singular.min() > 0.5 * singular.max()


def test_ray_cast_agrees_with_the_planes_kinematics(env: Any) -> None:
    task = env.unwrapped.task
    env.reset(seed=3)
    env.step(np.array([0.7, -0.4], np.float32))
    np.testing.assert_allclose(
        task.laser_point(), task._plane_point(task.joint_positions()), atol=1e-9
    )


def test_hausdorff_of_a_perfect_trace_is_zero_and_of_a_shift_is_the_shift(env: Any) -> None:
    from tips_gym.tasks.laser_drawing import hausdorff

    task = env.unwrapped.task
    env.reset(seed=0)
    task._trail = [p.copy() for p in task.reference]
    assert task.score() < 1e-9
    assert hausdorff(task.reference + np.array([0.01, 0.0]), task.reference) == pytest.approx(
        0.01, abs=2e-3
    )


def test_reward_is_minus_the_distance_and_info_reports_the_score(env: Any) -> None:
    from tips_gym.tasks.laser_drawing import path_distance

    env.reset(seed=0)
    _, reward, _, _, info = env.step(np.array([0.3, 0.3], np.float32))
    task = env.unwrapped.task
    assert reward == pytest.approx(-path_distance(info["laser_point"], task.reference))
    assert info["distance"] == pytest.approx(-reward)
    assert info["character_height"] == pytest.approx(np.ptp(task.reference[:, 1]))
    assert info["hausdorff_ratio"] == pytest.approx(info["hausdorff"] / info["character_height"])


def test_unknown_character_is_a_value_error_naming_the_accepted_ones() -> None:
    with pytest.raises(ValueError, match="unknown character") as caught:
        gym.make(ENV_ID, character="?")
    for name in CHARACTERS:
        assert repr(name) in str(caught.value)


def test_at_least_five_characters_each_at_least_15_cm_tall() -> None:
    assert len(CHARACTERS) >= 5
    for name in CHARACTERS:
        path = character_path(name, 0.2)
        assert np.ptp(path[:, 1]) >= 0.15, name


@pytest.mark.parametrize("character", sorted(CHARACTERS))
def test_expert_draws_each_character_within_10_percent_of_its_height(character: str) -> None:
    from tips_gym.tasks.laser_drawing import LaserDrawingExpert

    env = gym.make(ENV_ID, character=character)
    try:
        expert = LaserDrawingExpert(env)
        obs, info = env.reset(seed=0)
        assert info["character"] == character
        done, steps = False, 0
        while not done:
            obs, _, terminated, truncated, info = env.step(expert(obs))
            done, steps = terminated or truncated, steps + 1
        assert steps == 50
        assert info["hausdorff_ratio"] <= 0.1, info["hausdorff"]
    finally:
        env.close()


def test_preset_teacher_looks_ahead_and_says_where_the_expert_goes(env: Any) -> None:
    from tips_gym import presets
    from tips_gym.tasks.laser_drawing import LaserDrawingExpert

    preset = presets.get(ENV_ID)
    assert preset.wrapper["error_constant"] == 0.02 and preset.fps == 10.0
    obs, info = env.reset(seed=0)
    np.testing.assert_allclose(preset.space()(obs[None])[0], info["laser_point"], atol=1e-6)
    teacher = presets.make_teacher(env, ENV_ID, "expert", seed=0)
    teacher.reset(obs, info)
    expert_action = LaserDrawingExpert(env)(obs)
    before = env.unwrapped.task.python_state()
    h = teacher(obs, -expert_action, info)
    assert h.any(), "the opposite of the expert's action should be corrected"
    assert env.unwrapped.task.python_state()["timestep"] == before["timestep"]
    # Where the expert goes minus where the agent goes, per coordinate.
    ahead = env.unwrapped.lookahead
    diff = ahead(expert_action)[4:6] - ahead(-expert_action)[4:6]
    assert (h == np.where(np.abs(diff) > preset.teacher_threshold, np.sign(diff), 0)).all()


def test_action_teacher_uses_the_same_expert(env: Any) -> None:
    from tips_gym import presets
    from tips_gym.feedback.teachers import ActionTeacher

    preset = presets.get(ENV_ID)
    obs, info = env.reset(seed=0)
    expert = preset.expert(env)
    teacher = ActionTeacher(expert, threshold=0.05, noise="expert", action_space=env.action_space)
    teacher.reset(obs, info)
    agent = np.clip(expert(obs) + np.array([0.3, -0.3], np.float32), -1, 1)
    h = teacher(obs, agent, info)
    diff = expert(obs) - agent
    assert h.tolist() == np.where(np.abs(diff) > 0.05, np.sign(diff), 0).astype(int).tolist()
