"""Experts: controllers that solve a task, used by the simulated teachers.

An expert is a callable ``obs -> action`` on one observation.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg

__all__ = ["CartPoleExpert", "CartPoleParameters"]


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
