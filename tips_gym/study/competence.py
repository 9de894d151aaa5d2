"""Whether a simulated teacher is competent: an agent that only obeys it reaches the goal.

:func:`competent` builds a task's teacher (oracle, fair or intention; state or action
space), runs
:func:`~tips_gym.feedback.competence.obey` with the preset's error constants and says
per episode whether the task's goal (:data:`~tips_gym.tasks.fair.GOALS`) was reached.
A teacher that fails is not fit for a study.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
from gymnasium import spaces

from tips_gym.feedback.competence import obey
from tips_gym.feedback.teachers import NoiseModel
from tips_gym.presets import get, make_action_teacher, make_teacher
from tips_gym.tasks.fair import GOALS
from tips_gym.tasks.intention import competence_of

__all__ = ["FAILS", "KINDS", "STATE_METHODS", "TEACHERS", "competent", "fails", "kind_of"]

KINDS = ("state", "action")
TEACHERS = ("fair", "oracle")
#: The study's methods taught by the state-space teacher; the others use the action one.
STATE_METHODS = ("tips", "teleop-state")
#: The teachers, as ``(task, kind, teacher)``, that fail the check with the ``expert``
#: noise (``tests/study/test_competence.py`` asserts that every other teacher passes). A
#: study does not use them. None today: the Reacher state-space oracle, which compared
#: one step's next states and failed, now rolls the expert 25 steps ahead and passes.
FAILS: frozenset[tuple[str, str, str]] = frozenset()


def kind_of(method: str) -> str:
    """The kind of teacher a study method learns from: ``"state"`` or ``"action"``.

    BC and GAIL imitate the demonstrations of tele-operation in action space.
    """
    return "state" if method in STATE_METHODS else "action"


def fails(env_id: str, method: str, teacher: str) -> bool:
    """Whether ``method`` on ``env_id`` would learn from a teacher of :data:`FAILS`."""
    return (env_id, kind_of(method), teacher) in FAILS


def _teacher(env: gym.Env[Any, Any], env_id: str, kind: str, teacher: str, noise: Any) -> Any:
    make = make_teacher if kind == "state" else make_action_teacher
    return make(env, env_id, noise, seed=0, model=teacher)


def _silent(env: gym.Env[Any, Any], teacher: str) -> str:
    """What an obeying agent does on a silent step: ``"hold"`` its action or ``"idle"``.

    An intention teacher's silence means "your action is right" (it answers only where
    the outcome is off), so the agent keeps it; the others' means "the state is right",
    so a Box agent idles.
    """
    if competence_of(teacher) is not None or not isinstance(env.action_space, spaces.Box):
        return "hold"
    return "idle"


def competent(
    env_id: str,
    kind: str,
    teacher: str = "fair",
    noise: str | NoiseModel = "expert",
    *,
    episodes: int = 3,
    seed: int = 0,
) -> list[bool]:
    """Whether an agent that only obeys the task's ``teacher`` reaches the goal, per episode.

    Args:
        env_id: A task of :data:`~tips_gym.tasks.fair.GOALS`.
        kind: ``"state"`` (realised through the preset's look-ahead, with one step of
            the preset's ``e`` and its candidate bounds; without feedback the agent
            idles, or holds its last action where the actions are Discrete or the
            teacher is an intention teacher, silent where the agent's action is
            right) or ``"action"`` (``a + e·h`` with D-COACH's ``e``; without feedback
            the agent holds its last action).
        teacher: ``"fair"`` (:mod:`tips_gym.tasks.fair`), ``"oracle"`` (the presets'
            :func:`~tips_gym.presets.make_teacher` and
            :func:`~tips_gym.presets.make_action_teacher`) or ``"intention-<c>"``
            (:mod:`tips_gym.tasks.intention`, competence ``c``).
        noise: The teacher's noise preset or model.
        episodes: Episodes, seeded ``seed, seed + 1, ...``.
        seed: The first episode's seed.

    """
    if env_id not in GOALS:
        raise ValueError(f"no competence goal for {env_id!r}; accepted are {sorted(GOALS)}")
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
    if teacher not in TEACHERS and competence_of(teacher) is None:
        raise ValueError(f"teacher must be one of {TEACHERS} or intention[-<c>], got {teacher!r}")
    preset, env = get(env_id), gym.make(env_id)
    try:
        source = _teacher(env, env_id, kind, teacher, noise)
        if kind == "state":
            runs = obey(
                env,
                source,
                kind="state",
                error_constant=preset.step_error,
                space=preset.space(),
                lookahead=None if preset.lookahead is None else preset.lookahead(env),
                candidate_bounds=preset.wrapper.get("candidate_bounds"),
                silent=_silent(env, teacher),
                episodes=episodes,
                seed=seed,
            )
        else:
            runs = obey(
                env,
                source,
                kind="action",
                error_constant=preset.dcoach_error_constant,
                episodes=episodes,
                seed=seed,
            )
    finally:
        env.close()
    return [GOALS[env_id](run) for run in runs]
