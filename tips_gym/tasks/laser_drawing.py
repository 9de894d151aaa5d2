"""``TIPS/IiwaLaserDrawing-v0``: draw a character on a board with a laser on the iiwa.

A laser pointer sits on the iiwa's flange; its beam (the tool's z axis) meets a
horizontal board below. The action is a velocity command for the 3rd and 5th joints
(0-based 2 and 4); 10 Hz, 50 steps (5 s). The drawn path is the laser point's trail; it
is scored against the reference character by the Hausdorff distance.

Board frame: origin at the laser point of the nominal pose, ``x`` along world ``+y``,
``y`` along world ``-x`` (towards the robot), so that a camera in front of the robot sees
characters upright.

Observation (float32, 7): the two joints' positions (rad) and velocities (rad/s), the
laser point ``(x, y)`` on the board (m), and the phase ``t / 50`` (the fraction of the
episode done). Reward per step: minus the distance (m) of the laser point to the
reference path. ``info``: ``hausdorff`` (m, the drawn trail so far against the whole
reference; after the last step the episode's score), ``character_height`` (m, the
character's height, the size that "10 %" refers to), ``hausdorff_ratio`` (their quotient),
``distance`` (m), ``laser_point`` and ``character``.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Callable
from itertools import pairwise
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from scipy.spatial.distance import directed_hausdorff

from tips_gym.core.spaces import FeedbackSpace
from tips_gym.tasks.adapter import RobosuiteEnv, lookahead_of
from tips_gym.tasks.characters import CHARACTERS, character_path, resample
from tips_gym.tasks.iiwa import IiwaPlanarJointEnv
from tips_gym.tasks.registry import Preset
from tips_gym.tasks.scene import Cue, Scene, TaskPointAnchor

__all__ = [
    "IiwaLaserDrawing",
    "IiwaLaserDrawingEnv",
    "LaserDrawingExpert",
    "hausdorff",
    "path_distance",
    "preset",
]

#: The nominal pose: joints 2 and 4 turned so that they move the laser point in two
#: independent directions (the Jacobian's singular values are about 1.0 and 0.95 m/rad).
NOMINAL_QPOS = (0.0, 0.65, 1.0, -1.89, -1.3, 1.2, 0.0)
BOARD_Z = 0.6  # height of the board's surface (m)
BOARD_HALF = 0.3  # half the board's side (m)
_SPACING = 0.002  # resampling for the Hausdorff distance (m)


def hausdorff(
    drawn: np.ndarray, reference: np.ndarray, spacing: float = _SPACING, *, resampled: bool = False
) -> float:
    """The symmetric Hausdorff distance (m) between two polylines, both resampled.

    Both are cut into pieces at most ``spacing`` long, so that the distance is that of
    the drawn *path*, not only of its vertices; ``resampled=True`` says that
    ``reference`` already is.

    Example:
        >>> square = np.array([[0, 0], [1, 0], [1, 1.0]])
        >>> hausdorff(square, square)
        0.0

    """
    a = resample(np.asarray(drawn, float), spacing)
    b = np.asarray(reference, float) if resampled else resample(np.asarray(reference), spacing)
    return float(max(directed_hausdorff(a, b)[0], directed_hausdorff(b, a)[0]))


def path_distance(point: np.ndarray, path: np.ndarray) -> float:
    """The distance (m) from ``point`` to the nearest point of the polyline ``path``."""
    a, b = path[:-1], path[1:]
    ab = b - a
    t = np.clip(np.einsum("ij,ij->i", point - a, ab) / np.maximum((ab * ab).sum(1), 1e-12), 0, 1)
    return float(np.min(np.linalg.norm(a + t[:, None] * ab - point, axis=1)))


class IiwaLaserDrawing(IiwaPlanarJointEnv):
    """The robosuite task: draw ``character`` with the laser point in 50 steps.

    Reward terms (per step): ``-distance`` of the laser point to the reference path (m).
    The score (``hausdorff`` in ``gym_info``) is the Hausdorff distance between the drawn
    trail and the reference. Success: the final Hausdorff distance at most 10 % of the
    character's height (reported, not terminating).

    Args:
        character: A key of :data:`~tips_gym.tasks.characters.CHARACTERS`.
        character_height: The character's height on the board (m, at least 0.15).
        max_joint_speed: ``|qdot|`` at ``|a| = 1`` (rad/s).
        init_noise: Uniform noise (rad) on every initial joint position.
        horizon: Steps per episode.
        model_timestep: MuJoCo's time step (s): 0.004 (25 sub-steps a control step)
            tracks the joint velocities within 0.01 rad/s of 0.002 at 37 % less time.
        **kwargs: Passed to :class:`~tips_gym.tasks.iiwa.IiwaPlanarJointEnv`.

    """

    def __init__(
        self,
        character: str = "S",
        *,
        character_height: float = 0.2,
        max_joint_speed: float = 0.5,
        init_noise: float = 0.002,
        horizon: int = 50,
        model_timestep: float = 0.004,
        **kwargs: Any,
    ) -> None:
        if not isinstance(character, str) or character not in CHARACTERS:
            raise ValueError(f"unknown character {character!r}; accepted are {sorted(CHARACTERS)}")
        if not (np.isfinite(character_height) and 0.15 <= character_height <= 0.4):
            raise ValueError(
                f"character_height must be between 0.15 and 0.4 m, got {character_height!r}"
            )
        self.character = character
        self.character_height = float(character_height)
        self._trail: list[np.ndarray] = []
        noise = {"magnitude": float(init_noise), "type": "uniform"} if init_noise else None
        super().__init__(
            moved_joints=(2, 4),
            max_joint_speed=max_joint_speed,
            initial_qpos=NOMINAL_QPOS,
            initialization_noise=noise,
            horizon=horizon,
            model_timestep=model_timestep,
            **kwargs,
        )

    # ------------------------------------------------------------------ robosuite task
    def _decorate_arena(self, arena: Any) -> None:
        """A white board, its surface at ``BOARD_Z``, under the laser."""
        board = ET.Element("body", name="board", pos=f"0.19 0.08 {BOARD_Z - 0.005:g}")
        ET.SubElement(
            board,
            "geom",
            name="board_surface",
            type="box",
            size=f"{BOARD_HALF:g} {BOARD_HALF:g} 0.005",
            rgba="0.95 0.95 0.93 1",
            contype="0",
            conaffinity="0",
            group="1",
        )
        ET.SubElement(
            board,
            "geom",
            name="board_stand",
            type="cylinder",
            pos=f"0 0 {-(BOARD_Z - 0.005) / 2:g}",
            size=f"0.03 {(BOARD_Z - 0.005) / 2:g}",
            rgba="0.4 0.4 0.42 1",
            contype="0",
            conaffinity="0",
            group="1",
        )
        arena.worldbody.append(board)

    def _setup_references(self) -> None:
        """The board geom, the board frame's origin and the reference path."""
        super()._setup_references()
        model = self.sim.model._model
        self.board_geom_id = int(
            mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "board_surface")
        )
        self._kin = mujoco.MjData(model)
        self.origin = np.zeros(2)
        self.origin = self._plane_point(np.asarray(NOMINAL_QPOS))
        path = character_path(self.character, self.character_height)
        low, high = path.min(0), path.max(0)
        self.reference = path - (low + high) / 2  # centred on the board's origin
        self._reference_fine = resample(self.reference, _SPACING)
        start = self.solve_ik(self.reference[0], np.asarray(NOMINAL_QPOS))
        self.set_initial_qpos(start)

    def _reset_internal(self) -> None:
        """Reset the robot; the trail starts at the laser point."""
        super()._reset_internal()
        self.sim.forward()
        self._trail = [self.laser_point()]

    def _after_step(self) -> None:
        """Add the laser point (the base has refreshed the poses) to the trail."""
        self._trail.append(self.laser_point())

    def reward(self, action: np.ndarray | None = None) -> float:
        """Minus the distance (m) of the laser point to the reference path."""
        return -path_distance(self._trail[-1], self.reference)

    def _check_success(self) -> bool:
        """The drawn trail is within 10 % of the character's height (Hausdorff)."""
        return self.timestep >= self.horizon and self.score() <= 0.1 * self.character_height

    # ------------------------------------------------------------------ laser geometry
    def laser_world_point(self) -> np.ndarray:
        """The laser point in the world (m): :meth:`laser_point` on the board's surface."""
        return self._to_world(self.laser_point())

    def laser_point(self) -> np.ndarray:
        """Where the tool's axis meets the board (``mujoco.mj_ray``), in the board frame.

        Off the board (never within the joint window) the axis' point on the board's
        plane is returned.
        """
        model, data = self.sim.model._model, self.sim.data._data
        origin = data.site_xpos[self.tool_site_id].copy()
        axis = data.site_xmat[self.tool_site_id].reshape(3, 3)[:, 2].copy()
        geomid = np.array([-1], dtype=np.int32)
        group = np.array([0, 1, 0, 0, 0, 0], dtype=np.uint8)
        dist = mujoco.mj_ray(model, data, origin, axis, group, 1, -1, geomid)
        if geomid[0] != self.board_geom_id:
            return self._plane_point(self.joint_positions())
        return self._to_board(origin + dist * axis)

    def _to_board(self, world: np.ndarray) -> np.ndarray:
        return np.array([world[1], -world[0]]) - self.origin

    def _plane_point(self, qpos: np.ndarray) -> np.ndarray:
        """The laser point on the board's plane for joint positions ``qpos`` (kinematics only)."""
        model, kin = self.sim.model._model, self._kin
        kin.qpos[self._qpos_index] = qpos
        mujoco.mj_kinematics(model, kin)
        origin = kin.site_xpos[self.tool_site_id]
        axis = kin.site_xmat[self.tool_site_id].reshape(3, 3)[:, 2]
        s = (BOARD_Z - origin[2]) / min(axis[2], -1e-6)
        return self._to_board(origin + s * axis)

    def laser_jacobian(self, qpos: np.ndarray) -> np.ndarray:
        """``d laser_point / d (q2, q4)`` (m/rad) at ``qpos``, by central differences."""
        jac = np.zeros((2, 2))
        for k, j in enumerate(self.moved_joints):
            dq = np.zeros(7)
            dq[j] = 1e-5
            jac[:, k] = (self._plane_point(qpos + dq) - self._plane_point(qpos - dq)) / 2e-5
        return jac

    def solve_ik(self, target: np.ndarray, qpos: np.ndarray, iterations: int = 8) -> np.ndarray:
        """Joint positions that put the laser on ``target``: ``qpos`` with joints 2 and 4 moved."""
        q = np.array(qpos, dtype=float)
        moved = list(self.moved_joints)
        for _ in range(iterations):
            error = np.asarray(target) - self._plane_point(q)
            if np.linalg.norm(error) < 1e-7:
                break
            q[moved] += np.linalg.solve(self.laser_jacobian(q), error)
        return q

    # ------------------------------------------------------------------ scoring
    @property
    def trail(self) -> np.ndarray:
        """The laser points so far (board frame, m): at reset and after every step."""
        return np.array(self._trail)

    def score(self) -> float:
        """The Hausdorff distance (m) of the trail so far to the whole reference."""
        return hausdorff(self.trail, self._reference_fine, resampled=True)

    def target(self, step: int) -> np.ndarray:
        """The reference point for the end of ``step`` steps, at constant speed along the path."""
        seg = np.linalg.norm(np.diff(self.reference, axis=0), axis=1)
        s = np.concatenate([[0.0], np.cumsum(seg)])
        along = s[-1] * min(max(step, 0), self.horizon) / self.horizon
        return np.array([np.interp(along, s, self.reference[:, i]) for i in range(2)])

    # ------------------------------------------------------------------ adapter protocol
    def gym_observation(self) -> np.ndarray:
        """Joints 2 and 4 (positions, velocities), the laser point, the phase."""
        phase = np.array([self.timestep / self.horizon])
        return np.concatenate([super().gym_observation(), self._trail[-1], phase])

    def gym_observation_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Joint limits, speed bounds, the board's plane (±1 m), the phase in [0, 1]."""
        low, high = super().gym_observation_bounds()
        return (np.concatenate([low, [-1.0, -1.0, 0.0]]), np.concatenate([high, [1.0, 1.0, 1.0]]))

    def gym_info(self) -> dict[str, Any]:
        """Score, character size and the laser point."""
        score = self.score()
        return {
            "character": self.character,
            "character_height": self.character_height,
            "hausdorff": score,
            "hausdorff_ratio": score / self.character_height,
            "distance": path_distance(self._trail[-1], self.reference),
            "laser_point": self._trail[-1].copy(),
        }

    def python_state(self) -> dict[str, Any]:
        """The base's state and the trail."""
        return {**super().python_state(), "trail": [p.copy() for p in self._trail]}

    def set_python_state(self, state: dict[str, Any]) -> None:
        """Restore the base's state and the trail."""
        super().set_python_state(state)
        self._trail = [p.copy() for p in state["trail"]]

    # ------------------------------------------------------------------ frames
    def render_camera_spec(self) -> mujoco.MjvCamera:
        """A camera in front of the robot, looking down at the board."""
        camera = mujoco.MjvCamera()
        camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        centre = self._to_world(np.zeros(2))
        camera.lookat[:] = [centre[0] - 0.12, centre[1], BOARD_Z + 0.2]
        camera.distance, camera.azimuth, camera.elevation = 1.05, 180.0, -62.0
        return camera

    def _to_world(self, board: np.ndarray, lift: float = 0.002) -> np.ndarray:
        x, y = np.asarray(board) + self.origin
        return np.array([-y, x, BOARD_Z + lift])

    def decorate_scene(self, scene: Any) -> None:
        """The faint reference, the drawn trail (red) and the beam, as scene geoms."""
        for a, b in pairwise(self.reference):
            _add_line(
                scene,
                self._to_world(a, 0.001),
                self._to_world(b, 0.001),
                0.007,
                (0.6, 0.75, 1.0, 1.0),
            )
        trail = self.trail
        for a, b in pairwise(trail):
            _add_line(
                scene,
                self._to_world(a, 0.006),
                self._to_world(b, 0.006),
                0.0035,
                (0.85, 0.05, 0.05, 1.0),
            )
        beam_from = self.sim.data._data.site_xpos[self.tool_site_id]
        _add_line(scene, beam_from, self._to_world(trail[-1]), 0.0015, (1.0, 0.1, 0.1, 0.6))


