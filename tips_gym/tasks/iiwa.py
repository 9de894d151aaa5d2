"""A robosuite base task for the KUKA iiwa moving two chosen joints by velocity commands.

:class:`IiwaPlanarJointEnv` is a robosuite ``ManipulationEnv`` whose action is a
normalised velocity command for two chosen joints (0-based indices into the iiwa's seven
joints); the other five hold their initial positions. It is the base of the TIPS iiwa
tasks (fishing moves joints 1 and 3, laser drawing joints 2 and 4).

How the velocity command is realised. robosuite 1.5.2's ``JOINT_VELOCITY`` controller
cannot be built, so the command drives the ``JOINT_POSITION`` controller: every control
step the joint *goal* advances by ``qdot / control_freq`` (``qdot = action *
max_joint_speed``, clipped to the joints' allowed window) and the controller (PD with
``kp = 300``, critically damped, gravity compensated) tracks that goal. The goal is
passed to the controller as an absolute joint position (``input_type="absolute"``):
robosuite's ``delta`` input adds the delta to the *measured* position, and the PD lag
then makes the measured velocity only a fraction of the command (measured at 10 Hz:
30 % with ``kp = 50`` and 60 % with ``kp = 300``). With the goal integrated, the mean
velocity over a control step reaches 52 %, 86 %, 96 %, 99 % of a constant command in the
first four steps and is within 0.3 % of it from the fifth step on (0.2 and 0.5 rad/s;
see ``docs/tasks/laser-drawing.md``). After every step the body, geom and site poses are
recomputed (``mj_kinematics``) for the new joint positions, since robosuite's last
sub-step leaves them one sub-step old.

Writing a task on top of it: subclass, keep robosuite's order ``_load_model`` →
``_setup_references`` → ``_setup_observables`` → ``_reset_internal`` → ``reward`` →
``_check_success``, and use the hooks:

- ``_decorate_arena(arena)``: add MJCF elements (``xml.etree.ElementTree`` elements) to
  ``arena.worldbody`` (a board, a table, a cup);
- ``_decorate_robot(robot_model)``: add elements to the robot, e.g. under
  ``robot_model.worldbody.find(".//body[@name='robot0_right_hand']")`` (a thread and a
  ball hanging from the end effector);
- ``_task_objects()``: robosuite ``MujocoObject`` instances to add;
- ``_after_step()``: update the task's own state after every step, before ``reward``
  (poses are already refreshed);
- ``gym_observation()``, ``gym_observation_bounds()``, ``gym_info()``,
  ``python_state()``/``set_python_state()`` and ``decorate_scene(scene)``: what the
  Gymnasium adapter (:mod:`tips_gym.tasks.adapter`) reads. A task that keeps Python
  state a step changes extends ``python_state`` (``{**super().python_state(), ...}``),
  or the look-ahead will not restore it.

Helpers from the domain: :meth:`~IiwaPlanarJointEnv.moved_joint_positions`,
:meth:`~IiwaPlanarJointEnv.moved_joint_velocities`, :meth:`~IiwaPlanarJointEnv.eef_position`,
:meth:`~IiwaPlanarJointEnv.eef_xz`, :meth:`~IiwaPlanarJointEnv.tool_axis`. All random draws
at reset must come from ``self.rng`` (the adapter sets it to the Gymnasium env's
``np_random`` on every seeded reset).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np
from robosuite.controllers import load_part_controller_config
from robosuite.controllers.composite.composite_controller_factory import (
    refactor_composite_controller_config,
)
from robosuite.controllers.parts.generic.joint_pos import JointPositionController
from robosuite.environments.manipulation.manipulation_env import ManipulationEnv
from robosuite.models.arenas import EmptyArena
from robosuite.models.tasks import ManipulationTask

__all__ = ["IiwaPlanarJointEnv", "joint_position_controller"]

#: The iiwa's joints, 0-based; FACTS: 1, 3 and 5 move the end effector in the x-z plane.
N_JOINTS = 7


def joint_position_controller(kp: float = 300.0) -> dict[str, Any]:
    """The iiwa's composite controller config: JOINT_POSITION with absolute goals.

    Args:
        kp: The PD stiffness (robosuite accepts 0 to 300); damping is critical.

    """
    part = load_part_controller_config(default_controller="JOINT_POSITION")
    part.update(input_type="absolute", kp=float(kp), interpolation=None)
    return refactor_composite_controller_config(part, "IIWA", ["right"])


def _check_joints(joints: Sequence[int]) -> tuple[int, ...]:
    joints = tuple(joints)
    if (
        len(joints) != 2
        or len(set(joints)) != 2
        or not all(isinstance(j, int | np.integer) and 0 <= j < N_JOINTS for j in joints)
    ):
        raise ValueError(
            f"moved_joints must be two different 0-based iiwa joint indices in 0..6, got {joints!r}"
        )
    return tuple(int(j) for j in joints)


@dataclass(frozen=True)
class _JointPD:
    """The indices and limits a direct JOINT_POSITION sub-step reads, for one controller."""

    controller: Any
    qpos_index: list[int]
    qvel_index: list[int]
    actuators: list[int]
    low: np.ndarray
    high: np.ndarray


class IiwaPlanarJointEnv(ManipulationEnv):
    """The iiwa (no gripper) on its pedestal, two joints moved by velocity commands.

    The action is ``a ∈ [-1, 1]^2``: the commanded velocity of the moved joints is
    ``qdot = a * max_joint_speed`` (rad/s). Each control step advances the joint goal by
    ``qdot / control_freq``, clipped to ``initial ± joint_window``; the other joints' goals
    stay at their initial positions. The controller is JOINT_POSITION (absolute goals,
    ``kp``), so that the measured velocity follows the command after a lag of about two
    control steps.

    A control step is ``1 / (control_freq * model_timestep)`` MuJoCo sub-steps, each with
    a fresh PD torque. robosuite's controller stack spends about 0.2 ms of Python on a
    sub-step, most of it on what the joint law does not read; with
    :attr:`direct_control` (the default) the sub-steps between a step's first and last
    compute the same torques directly, bit for bit, and a step takes 0.34–0.58 of its
    time with the stack (median CPU time on Fishing, laser drawing and Reach). Set it to
    ``False`` to run robosuite's stack on every sub-step.

    Reward terms: none here (``reward`` returns 0); tasks list their own.

    Args:
        moved_joints: The two 0-based joint indices that the action moves.
        max_joint_speed: ``|qdot|`` at ``|a| = 1``, rad/s.
        joint_window: How far (rad) a moved joint's goal may go from its initial position.
        initial_qpos: The seven initial joint positions; default robosuite's iiwa pose.
        initialization_noise: robosuite's ``{"magnitude": m, "type": "uniform"|"gaussian"}``
            on the initial joint positions, drawn from ``self.rng``; ``None`` for none.
        kp: The controller's stiffness.
        model_timestep: MuJoCo's time step (s); a control step runs
            ``1 / (control_freq * model_timestep)`` sub-steps.
        control_freq: Control steps per second (Hz).
        horizon: Steps per episode (the adapter reports it as ``truncated``).
        seed: Seeds ``self.rng`` (the adapter replaces it on a seeded reset).
        **kwargs: Passed to robosuite's ``ManipulationEnv``.

    Example:
        >>> env = IiwaPlanarJointEnv(moved_joints=(2, 4))
        >>> _ = env.reset()
        >>> _ = env.step(np.array([1.0, 0.0]))
        >>> bool(env.moved_joint_velocities()[0] > 0)
        True

    """

    #: Whether the inner sub-steps of a control step apply the JOINT_POSITION torques
    #: directly (``True``) or through robosuite's controller stack (``False``); both give
    #: the same trajectory bit for bit.
    direct_control: bool = True

    def __init__(
        self,
        moved_joints: Sequence[int] = (1, 3),
        *,
        max_joint_speed: float = 0.5,
        joint_window: float = 1.0,
        initial_qpos: Sequence[float] | None = None,
        initialization_noise: dict[str, Any] | None = None,
        kp: float = 300.0,
        model_timestep: float = 0.002,
        control_freq: float = 10.0,
        horizon: int = 50,
        seed: int | None = None,
        **kwargs: Any,
    ) -> None:
        self.moved_joints = _check_joints(moved_joints)
        if not (np.isfinite(max_joint_speed) and max_joint_speed > 0):
            raise ValueError(
                f"max_joint_speed must be a positive number of rad/s, got {max_joint_speed!r}"
            )
        if not (np.isfinite(joint_window) and joint_window > 0):
            raise ValueError(f"joint_window must be a positive number of rad, got {joint_window!r}")
        steps = 1.0 / (control_freq * model_timestep)
        if not (model_timestep > 0 and abs(steps - round(steps)) < 1e-9):
            raise ValueError(
                "model_timestep must divide the control period 1 / control_freq, got "
                f"{model_timestep!r} s at {control_freq!r} Hz"
            )
        self._model_timestep = float(model_timestep)
        self.max_joint_speed = float(max_joint_speed)
        self.joint_window = float(joint_window)
        self._initial_qpos = None if initial_qpos is None else np.asarray(initial_qpos, float)
        if self._initial_qpos is not None and self._initial_qpos.shape != (N_JOINTS,):
            raise ValueError(f"initial_qpos must have 7 joint positions, got {initial_qpos!r}")
        self._goal = np.zeros(N_JOINTS)
        self._goal_low = np.full(N_JOINTS, -np.inf)
        self._goal_high = np.full(N_JOINTS, np.inf)
        self._substep, self._substeps = 0, 1
        self._joint_pd: _JointPD | None = None
        kwargs.setdefault("has_renderer", False)
        kwargs.setdefault("has_offscreen_renderer", False)
        kwargs.setdefault("use_camera_obs", False)
        super().__init__(
            robots="IIWA",
            gripper_types=None,
            controller_configs=joint_position_controller(kp),
            initialization_noise=initialization_noise,
            control_freq=control_freq,
            horizon=horizon,
            ignore_done=True,
            hard_reset=False,
            seed=seed,
            **kwargs,
        )

    # ------------------------------------------------------------------ robosuite task
    @property
    def action_spec(self) -> tuple[np.ndarray, np.ndarray]:
        """The normalised velocity command's bounds: ``[-1, 1]`` per moved joint."""
        return -np.ones(2), np.ones(2)

    def _load_model(self) -> None:
        """Build the arena, the robot (on its pedestal) and the task's objects."""
        super()._load_model()
        robot_model = self.robots[0].robot_model
        if self._initial_qpos is not None:
            self.robots[0].init_qpos = self._initial_qpos.copy()
        robot_model.set_base_xpos(robot_model.base_xpos_offset["empty"])
        self._decorate_robot(robot_model)
        arena = EmptyArena()
        arena.set_origin([0, 0, 0])
        self._decorate_arena(arena)
        self.model = ManipulationTask(
            mujoco_arena=arena,
            mujoco_robots=[robot_model],
            mujoco_objects=self._task_objects() or None,
        )

    def initialize_time(self, control_freq: float) -> None:
        """Set robosuite's time constants, with this task's MuJoCo time step."""
        super().initialize_time(control_freq)
        self.model_timestep = self._model_timestep
        self.sim.model._model.opt.timestep = self._model_timestep

    def _setup_references(self) -> None:
        """Look up the joints' addresses and the tool site."""
        super()._setup_references()
        robot = self.robots[0]
        self._qpos_index = np.asarray(robot._ref_joint_pos_indexes)
        self._qvel_index = np.asarray(robot._ref_joint_vel_indexes)
        self.tool_site_id = int(robot.eef_site_id["right"])

    def _reset_internal(self) -> None:
        """Reset the robot (noise from ``self.rng``) and put the goal at the initial pose."""
        super()._reset_internal()
        q0 = self.joint_positions()
        self._goal = q0.copy()
        self._goal_low = np.full(N_JOINTS, -np.inf)
        self._goal_high = np.full(N_JOINTS, np.inf)
        moved = list(self.moved_joints)
        self._goal_low[moved] = q0[moved] - self.joint_window
        self._goal_high[moved] = q0[moved] + self.joint_window
        limits = self.sim.model._model.jnt_range[self.robots[0]._ref_joint_indexes]
        self._goal_low = np.maximum(self._goal_low, limits[:, 0])
        self._goal_high = np.minimum(self._goal_high, limits[:, 1])

    def _pre_action(self, action: np.ndarray, policy_step: bool = False) -> None:
        """On a policy step advance the moved joints' goal by ``qdot / control_freq``.

        The first and the last sub-step of a control step run robosuite's controller
        stack; with :attr:`direct_control` the sub-steps between them apply its
        JOINT_POSITION torques directly (:meth:`_apply_joint_pd`), with the same result.
        """
        if policy_step:
            moved = list(self.moved_joints)
            command = np.clip(np.asarray(action, dtype=float).reshape(len(moved)), -1.0, 1.0)
            step = np.zeros(N_JOINTS)
            step[moved] = command * self.max_joint_speed / self.control_freq
            self._goal = np.clip(self._goal + step, self._goal_low, self._goal_high)
            self._substep, self._substeps = 0, int(self.control_timestep / self.model_timestep)
        self._substep += 1
        inner = not policy_step and self._substep < self._substeps
        joint_pd = self._joint_pd_plan() if inner and self.direct_control else None
        if joint_pd is None:
            super()._pre_action(self._goal, policy_step)
        else:
            self._apply_joint_pd(joint_pd)

    def _joint_pd_plan(self) -> _JointPD | None:
        """What :meth:`_apply_joint_pd` reads, or ``None`` where robosuite's stack must run.

        The direct path holds for one fixed-base robot whose only part is a
        JOINT_POSITION controller (fixed impedance, no interpolator, gravity
        compensated) under robosuite's ``lite_physics`` sub-steps, as
        :func:`joint_position_controller` builds it; this is checked at every sub-step,
        the indices and limits are kept per controller.
        """
        robot = self.robots[0]
        controller = robot.part_controllers.get("right")
        if (
            len(self.robots) != 1
            or len(robot.part_controllers) != 1
            or type(controller) is not JointPositionController
            or controller.interpolator is not None
            or controller.impedance_mode != "fixed"
            or not controller.use_torque_compensation
            or not self.lite_physics
        ):
            return None
        plan = self._joint_pd
        if plan is None or plan.controller is not controller:
            actuators = list(robot._ref_actuators_indexes_dict["right"])
            ctrlrange = self.sim.model._model.actuator_ctrlrange
            self._joint_pd = plan = _JointPD(
                controller=controller,
                qpos_index=list(controller.qpos_index),
                qvel_index=list(controller.qvel_index),
                actuators=actuators,
                low=ctrlrange[actuators, 0].copy(),
                high=ctrlrange[actuators, 1].copy(),
            )
        return plan

    def _apply_joint_pd(self, plan: _JointPD) -> None:
        """Write JOINT_POSITION's torques for this sub-step into ``ctrl``.

        The same arithmetic, in the same order, as robosuite's ``JointPositionController``
        (PD on the goal, times the joints' block of the mass matrix, plus the bias
        forces) and ``FixedBaseRobot.control`` (clipped to the actuators' range), without
        the controller's per-sub-step bookkeeping that this law does not read (the
        reference site's pose, velocity and Jacobians, the base pose). That bookkeeping
        costs about 0.2 ms of Python per sub-step; the last sub-step of a step runs it,
        so the controller's attributes after a step are robosuite's own.
        """
        model, data = self.sim.model._model, self.sim.data._data
        controller = plan.controller
        joint_pos = data.qpos[plan.qpos_index]  # indexing with a list copies
        joint_vel = data.qvel[plan.qvel_index]
        full: np.ndarray = np.ndarray(shape=(model.nv, model.nv), dtype=np.float64, order="C")
        mujoco.mj_fullM(model, full, data.qM)
        mass_matrix = full[plan.qvel_index, :][:, plan.qvel_index]
        position_error = controller.goal_qpos - joint_pos
        desired_torque = np.multiply(position_error, controller.kp) + np.multiply(
            -joint_vel, controller.kd
        )
        torques = np.dot(mass_matrix, desired_torque) + data.qfrc_bias[plan.qvel_index]
        data.ctrl[plan.actuators] = np.clip(torques, plan.low, plan.high)

    def _post_action(self, action: np.ndarray) -> tuple[float, bool, dict[str, Any]]:
        """Refresh the poses (see :meth:`_refresh_kinematics`), record, then reward."""
        self._refresh_kinematics()
        self._after_step()
        return super()._post_action(action)

    def _after_step(self) -> None:
        """Hook: update the task's own state after a step, before the reward (nothing here)."""

    def _refresh_kinematics(self) -> None:
        """Recompute body, geom and site poses for the current joint positions.

        robosuite's last sub-step leaves them from before its integration (one
        sub-step old); after this, the poses that rewards, observations and frames read
        belong to the state, as after a look-ahead's restore.
        """
        mujoco.mj_kinematics(self.sim.model._model, self.sim.data._data)

    def reward(self, action: np.ndarray | None = None) -> float:
        """No reward in the base; tasks define theirs."""
        return 0.0

    def _check_success(self) -> bool:
        """No success condition in the base."""
        return False

    # ------------------------------------------------------------------ hooks
    def _decorate_arena(self, arena: EmptyArena) -> None:
        """Add the task's MJCF elements to ``arena.worldbody`` (none here)."""

    def _decorate_robot(self, robot_model: Any) -> None:
        """Add the task's MJCF elements to the robot model (none here)."""

    def _task_objects(self) -> list[Any]:
        """The robosuite ``MujocoObject`` instances of the task (none here)."""
        return []

    # ------------------------------------------------------------------ helpers
    def joint_positions(self) -> np.ndarray:
        """All seven joint positions (rad)."""
        return np.array(self.sim.data._data.qpos[self._qpos_index])

    def moved_joint_positions(self) -> np.ndarray:
        """The two moved joints' positions (rad)."""
        return self.joint_positions()[list(self.moved_joints)]

    def moved_joint_velocities(self) -> np.ndarray:
        """The two moved joints' velocities (rad/s), as MuJoCo reports them."""
        return np.array(self.sim.data._data.qvel[self._qvel_index[list(self.moved_joints)]])

    def set_initial_qpos(self, qpos: Sequence[float] | np.ndarray) -> None:
        """Change the initial joint positions used from the next reset on."""
        arr = np.asarray(qpos, dtype=float)
        if arr.shape != (N_JOINTS,) or not np.isfinite(arr).all():
            raise ValueError(f"initial qpos must be 7 finite joint positions, got {arr.tolist()}")
        self._initial_qpos = arr.copy()
        self.robots[0].init_qpos = arr.copy()

    @property
    def initial_qpos(self) -> np.ndarray:
        """The initial joint positions (before initialisation noise)."""
        return np.array(self.robots[0].init_qpos, dtype=float)

    @property
    def joint_goal(self) -> np.ndarray:
        """The controller's current goal for all seven joints (rad)."""
        return self._goal.copy()

    def eef_position(self) -> np.ndarray:
        """World position (m) of the end effector's tool site."""
        return np.array(self.sim.data._data.site_xpos[self.tool_site_id])

    def eef_xz(self) -> np.ndarray:
        """The end effector's x and z (m), the plane that joints 1, 3 and 5 move it in."""
        return self.eef_position()[[0, 2]]

    def tool_axis(self) -> np.ndarray:
        """World direction of the tool's z axis (points straight down in the default pose)."""
        return np.array(self.sim.data._data.site_xmat[self.tool_site_id].reshape(3, 3)[:, 2])

    # ------------------------------------------------------------------ adapter protocol
    def gym_observation(self) -> np.ndarray:
        """Moved joints' positions and velocities (float64; the adapter casts)."""
        return np.concatenate([self.moved_joint_positions(), self.moved_joint_velocities()])

    def gym_observation_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Bounds of :meth:`gym_observation`: the joint limits, and a speed bound.

        The velocity bound is generous (3x ``max_joint_speed``, plus 1 rad/s): tracking
        overshoot is below a few percent.
        """
        limits = self.sim.model._model.jnt_range[self.robots[0]._ref_joint_indexes]
        moved = list(self.moved_joints)
        speed = np.full(2, 3.0 * self.max_joint_speed + 1.0)
        return (
            np.concatenate([limits[moved, 0], -speed]),
            np.concatenate([limits[moved, 1], speed]),
        )

    def gym_info(self) -> dict[str, Any]:
        """Extra ``info`` entries for the Gymnasium step (none here)."""
        return {}

    def python_state(self) -> dict[str, Any]:
        """The Python-side state a step changes, for an exact look-ahead."""
        return {
            "goal": self._goal.copy(),
            "timestep": self.timestep,
            "cur_time": self.cur_time,
            "done": self.done,
        }

    def set_python_state(self, state: dict[str, Any]) -> None:
        """Restore what :meth:`python_state` returned."""
        self._goal = state["goal"].copy()
        self.timestep, self.cur_time, self.done = (
            state["timestep"],
            state["cur_time"],
            state["done"],
        )

    def decorate_scene(self, scene: Any) -> None:
        """Add visual-only geoms to a rendered ``mujoco.MjvScene`` (none here)."""
