"""Fair simulated teachers of the paper's simulated tasks: intentions and internal models.

Each task gives its fair teachers (:mod:`tips_gym.feedback.fair`) one intention, shared
by both kinds, and an internal model for the action-space teacher, the rough belief a
person has of what the keys do:

- CartPole-v1: the change of the pole tip's velocity that the expert's next state would
  make; in action space, "move under the falling pole": push right when the tip should
  slow down (or turn left), else left.
- TIPS/ReacherFixedTarget-v0: the change of the fingertip's x-y that the expert's next
  state would make; in action space, the joint velocities that the arm's kinematic
  Jacobian says realise it, and a torque proportional to the change of joint velocity
  (kinematics without the arm's inertia or coupling).
- TIPS/ReacherFixedTargetVelocity-v0 (feedback on the fingertip's velocity): the
  change from the fingertip's velocity to the one that would reach the target in an
  arrival time, ``(target - fingertip) / arrival - v``; in action space, a torque
  proportional to the joint-velocity change the Jacobian says realises it.
- LunarLanderContinuous-v3: the heuristic lander's own corrections of the vertical and
  angular velocity (its corrections, not a look-ahead); in action space, "main
  engine to rise, side engines to turn", with three quarters of the heuristic's gains.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

from tips_gym.core.protocol import FeedbackSource
from tips_gym.feedback.competence import Episode
from tips_gym.feedback.fair import FairActionTeacher, FairStateTeacher, expert_intention
from tips_gym.feedback.lookahead import SimulatorLookahead
from tips_gym.feedback.teachers import NoiseModel
from tips_gym.tasks.experts import CartPoleExpert, LunarLanderExpert, ReacherExpert
from tips_gym.tasks.registry import get

__all__ = [
    "FAIR_TASKS",
    "GOALS",
    "cartpole_model",
    "fair_action_teacher",
    "fair_state_teacher",
    "lunar_lander_model",
    "reacher_model",
    "reacher_velocity_model",
]


def cartpole_model(obs: Any, change: np.ndarray) -> int:
    """Push right (1) when the tip's velocity should fall, else left (0)."""
    return 1 if change[0] < 0 else 0


#: The fingertip-velocity variant of Reacher (:data:`tips_gym.tasks.reacher.VELOCITY_ID`).
VELOCITY_ID = "TIPS/ReacherFixedTargetVelocity-v0"


def _jacobian(obs: np.ndarray) -> np.ndarray:
    """The arm's kinematic Jacobian (fingertip x-y by joint angle) at one observation."""
    q = np.arctan2(obs[2:4], obs[0:2])
    (l1, l2), q12 = ReacherExpert.links, q[0] + q[1]
    return np.array(
        [
            [-l1 * np.sin(q[0]) - l2 * np.sin(q12), -l2 * np.sin(q12)],
            [l1 * np.cos(q[0]) + l2 * np.cos(q12), l2 * np.cos(q12)],
        ]
    )


def _inverse_jacobian(obs: np.ndarray) -> np.ndarray:
    """The damped inverse of the arm's kinematic Jacobian at the observed joint angles."""
    jacobian = _jacobian(obs)
    return jacobian.T @ np.linalg.inv(jacobian @ jacobian.T + 1e-4 * np.eye(2))


class _ReacherModel:
    """Joint velocities from the kinematic Jacobian; torque ``gain`` times their change."""

    links = ReacherExpert.links

    def __init__(self, gain: float = 0.05, arrival: float = 0.25) -> None:
        self.gain, self.arrival = float(gain), float(arrival)

    def __call__(self, obs: Any, change: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float64)
        wanted = _inverse_jacobian(obs) @ (np.asarray(change) / self.arrival)
        return np.clip(self.gain * (wanted - obs[6:8]), -1.0, 1.0)


class _ReacherVelocityModel:
    """A change of fingertip velocity: torque ``gain`` times the joint-velocity change."""

    def __init__(self, gain: float = 0.05) -> None:
        self.gain = float(gain)

    def __call__(self, obs: Any, change: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float64)
        return np.clip(self.gain * (_inverse_jacobian(obs) @ np.asarray(change)), -1.0, 1.0)


reacher_model = _ReacherModel()
reacher_velocity_model = _ReacherVelocityModel()


def lunar_lander_model(obs: Any, change: np.ndarray) -> np.ndarray:
    """Main engine to rise, side engines to turn, with three quarters of the heuristic's gains."""
    rise, turn = np.asarray(change, dtype=np.float64)
    return np.clip(np.array([15.0 * rise - 1.0, -15.0 * turn]), -1.0, 1.0)


