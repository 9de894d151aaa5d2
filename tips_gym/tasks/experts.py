"""Experts: controllers that solve a task, used by the simulated teachers.

An expert is a callable ``obs -> action`` on one observation.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg

__all__ = ["CartPoleExpert", "CartPoleParameters", "LunarLanderExpert", "ReacherExpert"]


@dataclass(frozen=True)
class CartPoleParameters:
    """The physical constants of Gymnasium's ``CartPole`` (its defaults).

    Attributes:
        gravity: Gravitational acceleration (m/s²).
        masscart: Mass of the cart (kg).
        masspole: Mass of the pole (kg).
        length: Half the pole's length (m).
        force_mag: The force of one push (N).
        tau: Seconds between state updates.
        kinematics_integrator: ``"euler"`` (explicit) or anything else (semi-implicit),
            as in Gymnasium.

    """

    gravity: float = 9.8
    masscart: float = 1.0
    masspole: float = 0.1
    length: float = 0.5
    force_mag: float = 10.0
    tau: float = 0.02
    kinematics_integrator: str = "euler"

    @classmethod
    def from_env(cls, env: Any) -> CartPoleParameters:
        """Read the constants from a CartPole env (or any wrapper around one).

        Raises:
            TypeError: When the unwrapped env lacks CartPole's physical attributes.

        """
        unwrapped = getattr(env, "unwrapped", env)
        names = ("gravity", "masscart", "masspole", "length", "force_mag", "tau")
        missing = [name for name in names if not hasattr(unwrapped, name)]
        if missing:
            raise TypeError(
                f"CartPoleExpert needs a CartPole env; {type(unwrapped).__name__} lacks the "
                f"attributes {missing}. Accepted are gym.make('CartPole-v1') or env=None "
                "for Gymnasium's default constants"
            )
        values = {name: float(getattr(unwrapped, name)) for name in names}
        integrator = str(getattr(unwrapped, "kinematics_integrator", "euler"))
        return cls(**values, kinematics_integrator=integrator)


def _linear_model(p: CartPoleParameters) -> tuple[np.ndarray, np.ndarray]:
    """Discrete-time ``(A, B)`` of CartPole linearised at rest, upright.

    The state is ``(x, x_dot, theta, theta_dot)`` and the input ``u`` in ``[-1, 1]``
    scales the push: the force is ``u * force_mag``.
    """
    total_mass = p.masscart + p.masspole
    denom = p.length * (4.0 / 3.0 - p.masspole / total_mass)
    # Accelerations (x_acc, theta_acc) = K_pos @ (x, theta) + b * force, at theta = 0.
    theta_acc_per_theta = p.gravity / denom
    theta_acc_per_force = -1.0 / (total_mass * denom)
    ratio = p.masspole * p.length / total_mass
    k_pos = np.array([[0.0, -ratio * theta_acc_per_theta], [0.0, theta_acc_per_theta]])
    b = np.array([1.0 / total_mass - ratio * theta_acc_per_force, theta_acc_per_force])
    b = b * p.force_mag
    tau, eye = p.tau, np.eye(2)
    # Positions p, velocities v: v' = v + tau * (K p + b u).
    # Explicit Euler: p' = p + tau * v.  Semi-implicit: p' = p + tau * v'.
    a_vel = np.hstack([tau * k_pos, eye])
    b_vel = tau * b[:, None]
    if p.kinematics_integrator == "euler":
        a_pos, b_pos = np.hstack([eye, tau * eye]), np.zeros((2, 1))
    else:
        a_pos, b_pos = np.hstack([eye, np.zeros((2, 2))]) + tau * a_vel, tau * b_vel
    # Stack as (positions, velocities), then reorder to (x, x_dot, theta, theta_dot).
    order = [0, 2, 1, 3]
    a = np.vstack([a_pos, a_vel])[np.ix_(order, order)]
    b_full = np.vstack([b_pos, b_vel])[order]
    return a, b_full


class CartPoleExpert:
    """An LQR controller for Gymnasium's ``CartPole-v1`` (0 = push left, 1 = push right).

    The equations of motion are linearised around the upright rest state, discretised
    with the env's integrator and time step, and the discrete algebraic Riccati
    equation gives the gain ``K``. The expert pushes right when ``-K s > 0``.

    Args:
        env: A CartPole env whose physical constants to use; ``None`` for Gymnasium's
            defaults.
        state_cost: The diagonal of the LQR state cost ``Q`` over
            ``(x, x_dot, theta, theta_dot)``.
        action_cost: The LQR input cost ``R`` (the input is the push in ``[-1, 1]``).

    Example:
        >>> import numpy as np
        >>> expert = CartPoleExpert()
        >>> expert(np.array([0.0, 0.0, 0.05, 0.0]))  # pole leans right: push right
        1

    """

    def __init__(
        self,
        env: Any = None,
        *,
        state_cost: tuple[float, float, float, float] = (1.0, 1.0, 10.0, 1.0),
        action_cost: float = 1.0,
    ) -> None:
        q = np.asarray(state_cost, dtype=np.float64)
        if q.shape != (4,) or not np.all(np.isfinite(q)) or np.any(q < 0):
            raise ValueError(
                f"state_cost must be 4 finite non-negative numbers (x, x_dot, theta, "
                f"theta_dot), got {state_cost!r}"
            )
        if not np.isfinite(action_cost) or action_cost <= 0:
            raise ValueError(f"action_cost must be a finite positive number, got {action_cost!r}")
        self.parameters = CartPoleParameters() if env is None else CartPoleParameters.from_env(env)
        a, b = _linear_model(self.parameters)
        r = np.array([[float(action_cost)]])
        p = scipy.linalg.solve_discrete_are(a, b, np.diag(q), r)
        self.gain: np.ndarray = np.linalg.solve(r + b.T @ p @ b, b.T @ p @ a)[0]

    def force(self, obs: np.ndarray) -> float:
        """Return the LQR input ``-K s`` for one observation (positive: push right)."""
        s = np.asarray(obs, dtype=np.float64)
        if s.shape != (4,):
            raise ValueError(
                f"CartPoleExpert takes one observation of shape (4,) (x, x_dot, theta, "
                f"theta_dot), got shape {s.shape}"
            )
        return float(-self.gain @ s)

    def __call__(self, obs: np.ndarray) -> int:
        """Return the action for one observation: 1 (push right) when the LQR force is > 0."""
        return int(self.force(obs) > 0.0)

    def __repr__(self) -> str:
        return f"CartPoleExpert(gain={np.round(self.gain, 3).tolist()})"


class ReacherExpert:
    """A joint-space PD controller for Reacher that puts the fingertip on the target.

    Two-link inverse kinematics (link lengths 0.1 m and 0.11 m, elbow chosen nearest
    the current one) gives the joint angles that place the fingertip on the target
    read from the observation; the torque is ``kp (q* - q) - kd q'``, clipped to the
    action bounds.

    Args:
        kp: Proportional gain (torque per radian).
        kd: Derivative gain (torque per radian per second).

    Example:
        >>> import numpy as np
        >>> q = np.zeros(2)  # arm stretched along +x, target straight above the shoulder
        >>> obs = np.r_[np.cos(q), np.sin(q), 0.0, 0.15, 0.0, 0.0, 0.21, -0.15]
        >>> bool(ReacherExpert()(obs)[0] > 0)  # turn the shoulder anticlockwise
        True

    """

    links = (0.1, 0.11)

    def __init__(self, kp: float = 0.3, kd: float = 0.05) -> None:
        if not (kp > 0 and kd >= 0):
            raise ValueError(f"kp must be > 0 and kd >= 0, got kp={kp!r}, kd={kd!r}")
        self.kp, self.kd = float(kp), float(kd)

    def joint_targets(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The current joint angles and those that put the fingertip on the target."""
        obs = np.asarray(obs, dtype=np.float64)
        if obs.shape != (10,):
            raise ValueError(
                f"ReacherExpert takes one Reacher observation of shape (10,), got {obs.shape}"
            )
        q = np.arctan2(obs[2:4], obs[0:2])
        x, y = obs[4:6]
        l1, l2 = self.links
        cos_elbow = np.clip((x * x + y * y - l1 * l1 - l2 * l2) / (2 * l1 * l2), -1.0, 1.0)
        elbow = np.arccos(cos_elbow) * (1.0 if q[1] >= 0 else -1.0)
        shoulder = np.arctan2(y, x) - np.arctan2(l2 * np.sin(elbow), l1 + l2 * np.cos(elbow))
        return q, np.array([shoulder, elbow])

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """The torques, in ``[-1, 1]``, for one observation."""
        q, target = self.joint_targets(obs)
        error = np.angle(np.exp(1j * (target - q)))  # wrapped to (-pi, pi]
        torque = self.kp * error - self.kd * np.asarray(obs, dtype=np.float64)[6:8]
        return np.clip(torque, -1.0, 1.0).astype(np.float32)


