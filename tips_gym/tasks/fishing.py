"""``TIPS/IiwaFishing-v0``: the KUKA iiwa swings a ball on a thread into a cup.

A ball hangs from the end effector by a thread: a MuJoCo spatial tendon with a length
*limit* (``0 <= length <= THREAD_LENGTH``), which pulls only when taut, so the ball
swings like a pendulum and the thread goes slack when the ball is lifted or rests on
something. The ball moves only in the x-z plane (two slide joints, x and z, in the
world frame; it does not rotate), and collides only with the table, the cup and the
floor (not with the robot). A cup stands on a table in front of the robot, its centre
``CUP_X - BALL_START_X`` (about 35 cm) in x from where the ball hangs at the start, its
opening ``CUP_INNER_WIDTH`` (three ball diameters) wide.

The action ``a ∈ [-1, 1]^2`` is a velocity command for the iiwa's joints 1 and 3
(0-based; both turn about the world y axis in this pose), realised by
:class:`~tips_gym.tasks.iiwa.IiwaPlanarJointEnv` as an integrated JOINT_POSITION goal
(``qdot = a * 0.5 rad/s``). Control runs at 10 Hz, an episode lasts 30 s (300 steps).

Observation (float32, 10 numbers): joint 1 and 3 positions (rad) and velocities
(rad/s), the ball's x, z (m) and their velocities (m/s), and the end effector's x, z (m)
in the world frame. The end effector's x-z are the feedback coordinates; they are in the
observation (an exact function of the two joint positions, but stating them spares every
feedback space a forward kinematics).

Reward ``r_t = -‖a_t‖ - ‖ball_t - cup‖`` (``cup`` the centre of the cup's inside).
Success, ``info["success"]``: the ball's centre inside the cup (between its walls and
below its rim); it ends the episode (``terminated``).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

from tips_gym.core.spaces import FeedbackSpace
from tips_gym.tasks.adapter import RobosuiteEnv, lookahead_of
from tips_gym.tasks.iiwa import IiwaPlanarJointEnv
from tips_gym.tasks.registry import Preset
from tips_gym.tasks.scene import Cue, Scene, TaskPointAnchor

__all__ = [
    "FishingExpert",
    "IiwaFishing",
    "IiwaFishingEnv",
    "preset",
]

#: Geometry (m): the thread, the ball, the table and the cup (all in the x-z plane y = 0).
THREAD_LENGTH = 0.20
BALL_RADIUS = 0.02
BALL_MASS = 0.05
#: Viscous damping of the ball's slide joints (N s/m): a swing decays with ``e^{-t/2 s}``.
BALL_DAMPING = 0.05
TABLE_TOP = 0.80
TABLE_CENTRE_X = 0.25
TABLE_HALF_SIZE = (0.25, 0.30)
CUP_X = 0.22
CUP_INNER_WIDTH = 0.12  # three ball diameters
CUP_WALL = 0.01
CUP_HEIGHT = 0.08  # outside, bottom included
CUP_FLOOR = TABLE_TOP + CUP_WALL
CUP_RIM = TABLE_TOP + CUP_HEIGHT
#: The cup's centre: the middle of its inside, to which the reward measures the ball.
CUP_CENTRE = np.array([CUP_X, (CUP_FLOOR + CUP_RIM) / 2])
#: Where the ball hangs at the start without initialisation noise (robosuite's iiwa pose).
BALL_START_X = -0.131
#: Half-width (rad) of the uniform noise on joints 1 and 3 at reset.
JOINT_NOISE = 0.03
EPISODE_STEPS = 300
#: How far (rad) joints 1 and 3 may go from their start: over the cup needs ~1.2 on joint 3.
JOINT_WINDOW = 1.5
#: Episode returns that normalise to 0 and 1 (measured: doing nothing, the expert).
RETURN_RANGE = (-105.0, -35.0)
#: Differences (m) of the end effector one step ahead below which the teacher is silent.
TEACHER_THRESHOLD = 0.001

#: Observation layout.
OBS_NAMES = (
    "joint1", "joint3", "joint1_velocity", "joint3_velocity",
    "ball_x", "ball_z", "ball_vx", "ball_vz", "ee_x", "ee_z",
)  # fmt: skip
EE_INDICES = (8, 9)

_BALL_GROUP = "2"  # contype bit of the ball, the table and the cup
_BALL_AFFINITY = "3"  # the ball also touches the floor (contype 1), never the robot (contype 0)


def _vec(values: Any) -> str:
    return " ".join(f"{float(v):g}" for v in values)


def _cup_geoms() -> list[tuple[str, tuple[float, ...], tuple[float, ...]]]:
    """(name, position, half size) of the cup's bottom and four walls, relative to its base."""
    half, t, h = CUP_INNER_WIDTH / 2, CUP_WALL, CUP_HEIGHT
    outer = half + t
    return [
        ("bottom", (0.0, 0.0, t / 2), (outer, outer, t / 2)),
        ("wall_x0", (-(half + t / 2), 0.0, h / 2), (t / 2, outer, h / 2)),
        ("wall_x1", (half + t / 2, 0.0, h / 2), (t / 2, outer, h / 2)),
        ("wall_y0", (0.0, -(half + t / 2), h / 2), (half, t / 2, h / 2)),
        ("wall_y1", (0.0, half + t / 2, h / 2), (half, t / 2, h / 2)),
    ]


