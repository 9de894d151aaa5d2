"""``TIPS/IiwaReach-v0``: the iiwa moves its end effector to a target in 3-D with 7 joints.

The action is the normalised velocity command of all seven joints (``a ∈ [-1, 1]^7``,
``max_joint_speed`` rad/s at ``|a| = 1``), integrated into the JOINT_POSITION
controller's goal at 10 Hz, as in the two-joint iiwa tasks
(:class:`~tips_gym.tasks.iiwa.IiwaPlanarJointEnv`, whose model, controller and adapter
protocol this task reuses with every joint moved). The target is drawn at every reset
in a box around the end effector's start. Feedback is on the end effector's x-y-z; the
expert is a damped least-squares inverse of the tool site's Jacobian.

Reward terms: ``−‖eef − target‖`` (m) per step. Success (``terminated``): the end
effector within ``success_radius`` (5 cm) of the target.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

from tips_gym.core.spaces import FeedbackSpace
from tips_gym.tasks.adapter import RobosuiteEnv, lookahead_of
from tips_gym.tasks.iiwa import N_JOINTS, IiwaPlanarJointEnv
from tips_gym.tasks.registry import Preset
from tips_gym.tasks.scene import Cue, Scene, TaskPointAnchor

__all__ = ["EEF_INDICES", "IiwaReach", "IiwaReachEnv", "ReachExpert", "preset"]

ALL_JOINTS = tuple(range(N_JOINTS))

#: Observation layout: joint positions 0-6, joint velocities 7-13, end effector 14-16,
#: target 17-19, and the target relative to the end effector 20-22.
EEF_INDICES = (14, 15, 16)
TARGET_INDICES = (17, 18, 19)
RELATIVE_INDICES = (20, 21, 22)


class IiwaReach(IiwaPlanarJointEnv):
    """The robosuite task: all seven iiwa joints by velocity commands, reach a 3-D target.

    Args:
        target_range: Half-widths (m) of the box around the initial end effector
            position that targets are drawn from (uniform, ``self.rng``).
        success_radius: Distance (m) to the target that counts as reached.
        horizon: Steps per episode (10 s at 10 Hz).
        **kwargs: Passed to :class:`~tips_gym.tasks.iiwa.IiwaPlanarJointEnv`.

    """

    terminate_on_success = True

    def __init__(
        self,
        target_range: Sequence[float] = (0.2, 0.2, 0.1),
        success_radius: float = 0.05,
        horizon: int = 100,
        **kwargs: Any,
    ) -> None:
        self.target_range = np.asarray(target_range, dtype=float).reshape(3)
        self.success_radius = float(success_radius)
        self.target = np.zeros(3)
        super().__init__(moved_joints=(1, 3), horizon=horizon, **kwargs)

    @property
    def moved_joints(self) -> tuple[int, ...]:
        """All seven joints move (the base's two-joint setting is ignored)."""
        return ALL_JOINTS

    @moved_joints.setter
    def moved_joints(self, value: Any) -> None:
        """Ignored: the base class sets its two joints; this task moves all seven."""

    @property
    def action_spec(self) -> tuple[np.ndarray, np.ndarray]:
        """The normalised velocity command's bounds: ``[-1, 1]`` per joint."""
        return -np.ones(N_JOINTS), np.ones(N_JOINTS)

    def _reset_internal(self) -> None:
        """Reset the robot, then draw the target around the end effector."""
        super()._reset_internal()
        self._refresh_kinematics()
        offset = self.rng.uniform(-self.target_range, self.target_range)
        self.target = self.eef_position() + offset

    def distance(self) -> float:
        """Distance (m) of the end effector to the target."""
        return float(np.linalg.norm(self.eef_position() - self.target))

    def reward(self, action: np.ndarray | None = None) -> float:
        """``−‖eef − target‖``."""
        return -self.distance()

    def _check_success(self) -> bool:
        """The end effector within ``success_radius`` of the target."""
        return self.distance() < self.success_radius

    def tool_jacobian(self) -> np.ndarray:
        """``d eef / d q`` of the seven joints, shape ``(3, 7)``."""
        model, data = self.sim.model._model, self.sim.data._data
        jacp = np.zeros((3, model.nv))
        mujoco.mj_jacSite(model, data, jacp, None, self.tool_site_id)
        return jacp[:, self._qvel_index]

    def gym_observation(self) -> np.ndarray:
        """Joint positions and velocities, end effector, target, target − end effector (23).

        The relative position repeats what the two positions imply; it is there because
        a small policy learns ``command ≈ f(q, target − eef)`` from a few demonstrations
        far more easily when the difference is an input (robosuite's own tasks observe
        such relative positions too, e.g. ``gripper_to_cube_pos``).
        """
        qvel = np.array(self.sim.data._data.qvel[self._qvel_index])
        eef = self.eef_position()
        return np.concatenate([self.joint_positions(), qvel, eef, self.target, self.target - eef])

    def gym_observation_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Joint limits, a generous speed bound, and a 2 m box for the positions."""
        limits = self.sim.model._model.jnt_range[self.robots[0]._ref_joint_indexes]
        speed = np.full(N_JOINTS, 3.0 * self.max_joint_speed + 1.0)
        box = np.full(9, 2.0)
        return (
            np.concatenate([limits[:, 0], -speed, -box]),
            np.concatenate([limits[:, 1], speed, box]),
        )

    def gym_info(self) -> dict[str, Any]:
        """``distance`` to the target and ``is_success``."""
        return {"distance": self.distance(), "is_success": self._check_success()}

    def python_state(self) -> dict[str, Any]:
        """The base's Python state and the target."""
        return {**super().python_state(), "target": self.target.copy()}

    def set_python_state(self, state: dict[str, Any]) -> None:
        """Restore what :meth:`python_state` returned."""
        super().set_python_state(state)
        self.target = state["target"].copy()


class IiwaReachEnv(RobosuiteEnv):
    """``TIPS/IiwaReach-v0``: :class:`IiwaReach` as a Gymnasium env.

    Example:
        >>> env = IiwaReachEnv()
        >>> obs, info = env.reset(seed=0)
        >>> obs.shape, env.action_space.shape
        ((23,), (7,))

    """

    def __init__(
        self,
        render_mode: str | None = None,
        *,
        width: int = 480,
        height: int = 480,
        **task_kwargs: Any,
    ) -> None:
        super().__init__(
            IiwaReach, task_kwargs, render_mode=render_mode, width=width, height=height
        )


class ReachExpert:
    """Damped least squares: ``qdot = Jᵀ(J Jᵀ + λ² I)⁻¹ · gain · (target − eef)``.

    The command is ``qdot / max_joint_speed``, scaled down as a whole when an entry
    exceeds 1 (so the direction in joint space is kept).

    Args:
        env: The ``TIPS/IiwaReach-v0`` env (its simulator gives the Jacobian).
        gain: Desired end effector speed per metre of distance (1/s).
        damping: ``λ``.

    """

    def __init__(self, env: gym.Env[Any, Any], gain: float = 3.0, damping: float = 0.05) -> None:
        unwrapped = env.unwrapped
        if not isinstance(unwrapped, IiwaReachEnv):
            raise TypeError(f"ReachExpert needs a TIPS/IiwaReach-v0 env, got {env!r}")
        self.env = unwrapped
        self.gain, self.damping = float(gain), float(damping)

    def __call__(self, obs: Any) -> np.ndarray:
        """The expert's command for the env's current state (``obs`` gives the error)."""
        obs = np.asarray(obs, dtype=np.float64)
        error = obs[list(TARGET_INDICES)] - obs[list(EEF_INDICES)]
        task = self.env.task
        jac = task.tool_jacobian()
        qdot = jac.T @ np.linalg.solve(jac @ jac.T + self.damping**2 * np.eye(3), self.gain * error)
        command = qdot / task.max_joint_speed
        largest = np.abs(command).max()
        if largest > 1.0:
            command = command / largest
        return command.astype(np.float32)


def _space() -> FeedbackSpace:
    return FeedbackSpace.from_indices(list(EEF_INDICES), names=["eef_x", "eef_y", "eef_z"])


def _expert(env: gym.Env[Any, Any]) -> Callable[[Any], Any]:
    return ReachExpert(env)


def preset() -> Preset:
    """The TIPS settings of ``TIPS/IiwaReach-v0`` (chosen here; not in the paper)."""
    return Preset(
        env_id="TIPS/IiwaReach-v0",
        space=_space,
        wrapper={
            "error_constant": 0.03,
            "n_action_samples": 1000,
            "n_exploration_steps": 4000,
            "max_exploration_steps": 0,  # the paper's fixed model-learning phase
            "t_update": 2,
            "fdm_hidden": (64, 64),
            "policy_hidden": (64, 64),
            "learning_rate": 0.005,
            "batch_size": 32,
            "selector": "cem",
            "proximity_weight": 0.003,
        },
        return_range=(-10.0, 0.0),
        expert=_expert,
        teacher_threshold=0.001,
        fps=10.0,
        people_fps=10.0,
        scene=Scene(
            (
                Cue("hand", "left", "right"),  # as the frame shows it: x right,
                Cue("hand", "nearer", "farther"),  # y away from the camera
                Cue("hand", "down", "up"),
            ),
            anchor=TaskPointAnchor("eef_position", ((1, 0, 0), (0, 1, 0), (0, 0, 1))),
        ),
        lookahead=lookahead_of,
        notes=(
            "Not in the paper: all seven joint velocities as the action, feedback on the end "
            "effector's x-y-z (observation entries 14-16), an error constant of 3 cm, CEM "
            "selection with a proximity weight of 0.003 (seven joints realise a 3-D move in "
            "many ways; the weight picks the one nearest the policy's action) and a policy "
            "batch update every 2 steps (see docs/selection.md). The episode ends when the "
            "end effector is within 5 cm of the target, else after 100 steps (10 s). A "
            "person teaches at the task's own 10 steps a second (people_fps): a reaction "
            "time of 0.2-0.6 s spans 2-6 steps."
        ),
    )
