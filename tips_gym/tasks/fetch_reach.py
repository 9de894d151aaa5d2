"""A TIPS preset for Gymnasium-Robotics' ``FetchReach-v4``: Dict observations, 4-D action.

The Fetch arm moves its gripper toward a goal drawn around its start. The observation
is a ``Dict`` of ``observation`` (10: gripper position, finger state, velocities),
``achieved_goal`` and ``desired_goal`` (3 each); the action is a gripper displacement
command ``(dx, dy, dz)`` in ``[-1, 1]`` (5 cm per unit) and a finger command that
cannot move the gripper. The teacher gives feedback on the gripper's x-y-z (the first
three entries of ``observation``); its expert steers toward ``desired_goal``. An episode
lasts 50 steps; it is a success when the gripper ends within 5 cm of the goal.

Gymnasium-Robotics' ``MujocoRobotEnv`` is not a Gymnasium ``MujocoEnv``, so the
library's ``SimulatorLookahead`` refuses it; :class:`FetchLookahead` copies its
``MjData`` instead.
"""

from __future__ import annotations

import copy
import warnings
from typing import Any

import gymnasium as gym
import numpy as np

from tips_gym.core.spaces import FeedbackSpace
from tips_gym.tasks import rendering
from tips_gym.tasks.registry import Preset
from tips_gym.tasks.scene import Cue, Scene, SiteAnchor

__all__ = ["ENV_ID", "FetchLookahead", "FetchReachExpert", "preset", "space"]

ENV_ID = "FetchReach-v4"

#: Positions of the gripper's x, y, z in the flattened observation (Gymnasium flattens
#: the Dict in sorted key order: achieved_goal 0-2, desired_goal 3-5, observation 6-15).
GRIPPER_INDICES = (6, 7, 8)


def _gripper(obs: Any) -> Any:
    """The gripper's x-y-z from a batch of Dict observations (numpy or torch, by key)."""
    return obs["observation"][:, :3]


def space() -> FeedbackSpace:
    """Feedback on the gripper position, the first three entries of ``observation``.

    The map reads the ``observation`` key (numpy or torch batches alike, so the gradient
    selector can differentiate it) rather than flat indices: a raw observation dict
    from the env lists its keys in another order than Gymnasium's flattening.
    """
    return FeedbackSpace(["gripper_x", "gripper_y", "gripper_z"], _gripper)


class FetchReachExpert:
    """A proportional controller: ``(dx, dy, dz) = clip(gain * (goal - gripper), -1, 1)``.

    Args:
        gain: Command per metre of distance (20: full speed from 5 cm away).

    Example:
        >>> obs = {"observation": np.r_[1.0, 1.0, 0.5, np.zeros(7)],
        ...        "desired_goal": np.array([1.0, 1.02, 0.5])}
        >>> action = FetchReachExpert()(obs)
        >>> action.dtype, action.astype(float).round(3).tolist()
        (dtype('float32'), [0.0, 0.4, 0.0, 0.0])

    """

    def __init__(self, gain: float = 20.0) -> None:
        self.gain = float(gain)

    def __call__(self, obs: Any) -> np.ndarray:
        """The expert's action for one observation."""
        move = self.gain * (np.asarray(obs["desired_goal"]) - np.asarray(obs["observation"][:3]))
        return np.concatenate([np.clip(move, -1.0, 1.0), [0.0]]).astype(np.float32)


class FetchLookahead:
    """Where one action would take a Gymnasium-Robotics Fetch env, leaving it as it was.

    Saves the whole ``MjData``, the goal and the RNG, steps ``env.unwrapped`` (no
    ``TimeLimit`` count, no rendering) and restores them.

    Args:
        env: A Fetch env made with ``gym.make`` (or its unwrapped env).

    """

    def __init__(self, env: gym.Env[Any, Any]) -> None:
        import mujoco

        self._mujoco = mujoco
        inner: Any = env.unwrapped
        self._inner = inner
        self._scratch = mujoco.MjData(inner.model)

    def _save(self) -> Any:
        inner, mujoco = self._inner, self._mujoco
        if hasattr(mujoco, "mj_copyData"):
            mujoco.mj_copyData(self._scratch, inner.model, inner.data)
            return None
        # Older MuJoCo (< 3.4) has no mj_copyData: the full physics state, then mj_forward.
        spec = mujoco.mjtState.mjSTATE_INTEGRATION
        state = np.empty(mujoco.mj_stateSize(inner.model, spec))
        mujoco.mj_getState(inner.model, inner.data, state, spec)
        return state

    def _restore(self, state: Any) -> None:
        inner, mujoco = self._inner, self._mujoco
        if state is None:
            mujoco.mj_copyData(inner.data, inner.model, self._scratch)
            return
        mujoco.mj_setState(inner.model, inner.data, state, mujoco.mjtState.mjSTATE_INTEGRATION)
        mujoco.mj_forward(inner.model, inner.data)

    def __call__(self, action: Any) -> Any:
        """The next observation after ``action``; the env is left unchanged."""
        inner = self._inner
        saved = self._save()
        goal = inner.goal.copy()
        rng = copy.deepcopy(inner.np_random.bit_generator.state)
        render_mode, inner.render_mode = inner.render_mode, None
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                obs, *_ = inner.step(np.asarray(action, dtype=np.float32))
        finally:
            self._restore(saved)
            inner.goal = goal
            inner.np_random.bit_generator.state = rng
            inner.render_mode = render_mode
        return obs


class _FetchReachPreset(Preset):
    """The preset; its env maker registers Gymnasium-Robotics' ids first."""

    def make_env(self, render_mode: str | None = None, **env_kwargs: Any) -> gym.Env[Any, Any]:
        """``gym.make("FetchReach-v4")`` after ``gym.register_envs(gymnasium_robotics)``.

        Without a display the env does not offer ``render_mode="human"`` (its GLFW
        window would abort the interpreter).
        """
        import gymnasium_robotics

        gym.register_envs(gymnasium_robotics)
        env = super().make_env(render_mode, **env_kwargs)
        rendering.offscreen_modes_only(env.unwrapped)
        return env


def preset() -> Preset:
    """The ``FetchReach-v4`` preset (settings chosen here, not from the paper)."""
    return _FetchReachPreset(
        env_id=ENV_ID,
        space=space,
        wrapper={
            "error_constant": 0.02,
            "n_action_samples": 1000,
            "n_exploration_steps": 2000,
            "max_exploration_steps": 0,  # the paper's fixed model-learning phase
            "t_update": 10,
            "fdm_hidden": (64, 64),
            "policy_hidden": (64, 64),
            "learning_rate": 0.005,
            "batch_size": 32,
        },
        return_range=(-50.0, 0.0),
        expert=lambda env: FetchReachExpert(),
        teacher_threshold=0.002,
        fps=25.0,
        people_fps=10.0,
        scene=Scene(
            (
                Cue("gripper", "back", "forward"),
                Cue("gripper", "right", "left"),
                Cue("gripper", "down", "up"),
            ),
            anchor=SiteAnchor("robot0:grip", ((1, 0, 0), (0, 1, 0), (0, 0, 1))),
        ),
        lookahead=FetchLookahead,
        notes=(
            "Not in the paper. Feedback on the gripper's x-y-z (observation[0:3]); an error "
            "constant of 2 cm (one unit of action moves the gripper's target by 5 cm); the "
            "sparse reward counts -1 per step away from the goal, so returns range from -50 "
            "to 0. A person teaches at 10 steps a second (people_fps), 0.4 of the task's "
            "25: a reaction time of 0.2-0.6 s then spans 2-6 steps, not 5-15."
        ),
    )
