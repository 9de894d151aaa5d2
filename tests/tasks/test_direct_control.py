"""The iiwa tasks' direct sub-steps give robosuite's controller stack's trajectory, bit for bit."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
import pytest

pytest.importorskip("robosuite")

import tips_gym  # noqa: F401  (registers the tasks)

pytestmark = pytest.mark.simulator

_FULL = mujoco.mjtState.mjSTATE_FULLPHYSICS


def _count_controller_calls(task: Any) -> list[int]:
    """Count the sub-steps that go through robosuite's ``robot.control``."""
    calls = [0]
    robot = task.robots[0]
    control = robot.control

    def counted(*args: Any, **kwargs: Any) -> Any:
        calls[0] += 1
        return control(*args, **kwargs)

    robot.control = counted
    return calls


def _trajectory(env_id: str, direct: bool, steps: int) -> tuple[list[tuple[Any, ...]], int]:
    env = gym.make(env_id)
    task = env.unwrapped.task
    task.direct_control = direct
    calls = _count_controller_calls(task)
    rng = np.random.default_rng(3)
    rows = []
    try:
        env.reset(seed=3)
        size = mujoco.mj_stateSize(env.unwrapped.model, _FULL)
        for _ in range(steps):
            obs, reward, terminated, truncated, _ = env.step(
                rng.uniform(-1, 1, env.action_space.shape).astype(np.float32)
            )
            physics = np.empty(size)
            mujoco.mj_getState(env.unwrapped.model, env.unwrapped.data, physics, _FULL)
            controller = task.robots[0].part_controllers["right"]
            rows.append(
                (
                    obs,
                    reward,
                    terminated,
                    truncated,
                    physics,
                    env.unwrapped.data.ctrl.copy(),
                    env.unwrapped.data.qacc.copy(),
                    controller.torques.copy(),
                    controller.joint_pos.copy(),
                    controller.ref_pos.copy(),
                    controller.J_full.copy(),
                )
            )
            if terminated or truncated:
                env.reset()
    finally:
        env.close()
    return rows, calls[0]


@pytest.mark.parametrize(
    ("env_id", "steps"),
    [("TIPS/IiwaFishing-v0", 25), ("TIPS/IiwaLaserDrawing-v0", 60), ("TIPS/IiwaReach-v0", 25)],
)
def test_direct_sub_steps_give_robosuites_trajectory_bit_for_bit(env_id: str, steps: int) -> None:
    direct, direct_calls = _trajectory(env_id, True, steps)
    stack, stack_calls = _trajectory(env_id, False, steps)
    for i, (a, b) in enumerate(zip(direct, stack, strict=True)):
        for x, y in zip(a, b, strict=True):
            assert np.array_equal(x, y), f"{env_id}: step {i} differs"
    # The stack runs every sub-step; the direct path only a step's first and last one.
    substeps = stack_calls // steps
    assert substeps > 2
    assert direct_calls == 2 * steps


def test_a_controller_the_direct_path_does_not_cover_runs_robosuites_stack() -> None:
    env = gym.make("TIPS/IiwaLaserDrawing-v0")
    task = env.unwrapped.task
    try:
        env.reset(seed=0)
        calls = _count_controller_calls(task)
        controller = task.robots[0].part_controllers["right"]
        controller.use_torque_compensation = False
        env.step(np.zeros(2, dtype=np.float32))
        assert calls[0] == round(task.control_timestep / task.model_timestep)
        controller.use_torque_compensation = True
        calls[0] = 0
        env.step(np.zeros(2, dtype=np.float32))
        assert calls[0] == 2
    finally:
        env.close()