def _cartpole_intention(env: gym.Env[Any, Any]) -> Callable[[Any], Any]:
    return expert_intention(
        CartPoleExpert(env), SimulatorLookahead(env), get("CartPole-v1").space()
    )


def _to_target(obs: Any) -> np.ndarray:
    """The way from the fingertip to the target (minus the observed offset)."""
    return -np.asarray(obs, dtype=np.float64)[8:10]


def _reacher_intention(env: gym.Env[Any, Any]) -> Callable[[Any], Any]:
    return _to_target


class _VelocityToTarget:
    """``(target - fingertip) / arrival - v``: the fingertip velocity change wanted now."""

    def __init__(self, arrival: float = 0.25) -> None:
        self.arrival = float(arrival)

    def __call__(self, obs: Any) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float64)
        return -obs[8:10] / self.arrival - _jacobian(obs) @ obs[6:8]


def _reacher_velocity_intention(env: gym.Env[Any, Any]) -> Callable[[Any], Any]:
    return _VelocityToTarget()


def _lunar_lander_intention(env: gym.Env[Any, Any]) -> Callable[[Any], Any]:
    return LunarLanderExpert().corrections


#: Per task: (intention factory, internal model, perception noise).
FAIR_TASKS: dict[str, tuple[Callable[[gym.Env[Any, Any]], Callable[[Any], Any]], Any, float]] = {
    "CartPole-v1": (_cartpole_intention, cartpole_model, 0.0),
    "TIPS/ReacherFixedTarget-v0": (_reacher_intention, reacher_model, 0.0),
    VELOCITY_ID: (_reacher_velocity_intention, reacher_velocity_model, 0.0),
    "LunarLanderContinuous-v3": (_lunar_lander_intention, lunar_lander_model, 0.0),
}


def _task(env_id: str) -> tuple[Callable[[gym.Env[Any, Any]], Callable[[Any], Any]], Any, float]:
    if env_id not in FAIR_TASKS:
        raise ValueError(f"no fair teachers for {env_id!r}; accepted are {sorted(FAIR_TASKS)}")
    return FAIR_TASKS[env_id]


def fair_state_teacher(
    env: gym.Env[Any, Any],
    env_id: str,
    noise: str | NoiseModel = "non_expert",
    seed: int | None = None,
    perception: float | None = None,
    hold: float | None = None,
) -> FeedbackSource:
    """The task's fair state-space teacher on ``env`` (see :mod:`tips_gym.feedback.fair`).

    ``hold``: the HOLD band of :class:`~tips_gym.feedback.fair.FairStateTeacher` (in the
    feedback coordinates' units); default none, no HOLD key.
    """
    intention, _, default_perception = _task(env_id)
    return FairStateTeacher(
        intention(env),
        threshold=get(env_id).teacher_threshold,
        noise=noise,
        perception=default_perception if perception is None else perception,
        seed=seed,
        k=get(env_id).space().k,
        hold=hold,
    )


def fair_action_teacher(
    env: gym.Env[Any, Any],
    env_id: str,
    noise: str | NoiseModel = "non_expert",
    seed: int | None = None,
    perception: float | None = None,
    rotation: float = 0.0,
) -> FeedbackSource:
    """The task's fair action-space teacher on ``env``, sharing the state teacher's intention."""
    intention, model, default_perception = _task(env_id)
    return FairActionTeacher(
        intention(env),
        model,
        threshold=get(env_id).action_threshold,
        noise=noise,
        perception=default_perception if perception is None else perception,
        rotation=rotation,
        seed=seed,
        action_space=env.action_space,
    )


def _cartpole_goal(episode: Episode) -> bool:
    return episode.reward >= 475.0  # Gymnasium's threshold for solving CartPole-v1


def _reacher_goal(episode: Episode) -> bool:
    last = np.asarray(episode.observations[-10:], dtype=np.float64)
    return float(np.linalg.norm(last[:, 8:10], axis=1).mean()) <= 0.03


def _lunar_lander_goal(episode: Episode) -> bool:
    return episode.reward >= 200.0  # Gymnasium's threshold for solving the lander


#: Per task: whether an obeying agent's episode reached the goal
#: (:func:`tips_gym.study.competence.competent`).
GOALS: dict[str, Callable[[Episode], bool]] = {
    "CartPole-v1": _cartpole_goal,
    "TIPS/ReacherFixedTarget-v0": _reacher_goal,
    VELOCITY_ID: _reacher_goal,
    "LunarLanderContinuous-v3": _lunar_lander_goal,
}