def _add_line(scene: Any, a: np.ndarray, b: np.ndarray, width: float, rgba: tuple) -> None:
    if scene.ngeom >= scene.maxgeom:
        return
    geom = scene.geoms[scene.ngeom]
    mujoco.mjv_initGeom(
        geom,
        mujoco.mjtGeom.mjGEOM_CAPSULE,
        np.zeros(3),
        np.zeros(3),
        np.eye(3).ravel(),
        np.asarray(rgba, np.float32),
    )
    mujoco.mjv_connector(
        geom, mujoco.mjtGeom.mjGEOM_CAPSULE, width, np.asarray(a, float), np.asarray(b, float)
    )
    scene.ngeom += 1


class IiwaLaserDrawingEnv(RobosuiteEnv):
    """``TIPS/IiwaLaserDrawing-v0``: the laser-drawing task as a Gymnasium env.

    Args:
        render_mode: ``None`` or ``"rgb_array"``.
        character: The reference character, a key of
            :data:`~tips_gym.tasks.characters.CHARACTERS`.
        width: Frame width (pixels).
        height: Frame height (pixels).
        **kwargs: Passed to :class:`IiwaLaserDrawing`.

    Example:
        >>> import gymnasium as gym, tips_gym
        >>> env = gym.make("TIPS/IiwaLaserDrawing-v0", character="L")
        >>> obs, info = env.reset(seed=0)
        >>> obs.shape, info["character_height"]
        ((7,), 0.2)

    """

    def __init__(
        self,
        render_mode: str | None = None,
        character: str = "S",
        *,
        width: int = 480,
        height: int = 480,
        **kwargs: Any,
    ) -> None:
        super().__init__(
            IiwaLaserDrawing,
            {"character": character, **kwargs},
            render_mode=render_mode,
            width=width,
            height=height,
        )