class LunarLanderExpert:
    """Gymnasium's heuristic lander for ``LunarLanderContinuous-v3``, with its targets.

    The heuristic steers the lander's angle toward ``angle_target`` (pointing at the
    pad, at most 0.4 rad) and its height toward ``hover_target`` (0.55 times the
    horizontal offset); :meth:`corrections` returns the signed changes it asks for
    (``hover_todo``, ``angle_todo``, damped by the velocities), which a simulated
    state-space teacher turns into feedback on the vertical position and the angle.

    Example:
        >>> import numpy as np
        >>> expert = LunarLanderExpert()
        >>> obs = np.array([0.0, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], dtype=np.float32)
        >>> bool(expert.corrections(obs)[0] < 0)  # hovering above the pad: come down
        True
        >>> expert(obs).shape
        (2,)

    """

    def corrections(self, obs: np.ndarray) -> np.ndarray:
        """``(hover_todo, angle_todo)``: how the height and the angle should change."""
        s = np.asarray(obs, dtype=np.float64)
        if s.shape != (8,):
            raise ValueError(
                f"LunarLanderExpert takes one observation of shape (8,), got {s.shape}"
            )
        angle_target = np.clip(s[0] * 0.5 + s[2] * 1.0, -0.4, 0.4)
        hover_target = 0.55 * abs(s[0])
        angle_todo = (angle_target - s[4]) * 0.5 - s[5] * 1.0
        hover_todo = (hover_target - s[1]) * 0.5 - s[3] * 0.5
        if s[6] or s[7]:  # legs touch down: only slow the fall
            angle_todo, hover_todo = 0.0, -s[3] * 0.5
        return np.array([hover_todo, angle_todo])

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """The heuristic's action (main engine, side engines) in ``[-1, 1]``."""
        hover_todo, angle_todo = self.corrections(obs)
        action = np.array([hover_todo * 20 - 1, -angle_todo * 20])
        return np.clip(action, -1.0, 1.0).astype(np.float32)