def _hide_robot_collision_geoms(model: mujoco.MjModel) -> None:
    """Make the robot's collision meshes (group 0) transparent in rendered frames."""
    for geom in range(model.ngeom):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, geom) or ""
        body = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, model.geom_bodyid[geom]) or ""
        if model.geom_group[geom] == 0 and (name + body).startswith("robot0_"):
            model.geom_rgba[geom, 3] = 0.0


class IiwaFishing(IiwaPlanarJointEnv):
    """The robosuite fishing task: a ball on a thread from the iiwa's tool, a cup on a table.

    Reward terms (per step): ``-‖a‖`` (the normalised velocity command) and
    ``-‖ball - cup‖`` (m, in the x-z plane, to :data:`CUP_CENTRE`). Success: the ball's
    centre lies between the cup's walls and between its floor and rim; it terminates.

    Args:
        joint_noise: Half-width (rad) of the uniform noise on joints 1 and 3 at reset
            (the ball starts at rest, hanging straight down).
        horizon: Steps per episode.
        **kwargs: Passed to :class:`~tips_gym.tasks.iiwa.IiwaPlanarJointEnv`.

    Example:
        >>> task = IiwaFishing()
        >>> _ = task.reset()
        >>> bool(task.ball_xz()[1] < task.eef_xz()[1])
        True

    """

    terminate_on_success = True

    def __init__(
        self, *, joint_noise: float = JOINT_NOISE, horizon: int = EPISODE_STEPS, **kwargs: Any
    ) -> None:
        if not (np.isfinite(joint_noise) and 0 <= joint_noise <= 0.1):
            raise ValueError(
                f"joint_noise must be a number of rad in [0, 0.1] (more could put the ball's "
                f"start within 30 cm of the cup), got {joint_noise!r}"
            )
        self.joint_noise = float(joint_noise)
        kwargs.setdefault("initialization_noise", None)
        kwargs.setdefault("joint_window", JOINT_WINDOW)
        super().__init__(moved_joints=(1, 3), horizon=horizon, **kwargs)

    # ------------------------------------------------------------------ robosuite task
    def _decorate_arena(self, arena: Any) -> None:
        """Add the table, the cup and the ball (two slide joints: x and z)."""
        world = arena.worldbody
        table = ET.SubElement(world, "body", name="fishing_table", pos=_vec((TABLE_CENTRE_X, 0, 0)))
        hx, hy = TABLE_HALF_SIZE
        ET.SubElement(
            table, "geom", name="fishing_table_top", type="box",
            pos=_vec((0, 0, TABLE_TOP - 0.02)), size=_vec((hx, hy, 0.02)),
            rgba="0.55 0.42 0.3 1", contype=_BALL_GROUP, conaffinity=_BALL_GROUP,
        )  # fmt: skip
        for i, (sx, sy) in enumerate(((-1, -1), (-1, 1), (1, -1), (1, 1))):
            ET.SubElement(
                table, "geom", name=f"fishing_table_leg{i}", type="box",
                pos=_vec((sx * (hx - 0.03), sy * (hy - 0.03), (TABLE_TOP - 0.04) / 2)),
                size=_vec((0.02, 0.02, (TABLE_TOP - 0.04) / 2)), rgba="0.4 0.3 0.2 1",
                contype="0", conaffinity="0",
            )  # fmt: skip
        cup = ET.SubElement(world, "body", name="fishing_cup", pos=_vec((CUP_X, 0, TABLE_TOP)))
        for name, pos, size in _cup_geoms():
            ET.SubElement(
                cup, "geom", name=f"fishing_cup_{name}", type="box", pos=_vec(pos),
                size=_vec(size), rgba="0.2 0.45 0.85 1", contype=_BALL_GROUP,
                conaffinity=_BALL_GROUP,
            )  # fmt: skip
        ball = ET.SubElement(world, "body", name="fishing_ball", pos="0 0 0")
        for axis, direction in (("x", "1 0 0"), ("z", "0 0 1")):
            ET.SubElement(
                ball, "joint", name=f"fishing_ball_{axis}", type="slide", axis=direction,
                damping=f"{BALL_DAMPING:g}", limited="false",
            )  # fmt: skip
        ET.SubElement(
            ball, "geom", name="fishing_ball_geom", type="sphere", size=f"{BALL_RADIUS:g}",
            mass=f"{BALL_MASS:g}", rgba="0.9 0.15 0.1 1", friction="0.3 0.005 0.0001",
            contype=_BALL_GROUP, conaffinity=_BALL_AFFINITY,
        )  # fmt: skip
        ET.SubElement(ball, "site", name="fishing_ball_site", size="0.004", rgba="0 0 0 0")

    def _load_model(self) -> None:
        """Build the scene, then tie the thread (a length-limited tendon) to the tool."""
        super()._load_model()
        tool_site = self.robots[0].gripper["right"].important_sites["grip_site"]
        thread = ET.SubElement(
            self.model.tendon, "spatial", name="fishing_thread", limited="true",
            range=f"0 {THREAD_LENGTH:g}", width="0.0015", rgba="0.1 0.1 0.1 1",
        )  # fmt: skip
        ET.SubElement(thread, "site", site=tool_site)
        ET.SubElement(thread, "site", site="fishing_ball_site")

    def _setup_references(self) -> None:
        """Look up the ball's joints and site."""
        super()._setup_references()
        model = self.sim.model._model
        joints = [
            mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, f"fishing_ball_{axis}")
            for axis in "xz"
        ]
        self._ball_qpos = np.array([model.jnt_qposadr[j] for j in joints])
        self._ball_qvel = np.array([model.jnt_dofadr[j] for j in joints])
        self._ball_site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "fishing_ball_site")
        _hide_robot_collision_geoms(model)

    def _reset_internal(self) -> None:
        """Noise on joints 1 and 3 (from ``self.rng``), then the ball hangs still below the tool."""
        robot = self.robots[0]
        nominal = (
            np.asarray(robot.robot_model.init_qpos, float)
            if self._initial_qpos is None
            else self._initial_qpos.copy()
        )
        qpos = nominal.copy()
        qpos[list(self.moved_joints)] += self.rng.uniform(-1.0, 1.0, 2) * self.joint_noise
        robot.init_qpos = qpos
        super()._reset_internal()
        data = self.sim.data._data
        mujoco.mj_forward(self.sim.model._model, data)
        x, z = self.eef_xz()
        data.qpos[self._ball_qpos] = (x, z - THREAD_LENGTH)
        data.qvel[self._ball_qvel] = 0.0
        mujoco.mj_forward(self.sim.model._model, data)

    def reward(self, action: np.ndarray | None = None) -> float:
        """``-‖a‖ - ‖ball - cup‖``."""
        effort = 0.0 if action is None else float(np.linalg.norm(np.clip(action, -1.0, 1.0)))
        return -effort - self.ball_to_cup()

    def _check_success(self) -> bool:
        """The ball's centre between the cup's walls, above its floor and below its rim."""
        x, z = self.ball_xz()
        return bool(abs(x - CUP_X) < CUP_INNER_WIDTH / 2 and CUP_FLOOR < z < CUP_RIM)

    # ------------------------------------------------------------------ helpers
    def ball_xz(self) -> np.ndarray:
        """The ball's x and z (m)."""
        return np.array(self.sim.data._data.qpos[self._ball_qpos])

    def ball_velocity(self) -> np.ndarray:
        """The ball's x and z velocities (m/s)."""
        return np.array(self.sim.data._data.qvel[self._ball_qvel])

    def ball_to_cup(self) -> float:
        """Distance (m) from the ball's centre to the cup's centre, in the x-z plane."""
        return float(np.linalg.norm(self.ball_xz() - CUP_CENTRE))

    def thread_span(self) -> float:
        """Straight-line distance (m) from the tool to the ball (below the length: slack)."""
        ball = self.sim.data._data.site_xpos[self._ball_site]
        return float(np.linalg.norm(self.eef_position() - ball))

    # ------------------------------------------------------------------ adapter protocol
    def gym_observation(self) -> np.ndarray:
        """Joints 1, 3: positions, velocities; ball x, z and velocities; end effector x, z."""
        return np.concatenate(
            [
                self.moved_joint_positions(),
                self.moved_joint_velocities(),
                self.ball_xz(),
                self.ball_velocity(),
                self.eef_xz(),
            ]
        )

    def gym_observation_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Joint limits and speeds (from the base), then generous bounds on positions and speeds.

        Positions (m) lie in ``x ∈ [-2, 2]``, ``z ∈ [-0.5, 2.5]`` (the arm reaches 1.3 m
        from its shoulder); ball speeds in ``[-10, 10]`` m/s.
        """
        low, high = super().gym_observation_bounds()
        position_low, position_high = np.array([-2.0, -0.5]), np.array([2.0, 2.5])
        speed = np.full(2, 10.0)
        return (
            np.concatenate([low, position_low, -speed, position_low]),
            np.concatenate([high, position_high, speed, position_high]),
        )

    def gym_info(self) -> dict[str, Any]:
        """``success`` (the ball in the cup) and ``distance`` (ball to cup centre, m)."""
        return {"success": self._check_success(), "distance": self.ball_to_cup()}

    def render_camera_spec(self) -> mujoco.MjvCamera:
        """A free camera looking at the x-z plane from the side (along +y)."""
        camera = mujoco.MjvCamera()
        camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        camera.lookat[:] = (0.0, 0.0, 1.0)
        camera.distance = 1.9
        camera.azimuth = 90.0
        camera.elevation = -8.0
        return camera


def _perp(v: np.ndarray) -> np.ndarray:
    """How a point at ``v`` from an axis along +y moves per radian: ``(v_z, -v_x)``."""
    return np.array([v[1], -v[0]])


class FishingExpert:
    """A scripted expert: go above the cup, let the swing settle, lower the ball in.

    It steers the end effector to a target with a proportional law
    (``v = gain * (target - ee)``, turned into joint velocities with the arm's planar
    Jacobian and scaled to fit ``[-1, 1]``). The target's x is the cup's centre. Its
    height depends on a misalignment ``d = max(|ball_x - cup_x|, |ee_x - cup_x|) +
    swing_weight * |ball_vx|`` (the last term stands for the swing's amplitude): at
    ``d >= far`` the target is high enough for the hanging ball to clear the rim by
    ``clearance``; it sinks linearly as ``d`` shrinks and reaches the bottom (below the
    rim) at ``d <= near``. So the arm carries the ball over the cup, hovers while the
    ball still swings, and lowers it once the swing has settled. Once the ball is over
    the opening and at the rim it keeps lowering. A smooth target (no switch) is easier
    for a policy to imitate than a phase switch. It reads only the observation; the
    arm's geometry (shoulder and elbow axes) is taken from the env at construction.

    Args:
        env: A ``TIPS/IiwaFishing-v0`` env (wrapped or not), reset at least once.
        gain: Proportional gain (1/s).
        clearance: Height (m) of the hanging ball's bottom above the rim while carried.
        near: Misalignment (m) at or below which the target is at the bottom.
        far: Misalignment (m) at or above which the target is at the carrying height.
        swing_weight: Seconds; weighs the ball's x speed into the misalignment.

    Example:
        >>> import gymnasium as gym
        >>> env = gym.make("TIPS/IiwaFishing-v0")
        >>> obs, _ = env.reset(seed=0)
        >>> expert = FishingExpert(env)
        >>> expert(obs).shape
        (2,)

    """

    def __init__(
        self,
        env: gym.Env[Any, Any],
        *,
        gain: float = 3.0,
        clearance: float = 0.03,
        near: float = 0.01,
        far: float = 0.045,
        swing_weight: float = 0.15,
    ) -> None:
        task = getattr(env.unwrapped, "task", None)
        if not isinstance(task, IiwaFishing):
            raise TypeError(f"FishingExpert needs a TIPS/IiwaFishing-v0 env, got {env!r}")
        if not 0 <= near < far:
            raise ValueError(f"near and far must satisfy 0 <= near < far, got {near!r}, {far!r}")
        data = task.sim.data._data
        joints = [task.robots[0]._ref_joint_indexes[j] for j in task.moved_joints]
        self._shoulder = np.array(data.xanchor[joints[0]][[0, 2]])
        self._elbow_ref = np.array(data.xanchor[joints[1]][[0, 2]])
        self._q1_ref = float(task.moved_joint_positions()[0])
        self._signs = np.sign([data.xaxis[j][1] for j in joints])
        self._speed = task.max_joint_speed
        self.gain, self.clearance = float(gain), float(clearance)
        self.near, self.far, self.swing_weight = float(near), float(far), float(swing_weight)
        self.high = CUP_RIM + BALL_RADIUS + THREAD_LENGTH + self.clearance
        self.low = CUP_FLOOR + BALL_RADIUS + THREAD_LENGTH - 0.04

    def jacobian(self, obs: np.ndarray) -> np.ndarray:
        """``d(ee_x, ee_z) / d(q1, q3)`` at the observation (2 x 2)."""
        ee = np.asarray(obs[8:10], float)
        angle = float(obs[0]) - self._q1_ref
        c, s = np.cos(angle), np.sin(angle)
        rotate = np.array([[c, s], [-s, c]])  # a turn about +y, in (x, z)
        elbow = self._shoulder + rotate @ (self._elbow_ref - self._shoulder)
        columns = [self._signs[0] * _perp(ee - self._shoulder), self._signs[1] * _perp(ee - elbow)]
        return np.stack(columns, axis=1)

    def target(self, obs: np.ndarray) -> np.ndarray:
        """Where the expert steers the end effector now: ``(x, z)`` in m."""
        ball_x, ball_z, ball_vx, ee_x = float(obs[4]), float(obs[5]), float(obs[6]), float(obs[8])
        over_opening = abs(ball_x - CUP_X) < CUP_INNER_WIDTH / 2 - BALL_RADIUS
        if over_opening and ball_z < CUP_RIM + 0.005:
            return np.array([CUP_X, self.low])
        misalignment = max(abs(ball_x - CUP_X), abs(ee_x - CUP_X)) + self.swing_weight * abs(
            ball_vx
        )
        height = np.clip((misalignment - self.near) / (self.far - self.near), 0.0, 1.0)
        return np.array([CUP_X, self.low + (self.high - self.low) * height])

    def __call__(self, obs: Any) -> np.ndarray:
        """The normalised joint velocity command (float32, shape ``(2,)``)."""
        obs = np.asarray(obs, dtype=np.float64)
        velocity = self.gain * (self.target(obs) - obs[8:10])
        command = np.linalg.solve(self.jacobian(obs), velocity) / self._speed
        return (command / max(1.0, float(np.max(np.abs(command))))).astype(np.float32)


class IiwaFishingEnv(RobosuiteEnv):
    """``TIPS/IiwaFishing-v0``: :class:`IiwaFishing` as a Gymnasium env.

    Args:
        render_mode: ``None`` or ``"rgb_array"``.
        width: Frame width in pixels.
        height: Frame height in pixels.
        **task_kwargs: Passed to :class:`IiwaFishing` (e.g. ``joint_noise``).

    Example:
        >>> import gymnasium as gym
        >>> import tips_gym  # noqa: F401
        >>> env = gym.make("TIPS/IiwaFishing-v0")
        >>> obs, info = env.reset(seed=0)
        >>> obs.shape, info["success"]
        ((10,), False)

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
            IiwaFishing, task_kwargs, render_mode=render_mode, width=width, height=height
        )