class LaserDrawingExpert:
    """Moves the laser point along the reference, the whole character in 50 steps.

    At step ``t`` (read from the observation's phase) the target is the reference point
    for ``t + 1 + lead`` steps at constant speed along the path. The expert solves the
    inverse kinematics of joints 2 and 4 for the target and commands the velocity that
    moves the controller's goal there in one step (clipped to the action box).

    Args:
        env: The laser-drawing env (wrapped or not).
        lead: Steps to aim ahead, to make up for the controller's lag.

    """

    def __init__(self, env: gym.Env[Any, Any], lead: float = 1.0) -> None:
        task = getattr(env.unwrapped, "task", None)
        if not isinstance(task, IiwaLaserDrawing):
            raise TypeError(f"LaserDrawingExpert needs the laser-drawing env, got {env!r}")
        self.env = env
        self.lead = float(lead)

    def __call__(self, obs: Any) -> np.ndarray:
        """The velocity command (float32, shape (2,)) for observation ``obs``."""
        task: IiwaLaserDrawing = self.env.unwrapped.task  # type: ignore[attr-defined]
        step = round(float(np.asarray(obs)[-1]) * task.horizon)
        target = _lerp_target(task, step + 1 + self.lead)
        goal = task.joint_goal
        q = task.solve_ik(target, goal, iterations=3)
        moved = list(task.moved_joints)
        command = (q[moved] - goal[moved]) * task.control_freq / task.max_joint_speed
        return np.clip(command, -1.0, 1.0).astype(np.float32)


