"""LunarLanderContinuous-v3's preset: feedback on the vertical and angular velocity.

Box2D cannot copy or restore a world, so the preset's look-ahead
(:class:`LunarLanderLookahead`) steps a twin lander instead of the env.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import Box2D
import gymnasium as gym
import numpy as np
from Box2D.b2 import fixtureDef, revoluteJointDef
from gymnasium.envs.box2d.lunar_lander import SCALE, VIEWPORT_H, ContactDetector, LunarLander

from tips_gym.core.protocol import FeedbackSource
from tips_gym.core.spaces import FeedbackSpace
from tips_gym.feedback.teachers import TargetTeacher
from tips_gym.tasks.experts import LunarLanderExpert
from tips_gym.tasks.registry import Preset
from tips_gym.tasks.scene import Anchor, Cue, Scene
from tips_gym.tasks.table1 import TABLE_1_CONTINUOUS

__all__ = ["AUTHORS_RULES", "LUNAR_LANDER", "LunarLanderLookahead", "preset"]


def _fixture_defs(body: Any) -> list[Any]:
    return [
        fixtureDef(
            shape=f.shape,
            density=f.density,
            friction=f.friction,
            restitution=f.restitution,
            categoryBits=f.filterData.categoryBits,
            maskBits=f.filterData.maskBits,
        )
        for f in body.fixtures
    ]


def _joint_def(joint: Any) -> dict[str, Any]:
    return {
        "localAnchorA": joint.GetLocalAnchorA(),
        "localAnchorB": joint.GetLocalAnchorB(),
        "referenceAngle": joint.GetReferenceAngle(),
        "enableMotor": joint.motorEnabled,
        "enableLimit": joint.limitEnabled,
        "lowerAngle": joint.lowerLimit,
        "upperAngle": joint.upperLimit,
        "maxMotorTorque": joint.GetMaxMotorTorque(),
        "motorSpeed": joint.motorSpeed,
    }


class LunarLanderLookahead:
    """Where one action would take a Box2D lander, from a twin; the env is never stepped.

    Box2D has no snapshot: stepping the env and setting its bodies back leaves the
    contacts, the joints' impulses and the bodies' sleep timers of the look-ahead in
    it, so the env's own run changes (its lander no longer falls asleep, so an episode
    that lands never ends). This look-ahead instead keeps a twin
    :class:`~gymnasium.envs.box2d.lunar_lander.LunarLander` with a copy of the env's
    terrain; per call it builds the lander and its legs afresh in the twin's world
    from the env's bodies (position, angle, velocities, awake), copies the env's
    ``game_over``, ``prev_shaping``, wind indices and RNG state (the engines'
    dispersion), steps the twin with Gymnasium's own ``step`` and returns its
    observation. In flight the twin's next observation is the env's to float32
    rounding; in contact it differs, because the twin's contacts and joints start
    without the env's warm-start impulses (see ``docs/teachers.md``). The twin never
    falls asleep, so its observation never reports a landing that ends the episode.

    Args:
        env: A ``LunarLander`` env (continuous or discrete, wrapped or not).

    Raises:
        TypeError: For any other env.

    Example:
        >>> import gymnasium as gym
        >>> import numpy as np
        >>> env = gym.make("LunarLanderContinuous-v3")
        >>> _ = env.reset(seed=0)
        >>> lookahead = LunarLanderLookahead(env)
        >>> ahead = lookahead(np.array([1.0, 0.0], dtype=np.float32))
        >>> obs = env.step(np.array([1.0, 0.0], dtype=np.float32))[0]
        >>> float(np.abs(ahead - obs).max()) < 1e-4
        True

    """

    def __init__(self, env: gym.Env[Any, Any]) -> None:
        real = env.unwrapped if isinstance(env, gym.Env) else env
        if not isinstance(real, LunarLander):
            raise TypeError(f"LunarLanderLookahead needs a LunarLander env, got {env!r}")
        self._real = real
        self._twin = LunarLander(
            continuous=real.continuous,
            gravity=real.gravity,
            enable_wind=real.enable_wind,
            wind_power=real.wind_power,
            turbulence_power=real.turbulence_power,
        )
        self._moon: Any = None  # the env's terrain the twin's world copies

    def __call__(self, action: Any) -> np.ndarray:
        """Return the observation the env would reach with ``action``; the env is unchanged."""
        return np.asarray(self._synced().step(action)[0])

    def rollout(self, policy: Callable[[Any], Any], obs: Any, steps: int) -> np.ndarray:
        """The observation after ``steps`` steps of ``policy`` from ``obs``; the env is unchanged.

        ``obs`` is the env's current observation; the twin is stepped ``steps`` times
        with ``policy`` of its last observation, and stops early where it terminates.
        """
        if isinstance(steps, bool) or not isinstance(steps, int | np.integer) or steps < 1:
            raise ValueError(f"steps must be an int >= 1, got {steps!r}")
        twin = self._synced()
        for _ in range(int(steps)):
            obs, _, terminated, _, _ = twin.step(policy(obs))
            if terminated:
                break
        return np.asarray(obs)

    def _synced(self) -> LunarLander:
        """The twin, set to the env's state now."""
        real, twin = self._real, self._twin
        if real.lander is None:
            raise RuntimeError("the env has no lander yet; call env.reset() before a look-ahead")
        if real.moon is not self._moon:
            self._copy_terrain()
        for body in [twin.lander, *twin.legs]:
            if body is not None:
                twin.world.DestroyBody(body)
        twin.lander = self._copy_body(real.lander)
        twin.legs = [self._copy_leg(leg, i) for i, leg in enumerate(real.legs)]
        twin.game_over, twin.prev_shaping = real.game_over, real.prev_shaping
        if real.enable_wind:
            twin.wind_idx, twin.torque_idx = real.wind_idx, real.torque_idx
        twin.np_random.bit_generator.state = real.np_random.bit_generator.state
        return twin

    def _copy_terrain(self) -> None:
        real, twin = self._real, self._twin
        twin.world = Box2D.b2World(gravity=(0, real.gravity))
        twin.world.contactListener_keepref = ContactDetector(twin)
        twin.world.contactListener = twin.world.contactListener_keepref
        twin.moon = twin.world.CreateStaticBody(fixtures=_fixture_defs(real.moon))
        twin.helipad_x1, twin.helipad_x2 = real.helipad_x1, real.helipad_x2
        twin.helipad_y = real.helipad_y
        twin.lander, twin.legs, twin.particles = None, [], []
        self._lander_fixtures = _fixture_defs(real.lander)
        self._leg_fixtures = [_fixture_defs(leg) for leg in real.legs]
        self._joints = [_joint_def(leg.joint) for leg in real.legs]
        self._moon = real.moon

    def _copy_body(self, body: Any, fixtures: list[Any] | None = None) -> Any:
        copy = self._twin.world.CreateDynamicBody(
            position=body.position,
            angle=body.angle,
            awake=body.awake,
            fixtures=self._lander_fixtures if fixtures is None else fixtures,
        )
        # After the fixtures: adding them moves the centre of mass and shifts a velocity
        copy.linearVelocity, copy.angularVelocity = body.linearVelocity, body.angularVelocity
        return copy

    def _copy_leg(self, leg: Any, i: int) -> Any:
        copy = self._copy_body(leg, self._leg_fixtures[i])
        copy.ground_contact = False  # the twin's own contact listener sets it on touching
        copy.joint = self._twin.world.CreateJoint(
            revoluteJointDef(bodyA=self._twin.lander, bodyB=copy, **self._joints[i])
        )
        return copy


