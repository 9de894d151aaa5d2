"""The public facade of the presets: the registry, and builders of every method's wrapper.

:mod:`tips_gym.tasks.registry` holds the presets (the paper's Table 1, looked up by env
id); the ``make_*`` functions here build a task's simulated teachers and the wrapper of
each teaching method on it.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import gymnasium as gym

from tips_gym.core.protocol import FeedbackSource
from tips_gym.core.wrapper import TIPSWrapper
from tips_gym.feedback.demonstrators import SimulatedDemonstrator
from tips_gym.feedback.teachers import ActionTeacher, NoiseModel, StateTeacher
from tips_gym.methods import registry as methods
from tips_gym.methods.dcoach import DCOACHWrapper
from tips_gym.methods.teleoperation import ActionTeleopWrapper, StateTeleopWrapper
from tips_gym.tasks import fair
from tips_gym.tasks import intention as intended
from tips_gym.tasks.registry import Preset, get, load, names, origin, register, require

__all__ = [
    "FAIR_METHODS",
    "TEACHER_MODELS",
    "Preset",
    "check_teacher_model",
    "get",
    "load",
    "make_action_teacher",
    "make_dcoach",
    "make_demonstrator",
    "make_expert",
    "make_method",
    "make_teacher",
    "make_teleop",
    "make_wrapper",
    "names",
    "origin",
    "paced",
    "people_fps",
    "register",
    "require",
]


#: Wraps a bare env (e.g. in a trajectory recorder) before the method's wrapper goes on.
EnvWrapper = Callable[[gym.Env[Any, Any]], gym.Env[Any, Any]]


#: The simulated teachers: ``oracle`` (the expert's own answer, an upper bound:
#: :mod:`tips_gym.feedback.teachers`), ``fair`` (knows only where the state should go,
#: as a person does: :mod:`tips_gym.feedback.fair`) and ``intention`` (one intention,
#: two interfaces, an action-space model of declared competence:
#: :mod:`tips_gym.feedback.intention`; ``intention-<c>`` names the competence ``c``).
TEACHER_MODELS = ("oracle", "fair", "intention")
#: The methods whose simulated teacher has a fair model (the action demonstrator of
#: tele-operation in action space, and so BC and GAIL, has only the oracle).
FAIR_METHODS = ("tips", "dcoach", "teleop-state")


def check_teacher_model(model: str) -> str:
    """``model`` if it is one of :data:`TEACHER_MODELS` (or ``intention-<c>``, c in [0, 1]).

    Raises:
        ValueError: Any other model, naming the accepted ones.

    """
    if model not in TEACHER_MODELS and intended.competence_of(model) is None:
        raise ValueError(
            f"unknown teacher model {model!r}; choose from {', '.join(TEACHER_MODELS)} "
            "(intention-<c> for a competence c in [0, 1], e.g. intention-0.5)"
        )
    return model


def people_fps(env_id: str) -> float:
    """The steps per second a person watches the task at: its pace for people.

    The preset's ``people_fps`` where it names one, else its control rate ``fps``.
    """
    preset = get(env_id)
    return float(getattr(preset, "people_fps", None) or preset.fps)


def paced(noise: Any, env_id: str) -> Any:
    """``noise`` with a reaction time and no ``step_seconds`` gets the task's pace for people.

    Anything else (a preset name, a noise without a reaction time) comes back as given.
    """
    if isinstance(noise, NoiseModel) and noise.reaction_time and noise.step_seconds is None:
        return dataclasses.replace(noise, step_seconds=1.0 / people_fps(env_id))
    return noise


def make_teacher(
    env: gym.Env[Any, Any],
    env_id: str,
    noise: Any = "non_expert",
    seed: int | None = None,
    model: str = "oracle",
) -> FeedbackSource:
    """The task's simulated state-space teacher on ``env``.

    ``model="oracle"``: an expert with look-ahead (``StateTeacher``, or the preset's own
    teacher); ``model="fair"``: :func:`tips_gym.tasks.fair.fair_state_teacher`;
    ``model="intention"`` (any competence):
    :func:`tips_gym.tasks.intention.intention_state_teacher`.
    """
    noise = paced(noise, env_id)
    if check_teacher_model(model) == "fair":
        return fair.fair_state_teacher(env, env_id, noise, seed=seed)
    if intended.competence_of(model) is not None:
        return intended.intention_state_teacher(env, env_id, noise, seed=seed)
    preset = get(env_id)
    if preset.teacher is not None:
        return preset.teacher(env, noise, seed)
    return StateTeacher(
        env,
        _expert(preset, env),
        preset.space(),
        threshold=preset.teacher_threshold,
        noise=noise,
        lookahead=None if preset.lookahead is None else preset.lookahead(env),
        seed=seed,
        horizon=preset.teacher_horizon,
    )


def make_action_teacher(
    env: gym.Env[Any, Any],
    env_id: str,
    noise: Any = "non_expert",
    seed: int | None = None,
    model: str = "oracle",
) -> FeedbackSource:
    """The task's simulated action-space teacher (for D-COACH), sharing expert and noise.

    The oracle gives ``sign(a* - a)`` per action dimension where the difference exceeds
    the preset's ``action_threshold``; for CartPole's two actions, +1 asks for the push
    to the right (action 1) and -1 for the push to the left (action 0). The fair one
    (``model="fair"``, :func:`tips_gym.tasks.fair.fair_action_teacher`) maps the state
    teacher's intention to action keys through an internal model;
    ``model="intention-<c>"`` (:func:`tips_gym.tasks.intention.intention_action_teacher`)
    through a mental model of competence ``c`` (``intention`` alone: 1).
    """
    noise = paced(noise, env_id)
    if check_teacher_model(model) == "fair":
        return fair.fair_action_teacher(env, env_id, noise, seed=seed)
    competence = intended.competence_of(model)
    if competence is not None:
        return intended.intention_action_teacher(env, env_id, competence, noise, seed=seed)
    preset = get(env_id)
    box = env.action_space if isinstance(env.action_space, gym.spaces.Box) else None
    return ActionTeacher(
        _expert(preset, env),
        threshold=preset.action_threshold,
        noise=noise,
        seed=seed,
        action_space=box,
    )


def make_wrapper(
    env_id: str,
    teacher: Any = "non_expert",
    *,
    seed: int = 0,
    feedback: FeedbackSource | None = None,
    render_mode: str | None = None,
    env_kwargs: dict[str, Any] | None = None,
    wrap_env: EnvWrapper | None = None,
    teacher_model: str = "oracle",
    **overrides: Any,
) -> TIPSWrapper:
    """A :class:`~tips_gym.TIPSWrapper` on ``gym.make(env_id)`` with the paper's settings.

    Args:
        env_id: An id from :func:`names`.
        teacher: A noise preset of the simulated teacher (``"expert"``, ``"non_expert"``)
            or a :class:`~tips_gym.feedback.teachers.NoiseModel`; ignored when
            ``feedback`` is given.
        seed: Seeds the wrapper; the teacher gets ``seed + 7919``.
        feedback: Another feedback source (a keyboard, a replayed log).
        render_mode: Passed to ``gym.make``.
        env_kwargs: More keyword arguments of ``gym.make`` (e.g. ``{"character": "S"}``).
        wrap_env: Wraps the env under the TIPS wrapper, after the simulated teacher is
            built on the bare env (a run puts its trajectory recorder there).
        teacher_model: ``"oracle"``, ``"fair"`` or ``"intention[-<c>]"`` (:data:`TEACHER_MODELS`).
        **overrides: Replace preset wrapper settings.

    """
    preset = get(env_id)
    env = preset.make_env(render_mode, **(env_kwargs or {}))
    if feedback is None:
        feedback = make_teacher(env, env_id, teacher, seed=seed + 7919, model=teacher_model)
    kwargs = {**preset.wrapper, **overrides}
    inner = env if wrap_env is None else wrap_env(env)
    return TIPSWrapper(inner, feedback, preset.space(), seed=seed, **kwargs)


def make_dcoach(
    env_id: str,
    teacher: Any = "non_expert",
    *,
    seed: int = 0,
    feedback: FeedbackSource | None = None,
    render_mode: str | None = None,
    wrap_env: EnvWrapper | None = None,
    teacher_model: str = "oracle",
    **overrides: Any,
) -> DCOACHWrapper:
    """A :class:`~tips_gym.methods.dcoach.DCOACHWrapper` with the task's policy settings.

    The policy's size, learning rate, batch size and ``T_update`` are TIPS's (Table 1);
    the simulated teacher is :func:`make_action_teacher`, with the same expert, noise and
    seed offset as TIPS's teacher; the input statistics come from as many random steps
    as TIPS explores.

    Args:
        env_id: An id from :func:`names`.
        teacher: The action-space teacher's noise preset; ignored when ``feedback`` is given.
        seed: Seeds the wrapper; the teacher gets ``seed + 7919``.
        feedback: Another source with one coordinate per action dimension.
        render_mode: Passed to ``gym.make``.
        wrap_env: Wraps the env under the D-COACH wrapper, after the teacher is built.
        teacher_model: ``"oracle"``, ``"fair"`` or ``"intention[-<c>]"`` (:data:`TEACHER_MODELS`).
        **overrides: Replace D-COACH settings.

    """
    preset = get(env_id)
    env = preset.make_env(render_mode)
    if feedback is None:
        feedback = make_action_teacher(env, env_id, teacher, seed=seed + 7919, model=teacher_model)
    table = preset.wrapper
    kwargs: dict[str, Any] = {
        "error_constant": preset.dcoach_error_constant,
        "policy_hidden": table["policy_hidden"],
        "learning_rate": table["learning_rate"],
        "batch_size": table["batch_size"],
        "t_update": table["t_update"],
        "n_normalisation_steps": table["n_exploration_steps"],
        **overrides,
    }
    inner = env if wrap_env is None else wrap_env(env)
    return DCOACHWrapper(inner, feedback, seed=seed, **kwargs)


def make_demonstrator(
    env: gym.Env[Any, Any],
    env_id: str,
    noise: Any = "non_expert",
    seed: int | None = None,
    model: str = "oracle",
) -> SimulatedDemonstrator:
    """The task's simulated action-space demonstrator for tele-operation.

    A :class:`~tips_gym.feedback.demonstrators.SimulatedDemonstrator` with the task's
    expert (``model="oracle"``), or with the action its intention's mental model
    believes right (``model="intention[-<c>]"``,
    :func:`tips_gym.tasks.intention.intention_demonstrator`), the action-space teacher's
    threshold (``action_threshold``) and the same noise presets as the simulated
    teachers.

    Raises:
        ValueError: ``model="fair"``: the fair teachers have no action demonstrator.

    """
    competence = intended.competence_of(model)
    if competence is not None:
        return intended.intention_demonstrator(env, env_id, competence, noise, seed=seed)
    if model != "oracle":
        raise ValueError(
            f"tele-operation in action space has the oracle demonstrator (the task's expert) "
            f"and the intention's (intention or intention-<c>); got teacher_model {model!r}"
        )
    preset = get(env_id)
    return SimulatedDemonstrator(
        _expert(preset, env),
        env.action_space,
        threshold=preset.action_threshold,
        noise=noise,
        seed=seed,
    )


def make_teleop(
    env_id: str,
    mode: str,
    teacher: Any = "non_expert",
    *,
    seed: int,
    feedback: Any = None,
    render_mode: str | None = None,
    wrap_env: EnvWrapper | None = None,
    teacher_model: str = "oracle",
    **overrides: Any,
) -> ActionTeleopWrapper | StateTeleopWrapper:
    """A tele-operation wrapper for ``env_id``: ``mode`` is ``"action"`` or ``"state"``.

    - ``"action"``: an :class:`~tips_gym.methods.teleoperation.ActionTeleopWrapper`
      driven by :func:`make_demonstrator` (the task's expert with the noise preset
      ``teacher``), or by ``feedback``, a demonstrator ``obs -> action | None`` such as
      :class:`~tips_gym.feedback.teleop.KeyboardTeleop`.
    - ``"state"``: a :class:`~tips_gym.methods.teleoperation.StateTeleopWrapper` with
      the task's TIPS settings (Table 1) and its simulated state-space teacher
      (:func:`make_teacher`), or ``feedback``, a feedback source such as
      :class:`~tips_gym.feedback.keyboard.KeyboardFeedback`.

    Args:
        env_id: An id from :func:`names`.
        mode: ``"action"`` or ``"state"`` (``"teleop-action"``/``"teleop-state"`` too).
        teacher: The simulated demonstrator's noise preset (or a NoiseModel); ignored
            when ``feedback`` is given.
        seed: Seeds the wrapper (state mode); the demonstrator gets ``seed + 7919``.
        feedback: A person's input instead of the simulated demonstrator.
        render_mode: Passed to ``gym.make``.
        wrap_env: Wraps the env under the tele-operation wrapper, after the simulated
            demonstrator is built on the bare env.
        teacher_model: ``"oracle"``, ``"fair"`` (state mode only) or
            ``"intention[-<c>]"`` (action mode: the demonstrator commands what the
            intention's mental model of competence ``c`` believes right).
        **overrides: Replace wrapper settings (state mode: TIPS's, e.g.
            ``n_exploration_steps``; both: ``neutral_action``).

    Raises:
        ValueError: An unknown mode, or a fair teacher for the action mode.

    """
    mode = mode.removeprefix("teleop-")
    if mode not in ("action", "state"):
        raise ValueError(f"mode must be 'action' or 'state', got {mode!r}")
    check_teacher_model(teacher_model)
    if mode == "action" and feedback is None and teacher_model == "fair":
        raise ValueError(
            "tele-operation in action space has the oracle demonstrator (the task's "
            "expert) and the intention's (intention or intention-<c>); teacher_model "
            f"'fair' is for {', '.join(FAIR_METHODS)}"
        )
    preset = get(env_id)
    env = preset.make_env(render_mode)
    if mode == "action":
        if feedback is None:
            feedback = make_demonstrator(
                env, env_id, teacher, seed=seed + 7919, model=teacher_model
            )
        inner = env if wrap_env is None else wrap_env(env)
        return ActionTeleopWrapper(inner, feedback, **overrides)
    if feedback is None:
        feedback = make_teacher(env, env_id, teacher, seed=seed + 7919, model=teacher_model)
    kwargs = {**preset.wrapper, **overrides}
    inner = env if wrap_env is None else wrap_env(env)
    return StateTeleopWrapper(inner, feedback, preset.space(), seed=seed, **kwargs)


def make_method(
    method: str,
    env_id: str,
    teacher: Any = "non_expert",
    *,
    seed: int = 0,
    progress: bool = True,
    **common: Any,
) -> Any:
    """The wrapper of a registered method (:mod:`tips_gym.methods.registry`) on ``env_id``.

    Args:
        method: A method name: ``tips``, ``dcoach``, ``teleop-action`` or ``teleop-state``.
        env_id: An id from :func:`names`.
        teacher: The simulated teacher's (or demonstrator's) noise preset.
        seed: Seeds the wrapper; the teacher gets ``seed + 7919``.
        progress: Progress bars of the model-learning phase (methods with a model).
        **common: ``feedback``, ``render_mode``, ``wrap_env``, ``teacher_model``
            (:data:`TEACHER_MODELS`) and wrapper settings.

    Raises:
        ValueError: An unknown method.

    """
    spec = methods.get(method)
    if spec.has_model:
        common["progress"] = progress
    return _BUILDERS[spec.name](env_id, teacher, seed=seed, **common)


def _teleop_action(env_id: str, teacher: Any, **common: Any) -> Any:
    return make_teleop(env_id, "action", teacher, **common)


def _teleop_state(env_id: str, teacher: Any, **common: Any) -> Any:
    return make_teleop(env_id, "state", teacher, **common)


#: The builder of each registered method.
_BUILDERS: dict[str, Callable[..., Any]] = {
    "tips": make_wrapper,
    "dcoach": make_dcoach,
    "teleop-action": _teleop_action,
    "teleop-state": _teleop_state,
}


def make_expert(env: gym.Env[Any, Any], env_id: str) -> Callable[[Any], Any]:
    """The task's expert (``obs -> action``) on ``env``, which the simulated teachers follow.

    Raises:
        ValueError: The preset has none (a task taught with one's own feedback source).

    """
    return _expert(get(env_id), env)


def _expert(preset: Preset, env: gym.Env[Any, Any]) -> Callable[[Any], Any]:
    """The preset's expert on ``env``; a clear error for a preset that has none."""
    if preset.expert is None:
        raise ValueError(
            f"the preset of {preset.env_id!r} has no expert, so no simulated teacher or "
            "demonstrator can be made for it; pass your own feedback source (feedback=...)"
        )
    return preset.expert(env)
