"""Intention teachers of the paper's simulated tasks: the intention and the naive models.

Every task's intention is the expert's one-step outcome, ``g(s*')``, through the task's
exact look-ahead (CartPole by copying its state, Reacher by MuJoCo's state save and
restore, LunarLander by its twin); both interfaces of
:mod:`tips_gym.feedback.intention` judge the agent's proposed action by its outcome
``g(s')`` against it. On Reacher and LunarLander, where one step barely moves the
coordinates, the state interface's answer points where the expert would have them
half a second ahead (:data:`LOOK_AHEAD` steps); on CartPole one push changes the
tip's velocity within the step, and the answer is the next step's. The action
interface's naive model, the belief of a person who knows the actions' labels and
nothing of the dynamics, is per task:

- CartPole-v1 (action 0 "push left", 1 "push right"; coordinate: the pole tip's
  velocity): "the tip goes the way the cart is pushed", ``f0 = g + e * (+1 right,
  -1 left)``. A person who has never balanced a pole thinks of the tip as riding on the
  cart; in the first instant a push swings the tip the other way.
- TIPS/ReacherFixedTarget-v0 (two joint torques; coordinates: the fingertip's x-y):
  "the two keys move the tip like a joystick", the first torque along x and the second
  along y, ``f0 = g + e * a``: what a gamer expects of two axes, with no kinematics
  (in most poses a joint moves the tip along neither axis) and no inertia.
- LunarLanderContinuous-v3 (main engine, side engines; coordinates: the vertical and
  angular velocity): "the main engine lifts and the side engines turn, in proportion to
  the throttle", ``f0 = g + e * (a_main, -a_side)``: no gravity (off, the lander
  still falls) and no dead zones (Gymnasium's main engine fires only above 0, the side
  engines only beyond 0.5).

The naive models move a coordinate by the task's error constant ``e`` per unit of
action: the step the keys stand for. Thresholds: the state interface ignores an outcome
off by at most a tenth of ``e`` (the presets' ``teacher_threshold`` on CartPole and
Reacher); the action interface takes the preset's ``action_threshold``.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from tips_gym.core.protocol import FeedbackSource
from tips_gym.feedback.demonstrators import SimulatedDemonstrator, neutral_action
from tips_gym.feedback.intention import (
    ExpertIntention,
    IntentionActionTeacher,
    IntentionStateTeacher,
    MentalModel,
    Moment,
    NaiveModel,
)
from tips_gym.feedback.lookahead import SimulatorLookahead
from tips_gym.feedback.teachers import NoiseModel
from tips_gym.tasks.registry import get

__all__ = [
    "INTENTION",
    "INTENTION_TASKS",
    "LOOK_AHEAD",
    "BelievedAction",
    "IntentionTask",
    "competence_of",
    "intention_action_teacher",
    "intention_demonstrator",
    "intention_model",
    "intention_of",
    "intention_state_teacher",
    "mental_model",
    "state_threshold",
]

#: The teacher model's name (``intention-<c>`` names a competence; alone it is 1).
INTENTION = "intention"
_NAME = re.compile(r"^intention(?:-(?P<c>\d+(?:\.\d+)?))?$")


def _cartpole_naive(moment: Moment, actions: np.ndarray, e: float) -> np.ndarray:
    push = np.where(np.asarray(actions).ravel() == 1, 1.0, -1.0)
    agent = 1.0 if int(moment.action) == 1 else -1.0
    return moment.outcome[None, :] + e * (push - agent)[:, None]


def _joystick_naive(moment: Moment, actions: np.ndarray, e: float) -> np.ndarray:
    change = np.asarray(actions, dtype=np.float64) - np.asarray(moment.action, np.float64)
    return moment.outcome[None, :] + e * change


def _engines_naive(moment: Moment, actions: np.ndarray, e: float) -> np.ndarray:
    change = np.asarray(actions, dtype=np.float64) - np.asarray(moment.action, np.float64)
    return moment.outcome[None, :] + e * np.stack([change[:, 0], -change[:, 1]], axis=1)


def _grid(*axes: Any) -> np.ndarray:
    mesh = np.meshgrid(*[np.asarray(a, dtype=np.float32) for a in axes], indexing="ij")
    return np.stack([m.ravel() for m in mesh], axis=1)


@dataclass(frozen=True)
class IntentionTask:
    """A task's naive model and the candidates its action interface chooses among.

    Attributes:
        naive: ``(moment, actions, e) -> (n, k)``, the naive model's predicted outcomes.
        candidates: The actions, shape ``(n,)`` (Discrete) or ``(n, d)``.
        affine: The one-step outcome is affine in the action
            (:class:`~tips_gym.feedback.intention.MentalModel`'s ``affine``).
        naive_words: The naive model in words.
        horizon: The steps the intention looks ahead for the state interface's answer
            (:class:`~tips_gym.feedback.intention.ExpertIntention`'s ``horizon``).

    """

    naive: Callable[[Moment, np.ndarray, float], np.ndarray]
    candidates: np.ndarray
    affine: bool
    naive_words: str
    horizon: int = 1


#: The steps (0.5 s at 50 Hz) the intention looks ahead where one step barely moves the
#: coordinates as asked: Reacher's fingertip and the lander's velocities (the Reacher
#: state-space oracle's horizon, :data:`tips_gym.tasks.reacher.ORACLE_HORIZON`).
LOOK_AHEAD = 25

#: The lander's candidate throttles: three settings of each engine are off (main at most
#: 0, side within 0.5), so that the model's tie between them goes to the agent's action.
_MAIN = (-1.0, -0.5, 0.0, 0.25, 0.5, 0.75, 1.0)
_SIDE = (-1.0, -0.75, -0.5, 0.0, 0.5, 0.75, 1.0)

#: Per task: its naive model and candidates.
INTENTION_TASKS: dict[str, IntentionTask] = {
    "CartPole-v1": IntentionTask(
        _cartpole_naive, np.array([0, 1]), False, "the tip goes the way the cart is pushed"
    ),
    "TIPS/ReacherFixedTarget-v0": IntentionTask(
        _joystick_naive,
        _grid(np.linspace(-1, 1, 41), np.linspace(-1, 1, 41)),
        True,
        "the torques move the tip like a joystick (first along x, second along y)",
        LOOK_AHEAD,
    ),
    "LunarLanderContinuous-v3": IntentionTask(
        _engines_naive,
        _grid(_MAIN, _SIDE),
        False,
        "the main engine lifts and the side engines turn, in proportion to the throttle",
        LOOK_AHEAD,
    ),
}


def _task(env_id: str) -> IntentionTask:
    if env_id not in INTENTION_TASKS:
        raise ValueError(
            f"no intention teachers for {env_id!r}; accepted are {sorted(INTENTION_TASKS)}"
        )
    return INTENTION_TASKS[env_id]


def competence_of(model: str) -> float | None:
    """The competence an ``intention[-c]`` teacher model names; ``None`` for other models.

    Raises:
        ValueError: ``intention-c`` with ``c`` outside ``[0, 1]``.

    """
    match = _NAME.match(model) if isinstance(model, str) else None
    if match is None:
        return None
    c = 1.0 if match["c"] is None else float(match["c"])
    if c > 1.0:
        raise ValueError(f"the competence of {model!r} must be in [0, 1], got {c}")
    return c


def intention_model(competence: float) -> str:
    """The teacher model's name for ``competence``, e.g. ``intention-0.5``."""
    if isinstance(competence, bool) or not isinstance(competence, int | float):
        raise TypeError(f"competence must be a number in [0, 1], got {competence!r}")
    if not 0.0 <= competence <= 1.0:
        raise ValueError(f"competence must be a number in [0, 1], got {competence!r}")
    return f"{INTENTION}-{competence:g}"


def intention_of(env: gym.Env[Any, Any], env_id: str) -> ExpertIntention:
    """The task's intention on ``env``: the expert's outcome by its look-ahead.

    Its ``target`` is the expert's next step; on Reacher and LunarLander its ``ahead``
    is where the expert would have the coordinates :data:`LOOK_AHEAD` steps from now.
    """
    _task(env_id)
    preset = get(env_id)
    if preset.expert is None:
        raise ValueError(f"the preset of {env_id!r} has no expert to build an intention on")
    lookahead = SimulatorLookahead(env) if preset.lookahead is None else preset.lookahead(env)
    horizon = INTENTION_TASKS[env_id].horizon
    return ExpertIntention(preset.expert(env), lookahead, preset.space(), horizon=horizon)


def _error_constant(env_id: str) -> float:
    return float(get(env_id).step_error)  # one step's: the models look one step ahead


def mental_model(env_id: str, competence: float) -> MentalModel:
    """The task's declared mental model at ``competence``."""
    task, e = _task(env_id), _error_constant(env_id)
    naive: NaiveModel = _Naive(task.naive, e)
    return MentalModel(competence, naive, candidates=task.candidates, scale=e, affine=task.affine)


class _Naive:
    """A task's naive model with its error constant bound (picklable)."""

    def __init__(self, fn: Callable[[Moment, np.ndarray, float], np.ndarray], e: float):
        self.fn, self.e = fn, e

    def __call__(self, moment: Moment, actions: np.ndarray) -> np.ndarray:
        return self.fn(moment, actions, self.e)


def state_threshold(env_id: str) -> float:
    """The state interface's threshold: a tenth of the task's error constant (one step's)."""
    return 0.1 * _error_constant(env_id)


def intention_state_teacher(
    env: gym.Env[Any, Any],
    env_id: str,
    noise: str | NoiseModel = "non_expert",
    seed: int | None = None,
) -> FeedbackSource:
    """The task's state interface (TIPS) on ``env``."""
    return IntentionStateTeacher(
        intention_of(env, env_id),
        threshold=state_threshold(env_id),
        noise=noise,
        seed=seed,
        k=get(env_id).space().k,
    )


def intention_action_teacher(
    env: gym.Env[Any, Any],
    env_id: str,
    competence: float,
    noise: str | NoiseModel = "non_expert",
    seed: int | None = None,
) -> IntentionActionTeacher:
    """The task's action interface (D-COACH) on ``env`` at ``competence``."""
    return IntentionActionTeacher(
        intention_of(env, env_id),
        mental_model(env_id, competence),
        outcome_threshold=state_threshold(env_id),
        threshold=get(env_id).action_threshold,
        noise=noise,
        seed=seed,
        action_space=env.action_space,
    )


class BelievedAction:
    """``obs -> action``: the action a mental model believes realises the intention.

    Tele-operation in action space through the intention: a person commands the action
    they believe takes the coordinates where they should go, judged from the neutral
    action (what the task does with no key held), so the belief does not depend on what
    they commanded before. It sees the task through the intention and its declared
    model only, as the action interface does.

    Args:
        intention: The task's :class:`~tips_gym.feedback.intention.Intention`.
        model: The declared :class:`~tips_gym.feedback.intention.MentalModel`.
        reference: The action the moment is judged from (the neutral action).

    """

    def __init__(self, intention: ExpertIntention, model: MentalModel, reference: Any):
        self.intention, self.model, self.reference = intention, model, reference

    def __call__(self, obs: Any) -> Any:
        """The believed action at ``obs`` (the env is at ``obs``)."""
        moment = self.intention.moment(obs, self.reference)
        return self.model.believe(moment, self.intention.outcomes)


def intention_demonstrator(
    env: gym.Env[Any, Any],
    env_id: str,
    competence: float,
    noise: str | NoiseModel = "non_expert",
    seed: int | None = None,
) -> SimulatedDemonstrator:
    """The task's tele-operating person in action space on ``env`` at ``competence``.

    A :class:`~tips_gym.feedback.demonstrators.SimulatedDemonstrator` whose commands
    come from :class:`BelievedAction` (the action interface's intention and mental
    model) instead of the expert, with the same threshold and noise.
    """
    reference = neutral_action(env.action_space)
    believed = BelievedAction(
        intention_of(env, env_id), mental_model(env_id, competence), reference
    )
    return SimulatedDemonstrator(
        believed, env.action_space, threshold=get(env_id).action_threshold, noise=noise,
        seed=seed,
    )  # fmt: skip