def _ee_xz(obs: np.ndarray) -> np.ndarray:
    """The end effector's x, z (m) from a batch of observations: shape ``(n, 2)``."""
    return np.asarray(obs)[:, list(EE_INDICES)].astype(np.float64)


def _space() -> FeedbackSpace:
    return FeedbackSpace.from_indices(list(EE_INDICES), names=["ee_x", "ee_z"])


def _expert(env: gym.Env[Any, Any]) -> Callable[[Any], Any]:
    return FishingExpert(env)


def preset() -> Preset:
    """The TIPS settings of ``TIPS/IiwaFishing-v0`` (paper Table 1)."""
    return Preset(
        env_id="TIPS/IiwaFishing-v0",
        space=_space,
        wrapper={
            "error_constant": 0.05,
            "n_action_samples": 1000,
            "n_exploration_steps": 4000,
            "max_exploration_steps": 0,  # the paper's fixed model-learning phase
            "t_update": 10,
            "fdm_hidden": (32, 32),
            "policy_hidden": (32, 32),
            "learning_rate": 0.005,
            "batch_size": 32,
        },
        return_range=RETURN_RANGE,
        expert=_expert,
        teacher_threshold=TEACHER_THRESHOLD,
        fps=10.0,
        people_fps=10.0,
        scene=Scene(
            (Cue("cup", "left", "right"), Cue("cup", "down", "up")),
            anchor=TaskPointAnchor("eef_position", ((1, 0, 0), (0, 0, 1))),
        ),
        lookahead=lookahead_of,
        notes=(
            "Table 1 of the paper. Feedback on the end effector's x and z (observation "
            "entries 8 and 9). The simulated teacher looks ahead exactly (the adapter steps "
            "a copy of the simulation). Returns are normalised between doing nothing for "
            "the whole episode and the scripted expert, which puts the ball in the cup "
            "in about 3 s. A person teaches at the task's own 10 steps a second "
            "(people_fps): a reaction time of 0.2-0.6 s spans 2-6 steps."
        ),
    )
