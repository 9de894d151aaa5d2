"""``TIPS/ReacherFixedTarget-v0``: Gymnasium's Reacher-v5 with the target in one place.

The paper teaches "the simplified Reacher with a fixed target". This is Gymnasium's
``Reacher-v5`` (a two-link arm in the plane, torques on both joints, 50 steps) with
the target always at :data:`TARGET`; the arm's initial joint angles and velocities are
randomised as in Reacher-v5. Observations, actions and rewards are Reacher-v5's: the
observation is ``(cos q1, cos q2, sin q1, sin q2, target x, target y, q1', q2',
fingertip x - target x, fingertip y - target y)``, the reward
``-‖fingertip - target‖ - 0.1 ‖a‖²``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.envs.mujoco.reacher_v5 import ReacherEnv

__all__ = ["TARGET", "ReacherFixedTargetEnv", "fingertip"]

#: Where the target stands (metres, in the arm's plane): 0.14 m from the shoulder,
#: well inside the reach of 0.21 m and away from the start pose (arm along +x).
TARGET = np.array([0.1, 0.1])


class ReacherFixedTargetEnv(ReacherEnv):
    """Reacher-v5 whose target is always at :data:`TARGET`.

    Example:
        >>> import gymnasium as gym
        >>> import tips_gym
        >>> env = gym.make("TIPS/ReacherFixedTarget-v0")
        >>> obs, _ = env.reset(seed=0)
        >>> obs[4:6].tolist()
        [0.1, 0.1]

    """

    def reset_model(self) -> np.ndarray:
        """Randomise the arm as Reacher-v5 does; put the target at :data:`TARGET`."""
        qpos = self.init_qpos + self.np_random.uniform(low=-0.1, high=0.1, size=self.model.nq)
        self.goal = TARGET.copy()
        qpos[-2:] = self.goal
        qvel = self.init_qvel + self.np_random.uniform(low=-0.005, high=0.005, size=self.model.nv)
        qvel[-2:] = 0
        self.set_state(qpos, qvel)
        return np.asarray(self._get_obs())


def fingertip(obs: Any) -> np.ndarray:
    """Fingertip x-y for a batch of Reacher observations: target plus fingertip offset."""
    obs = np.asarray(obs, dtype=np.float64)
    return obs[:, 4:6] + obs[:, 8:10]