def _lunar_lander_space() -> FeedbackSpace:
    return FeedbackSpace.from_indices([3, 5], names=["vertical_velocity", "angular_velocity"])


def _lunar_lander_expert(env: gym.Env[Any, Any]) -> Callable[[Any], Any]:
    return LunarLanderExpert()


def _lunar_lander_teacher(env: gym.Env[Any, Any], noise: Any, seed: Any) -> FeedbackSource:
    expert = LunarLanderExpert()
    return TargetTeacher(
        expert.corrections, expert, threshold=_LUNAR_THRESHOLD, noise=noise, seed=seed, k=2
    )


def _lander_anchor(env: Any) -> Anchor | None:
    """The lander's pixel in Gymnasium's 600x400 frame: up for rising, a turn for turning."""
    lander = getattr(env, "lander", None)
    if lander is None:
        return None
    x, y = lander.position
    return Anchor((x * SCALE, VIEWPORT_H - y * SCALE), ((0.0, -1.0), None))


def _engines(action: Any) -> str:
    """The continuous lander's engines in words (Gymnasium's thresholds: main > 0, side 0.5)."""
    main, side = (float(v) for v in np.asarray(action, dtype=float).ravel()[:2])
    words = [f"main engine {50 + 50 * min(main, 1.0):.0f}%" if main > 0 else "main engine off"]
    if abs(side) > 0.5:
        words.append("left engine" if side < 0 else "right engine")
    return ", ".join(words)


