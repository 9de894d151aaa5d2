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

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.envs.mujoco.reacher_v5 import ReacherEnv

from tips_gym.core.spaces import FeedbackSpace
from tips_gym.tasks import rendering
from tips_gym.tasks.experts import ReacherExpert
from tips_gym.tasks.registry import Preset
from tips_gym.tasks.scene import Anchor, Cue, Scene, gymnasium_scene, mujoco_anchor
from tips_gym.tasks.table1 import TABLE_1_CONTINUOUS

__all__ = [
    "HELD_STEPS",
    "ONE_STEP",
    "ORACLE_HORIZON",
    "REACHER",
    "REACHER_VELOCITY",
    "STEP_ERROR",
    "TARGET",
    "VELOCITY_ID",
    "ReacherFixedTargetEnv",
    "fingertip",
    "fingertip_velocity",
    "preset",
    "velocity_preset",
]

#: The same env under a second id, whose preset gives feedback on the fingertip's velocity.
VELOCITY_ID = "TIPS/ReacherFixedTargetVelocity-v0"

#: Where the target stands (metres, in the arm's plane): 0.14 m from the shoulder,
#: well inside the reach of 0.21 m and away from the start pose (arm along +x).
TARGET = np.array([0.1, 0.1])


class ReacherFixedTargetEnv(ReacherEnv):
    """Reacher-v5 whose target is always at :data:`TARGET`.

    Without a display its ``metadata["render_modes"]`` leaves out ``"human"`` (a window),
    and ``render()`` raises :class:`~tips_gym.tasks.rendering.RenderingUnavailableError`
    where no window or no offscreen OpenGL library is available, instead of MuJoCo's
    GLFW abort; ``close()`` frees its renderers at once.

    Example:
        >>> import gymnasium as gym
        >>> import tips_gym
        >>> env = gym.make("TIPS/ReacherFixedTarget-v0")
        >>> obs, _ = env.reset(seed=0)
        >>> obs[4:6].tolist()
        [0.1, 0.1]

    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        rendering.offscreen_modes_only(self)

    def render(self) -> Any:
        """A frame as Reacher-v5 renders it, after checking that it can be rendered here."""
        if self.render_mode == "human":
            rendering.require_display()
        elif self.render_mode is not None:
            rendering.require_offscreen()
        frame = super().render()
        rendering.track(self, "close")  # after the first frame made the backend's context
        return frame

    def close(self) -> None:
        """Free the renderers now, while OpenGL's modules can still free their contexts."""
        super().close()
        renderer = self.mujoco_renderer
        renderer._viewers.clear()  # the contexts go with the last reference, right now
        renderer.viewer = None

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


def fingertip_velocity(obs: Any) -> np.ndarray:
    """Fingertip velocity (m/s) for a batch of Reacher observations: ``J(q) q'``.

    The planar two-link kinematics of :class:`~tips_gym.tasks.experts.ReacherExpert`
    (links 0.1 m and 0.11 m) applied to the observed joint angles and velocities.
    """
    obs = np.asarray(obs, dtype=np.float64)
    c1, c2, s1, s2 = obs[:, 0], obs[:, 1], obs[:, 2], obs[:, 3]
    w1, w12 = obs[:, 6], obs[:, 6] + obs[:, 7]
    c12, s12 = c1 * c2 - s1 * s2, s1 * c2 + c1 * s2
    l1, l2 = ReacherExpert.links
    return np.stack([-l1 * s1 * w1 - l2 * s12 * w12, l1 * c1 * w1 + l2 * c12 * w12], axis=1)


def _velocity_space() -> FeedbackSpace:
    return FeedbackSpace(["fingertip_vx", "fingertip_vy"], fingertip_velocity)


def _reacher_space() -> FeedbackSpace:
    return FeedbackSpace(["fingertip_x", "fingertip_y"], fingertip)


def _fingertip_anchor(env: Any) -> Anchor | None:
    """The fingertip's pixel in the latest frame; world x and y for the coordinates."""
    rendered = gymnasium_scene(env)
    if rendered is None:
        return None
    scene, size = rendered
    return mujoco_anchor(scene, env.data.body("fingertip").xpos, ((1, 0, 0), (0, 1, 0)), size)


#: The fingertip's x (left and right in the frame) and y (down and up in it).
REACHER_SCENE = Scene(
    (Cue("fingertip", "left", "right"), Cue("fingertip", "down", "up")),
    anchor=_fingertip_anchor,
)


