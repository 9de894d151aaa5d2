"""The any-env suite: Gymnasium environments without a preset, each with a feedback rule.

Each entry is what a new user writes for their own environment from the documented
protocol: the feedback coordinates (a :class:`~tips_gym.FeedbackSpace` on the flattened
observation), an error constant, and a rule that says from an observation which way
each coordinate should move (``h`` in ``{-1, 0, 1}``). The rule also has a controller,
the action a user would take for that ``h`` knowing the action's meaning. The rule's
return as that controller is the reference the policy taught with the rule is measured
against (:mod:`tips_gym.study.anyenv`).

Gymnasium-Robotics registers its environments on import; :func:`make` imports it for the
``FetchPush`` and ``PointMaze`` entries.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

from tips_gym.core.spaces import FeedbackSpace

__all__ = ["SUITE", "SuiteEnv", "make"]

#: The Reacher arm's link lengths (metres), as in Gymnasium's ``reacher.xml``.
REACHER_LINKS = (0.1, 0.11)

#: The Swimmer rule's joint amplitude (radians).
SWIMMER_AMPLITUDE = 0.8


def _sign(x: Any, dead: float) -> np.ndarray:
    """``sign(x)`` where ``|x| > dead``, else 0, as int8."""
    x = np.atleast_1d(np.asarray(x, dtype=np.float64))
    return np.where(np.abs(x) > dead, np.sign(x), 0.0).astype(np.int8)


@dataclass(frozen=True)
class SuiteEnv:
    """One environment of the suite and its feedback rule.

    Attributes:
        env_id: The Gymnasium id.
        kind: What the suite covers with it (classic control, MuJoCo, Fetch, ...).
        indices: The feedback coordinates' positions in the flattened observation.
        names: Their names.
        error_scale: ``e`` as a multiple of one step's change of each coordinate under
            random actions (:func:`tips_gym.core.change.one_step_change`, its ``rms``),
            as the docs suggest choosing it.
        rule: ``obs -> h``, the feedback.
        controller: ``(obs, h) -> action``, the rule as a controller.
        success: Whether the measure is the success rate (``info["is_success"]`` or
            ``info["success"]`` at the episode's end) instead of the return.
        kwargs: Passed to :func:`gymnasium.make`.

    """

    env_id: str
    kind: str
    indices: tuple[int, ...]
    names: tuple[str, ...]
    rule: Callable[[Any], np.ndarray]
    controller: Callable[[Any, np.ndarray], Any]
    success: bool = False
    kwargs: dict[str, Any] = field(default_factory=dict)
    error_scale: float = 3.0

    def space(self) -> FeedbackSpace:
        """The feedback coordinates as a :class:`~tips_gym.FeedbackSpace`."""
        return FeedbackSpace.from_indices(list(self.indices), names=list(self.names))


def make(spec: SuiteEnv) -> gym.Env[Any, Any]:
    """The suite entry's environment (Gymnasium-Robotics imported when it needs it)."""
    if spec.env_id.startswith(("Fetch", "PointMaze")):
        import gymnasium_robotics

        gym.register_envs(gymnasium_robotics)
    return gym.make(spec.env_id, **spec.kwargs)


# ---------------------------------------------------------------------- the rules


def pendulum(obs: Any) -> np.ndarray:
    """Pendulum: pump energy while it hangs, then hold it up (feedback on ``θ̇``)."""
    cos, sin, rate = obs
    angle = np.arctan2(sin, cos)
    if cos > 0.8:  # near the top: a proportional rate toward upright
        return _sign(-4.0 * angle - rate, 0.05)
    energy = 0.5 * rate**2 + 10.0 * (cos - 1.0)  # 0 at rest at the top
    if energy < 0:
        return np.array([1 if rate >= 0 else -1], dtype=np.int8)
    return _sign(-rate, 0.5)


def mountain_car(obs: Any) -> np.ndarray:
    """Mountain car: speed up the way it already goes (feedback on the velocity)."""
    return np.array([1 if obs[1] >= 0 else -1], dtype=np.int8)


def acrobot(obs: Any) -> np.ndarray:
    """Acrobot: swing the lower link the way it turns (feedback on ``θ̇₂``)."""
    return np.array([1 if obs[5] >= 0 else -1], dtype=np.int8)


def inverted_pendulum(obs: Any) -> np.ndarray:
    """Inverted pendulum: a pole rate that rights the pole (feedback on ``θ̇``)."""
    _, angle, cart_rate, rate = obs
    return _sign(-5.0 * angle - 0.3 * cart_rate - rate, 0.05)


def reacher(obs: Any) -> np.ndarray:
    """Reacher: move the fingertip toward the target (feedback on fingertip − target)."""
    return -_sign(obs[8:10], 0.02)


def reacher_controller(obs: Any, h: np.ndarray) -> np.ndarray:
    """Torques along the arm's Jacobian transpose for the asked move, with damping."""
    q1, q2 = np.arctan2(obs[2], obs[0]), np.arctan2(obs[3], obs[1])
    l1, l2 = REACHER_LINKS
    s1, c1, s12, c12 = np.sin(q1), np.cos(q1), np.sin(q1 + q2), np.cos(q1 + q2)
    jacobian = np.array([[-l1 * s1 - l2 * s12, -l2 * s12], [l1 * c1 + l2 * c12, l2 * c12]])
    return np.clip(jacobian.T @ h - 0.05 * np.asarray(obs[6:8]), -1.0, 1.0)


def fetch_push(obs: Any) -> np.ndarray:
    """Fetch push: go behind the block, then push it to the goal (feedback on the gripper)."""
    grip, block = obs["observation"][:3], obs["observation"][3:6]
    goal = obs["desired_goal"]
    way = goal[:2] - block[:2]
    way = way / (np.linalg.norm(way) + 1e-9)
    behind = np.r_[block[:2] - 0.06 * way, block[2]]
    offset = grip[:2] - block[:2]
    along = float(np.dot(offset, way))
    aligned = along < -0.02 and np.linalg.norm(offset - along * way) < 0.015
    if aligned and abs(grip[2] - block[2]) < 0.02:
        target = np.r_[goal[:2] - 0.02 * way, block[2]]
    elif np.linalg.norm(grip[:2] - behind[:2]) > 0.03:
        target = np.r_[behind[:2], block[2] + 0.08]  # above the block's back, then down
    else:
        target = behind
    return _sign(target - grip, 0.005)


def swimmer(obs: Any) -> np.ndarray:
    """Swimmer: a travelling wave from the tail (feedback on both joints' velocities).

    The second joint swings between ±0.8 rad (it keeps turning the way it turns until
    it passes the bound); the first turns against the second's side, a quarter period
    behind, which drives the body forward.
    """
    q2, w2 = obs[2], obs[7]
    second = 1 if q2 < -SWIMMER_AMPLITUDE else -1 if q2 > SWIMMER_AMPLITUDE else (
        1 if w2 >= 0 else -1
    )  # fmt: skip
    first = -1 if q2 >= 0 else 1
    return np.array([first, second], dtype=np.int8)


def point_maze(obs: Any) -> np.ndarray:
    """Point maze: a velocity toward the goal (feedback on the ball's velocity)."""
    state, goal = obs["observation"], obs["desired_goal"]
    wanted = np.clip(2.0 * (goal - state[:2]), -1.0, 1.0)
    return _sign(wanted - state[2:4], 0.1)


def _scaled(scale: float) -> Callable[[Any, np.ndarray], np.ndarray]:
    return lambda obs, h: scale * np.asarray(h, dtype=np.float32)


def _discrete(obs: Any, h: np.ndarray) -> int:
    return int(1 + h[0])  # 0, 1, 2: push one way, nothing, the other way


def _gripper(obs: Any, h: np.ndarray) -> np.ndarray:
    return np.r_[np.asarray(h, dtype=np.float32), 0.0]


#: The suite, by name.
SUITE: dict[str, SuiteEnv] = {
    s.env_id: s
    for s in (
        SuiteEnv("Pendulum-v1", "classic control", (2,), ("angular_velocity",), pendulum,
                 _scaled(2.0)),
        SuiteEnv("MountainCarContinuous-v0", "classic control", (1,), ("velocity",),
                 mountain_car, _scaled(1.0)),
        SuiteEnv("MountainCar-v0", "classic control, Discrete", (1,), ("velocity",),
                 mountain_car, _discrete),
        SuiteEnv("Acrobot-v1", "classic control, Discrete", (5,), ("link2_angular_velocity",),
                 acrobot, _discrete),
        SuiteEnv("InvertedPendulum-v5", "MuJoCo", (3,), ("pole_angular_velocity",),
                 inverted_pendulum, _scaled(-3.0)),
        SuiteEnv("Reacher-v5", "MuJoCo manipulation", (8, 9), ("to_target_x", "to_target_y"),
                 reacher, reacher_controller),
        SuiteEnv("Swimmer-v5", "MuJoCo locomotion", (6, 7),
                 ("joint1_velocity", "joint2_velocity"), swimmer, _scaled(1.0)),
        SuiteEnv("FetchPush-v4", "Gymnasium-Robotics Fetch, Dict observation", (6, 7, 8),
                 ("gripper_x", "gripper_y", "gripper_z"), fetch_push,
                 _gripper, success=True),
        SuiteEnv("PointMaze_Open-v3", "Gymnasium-Robotics maze, Dict observation", (6, 7),
                 ("velocity_x", "velocity_y"), point_maze, _scaled(1.0),
                 success=True, kwargs={"continuing_task": False}),
    )
}  # fmt: skip