#: Rising or sinking, and turning (counter-clockwise is +1, as Box2D counts angles).
LUNAR_LANDER_SCENE = Scene(
    (Cue("lander", "down", "up"), Cue("lander", "turn clockwise", "turn counter-clockwise")),
    anchor=_lander_anchor,
    action=_engines,
)

#: The heuristic lander acts on corrections above 0.05 (its discrete version's rule).
_LUNAR_THRESHOLD = 0.05

#: What the authors' LunarLanderContinuous code does where the paper's text is silent
#: (``models/tips_lunarlandercont.py`` of their release): a velocity without feedback
#: should be 0; "down" alone fires no engine (main off, side off) instead of asking the
#: model; every feedback trains five steps on its own pair and five on batches of D,
#: and every tenth step five on batches, once D holds a batch; the model-learning phase
#: draws a uniform action every 5th step and holds it; candidates are scored by the sum
#: of absolute differences; the networks see raw states.
AUTHORS_RULES: dict[str, Any] = {
    "zero_targets": ["vertical_velocity", "angular_velocity"],
    "fixed_actions": [[[-1, 0], [-1.0, 0.0]]],
    "policy_updates": 5,
    "full_batches": True,
    "exploration_period": 5,
    "exploration_between": "hold",
    "selection_norm": "l1",
    "normalise": False,
}


LUNAR_LANDER = Preset(
    env_id="LunarLanderContinuous-v3",
    space=_lunar_lander_space,
    wrapper={
        "error_constant": 0.15,
        "n_action_samples": 500,
        "n_exploration_steps": 20_000,
        "max_exploration_steps": 0,  # the paper's fixed model-learning phase
        **TABLE_1_CONTINUOUS,
        **AUTHORS_RULES,
    },
    return_range=(-240.0, 285.0),
    expert=_lunar_lander_expert,
    teacher_threshold=_LUNAR_THRESHOLD,
    fps=50.0,
    people_fps=10.0,
    scene=LUNAR_LANDER_SCENE,
    teacher=_lunar_lander_teacher,
    lookahead=LunarLanderLookahead,
    action_threshold=0.1,
    dcoach_error_constant=1.0,
    notes=(
        "Table 1 of the paper. Feedback on the vertical and the angular velocity "
        "(observation entries 3 and 5): the authors' implementation with Table 1's "
        "e = 0.15, N_a = 500 and N_e = 20000 corrects these, and one step cannot move the "
        "vertical position or the angle by e. Where the paper's text is silent, TIPS "
        "follows the authors' code (AUTHORS_RULES): a velocity without feedback targets 0, "
        "'down' alone fires no engine, five policy steps per update once D holds a batch, "
        "exploration actions held 5 steps, the L1 selection norm and raw states. Table 1's "
        "learning rate 0.005 is kept (the authors' script: 0.0005). "
        "D-COACH's error constant is the authors' 1.0. "
        "The state-space teacher follows the heuristic lander's own corrections toward "
        "its hover height and angle (TargetTeacher), with no look-ahead; the preset's "
        "look-ahead (LunarLanderLookahead: Box2D cannot copy a world, so it steps a twin "
        "lander) serves StateTeacher and the competence check. Return range: -240 is the "
        "mean return of uniformly random actions, 285 that of the heuristic lander (30 "
        "seeds each: -239 and 286). A person teaches at 10 steps a second (people_fps), "
        "a fifth of the task's 50, so that a reaction time of 0.2-0.6 s spans 2-6 steps; "
        "a landing of some 300 steps then takes half a minute."
    ),
)


def preset() -> Preset:
    """LunarLanderContinuous-v3's preset (the registry's entry point)."""
    return LUNAR_LANDER