def _lerp_target(task: IiwaLaserDrawing, steps: float) -> np.ndarray:
    lo = int(np.floor(steps))
    a, b = task.target(lo), task.target(lo + 1)
    return a + (steps - lo) * (b - a)


def _laser_space() -> FeedbackSpace:
    return FeedbackSpace.from_indices([4, 5], names=["laser_x", "laser_y"])


def _expert(env: gym.Env[Any, Any]) -> Callable[[Any], Any]:
    return LaserDrawingExpert(env)


def preset() -> Preset:
    """The TIPS preset of ``TIPS/IiwaLaserDrawing-v0`` (Table 1 settings)."""
    return Preset(
        env_id="TIPS/IiwaLaserDrawing-v0",
        space=_laser_space,
        wrapper={
            "error_constant": 0.02,
            "n_action_samples": 1000,
            "n_exploration_steps": 4000,
            "max_exploration_steps": 0,  # the paper's fixed model-learning phase
            "t_update": 10,
            "fdm_hidden": (32, 32),
            "policy_hidden": (32, 32),
            "learning_rate": 0.005,
            "batch_size": 32,
        },
        return_range=(-5.0, 0.0),
        expert=_expert,
        teacher_threshold=0.005,
        fps=10.0,
        people_fps=10.0,
        scene=Scene(
            (Cue("laser dot", "left", "right"), Cue("laser dot", "down", "up")),
            # the board's x is the world's y, its y the world's -x (_to_world)
            anchor=TaskPointAnchor("laser_world_point", ((0, 1, 0), (-1, 0, 0))),
        ),
        lookahead=lookahead_of,
        notes=(
            "Table 1 of the paper. Feedback coordinates: the laser point's x-y on the board "
            "(m). The observation carries the phase t/50, so that a state-feedback policy "
            "can draw a whole character. A person teaches at the task's own 10 steps a "
            "second (people_fps): a reaction time of 0.2-0.6 s spans 2-6 steps."
        ),
    )