def _reacher_expert(env: gym.Env[Any, Any]) -> Callable[[Any], Any]:
    return ReacherExpert()


#: Steps the Reacher state-space oracle rolls the expert ahead (0.5 s at 50 Hz): where the
#: expert would take the fingertip, from the current state (``StateTeacher(horizon=)``).
ORACLE_HORIZON = 25


#: The change of the fingertip's x or y that one step of feedback asks for (8 mm).
STEP_ERROR = 0.008
#: Steps a feedback asks the FDM to hold each candidate for (``horizon``): a torque moves
#: the fingertip through its velocity, so one step barely moves it.
HELD_STEPS = 5
#: The paper's one-step rule on Reacher: the FDM's one-step prediction scored against
#: ``g(s) + h e`` with one step's ``e`` (the preset holds :data:`HELD_STEPS` instead).
ONE_STEP = {"error_constant": STEP_ERROR, "horizon": 1}


REACHER = Preset(
    env_id="TIPS/ReacherFixedTarget-v0",
    space=_reacher_space,
    wrapper={
        # the change of the held steps: g(s) + h (HELD_STEPS e), scored after them
        "error_constant": HELD_STEPS * STEP_ERROR,
        "horizon": HELD_STEPS,
        "n_action_samples": 500,
        "n_exploration_steps": 10_000,
        "max_exploration_steps": 0,  # the paper's fixed model-learning phase
        "candidate_bounds": 0.4,
        **TABLE_1_CONTINUOUS,
    },
    return_range=(-7.4, -2.5),
    expert=_reacher_expert,
    teacher_threshold=0.0008,
    teacher_horizon=ORACLE_HORIZON,
    fps=50.0,
    people_fps=10.0,
    scene=REACHER_SCENE,
    action_threshold=0.05,
    dcoach_error_constant=0.15,
    notes=(
        "Table 1 of the paper. Feedback on the fingertip's x-y (target position plus the "
        "observed fingertip offset). A feedback asks for the change of 5 held steps, "
        "as a person holding the key for them does: the FDM is rolled 5 steps with each "
        "candidate held (horizon 5) toward g(s) + h e with e = 0.04, five times one "
        "step's 8 mm (the paper's one-step rule, ONE_STEP, learns the position far "
        "less: docs/labels.md). As in the authors' implementation, candidates (and "
        "so the exploration, the labels and the TIPS policy's actions) lie in "
        "[-0.4, 0.4]^2, and D-COACH's error constant is 0.15. "
        "Return range: -7.4 is the mean return of leaving the arm alone (zero torque, "
        "50 seeds), -2.5 that of the expert (ReacherExpert, 50 seeds: -2.45). The "
        "teacher's threshold is a tenth of one step's e (0.8 mm): one step moves the "
        "fingertip by a few mm. "
        "The state-space oracle compares the expert's fingertip 25 steps ahead with the "
        "current one: a one-step comparison fails the competence check. A person "
        "teaches at 10 steps a second (people_fps), a fifth of the task's 50: a reaction "
        "time of 0.2-0.6 s spans 2-6 steps, and an episode of 50 steps lasts 5 s instead "
        "of 1."
    ),
)


REACHER_VELOCITY = Preset(
    env_id=VELOCITY_ID,
    space=_velocity_space,
    wrapper={**REACHER.wrapper, "error_constant": 0.1, "horizon": 1},
    return_range=REACHER.return_range,
    expert=_reacher_expert,
    teacher_threshold=0.08,
    fps=REACHER.fps,
    people_fps=REACHER.people_fps,
    scene=REACHER_SCENE,
    action_threshold=REACHER.action_threshold,
    dcoach_error_constant=REACHER.dcoach_error_constant,
    notes=(
        "A variant of TIPS/ReacherFixedTarget-v0 (the same env and settings) whose "
        "feedback coordinates are the fingertip's velocity (m/s, the arm's kinematic "
        "Jacobian times the joint velocities), which a torque changes within one step, "
        "where the paper's fingertip position barely moves in one: e = 0.1 m/s, teacher "
        "threshold 0.08 m/s, scored one step ahead (horizon 1). Paced for people as the "
        "position variant (10 steps a second)."
    ),
)


def preset() -> Preset:
    """TIPS/ReacherFixedTarget-v0's preset (the registry's entry point)."""
    return REACHER


def velocity_preset() -> Preset:
    """The fingertip-velocity variant's preset (:data:`VELOCITY_ID`)."""
    return REACHER_VELOCITY
