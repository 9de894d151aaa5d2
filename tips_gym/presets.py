"""The paper's per-task settings (Table 1), looked up by env id."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

from tips_gym.feedback.base import FeedbackSource
from tips_gym.feedback.lookahead import Lookahead
from tips_gym.spaces import FeedbackSpace

__all__ = [
    "Preset",
    "get",
    "make_action_teacher",
    "make_dcoach",
    "make_demonstrator",
    "make_teacher",
    "make_teleop",
    "make_wrapper",
    "names",
    "register",
]


#: Wraps a bare env (e.g. in a trajectory recorder) before the method's wrapper goes on.
EnvWrapper = Callable[[gym.Env[Any, Any]], gym.Env[Any, Any]]


@dataclass(frozen=True)
class Preset:
    """Everything needed to teach one task with TIPS.

    Attributes:
        env_id: The Gymnasium id.
        space: Builds the task's feedback space.
        wrapper: Keyword arguments of :class:`~tips_gym.TIPSWrapper` (Table 1).
        return_range: ``(low, high)`` episode returns that normalise to 0 and 1.
        expert: Builds the simulated teacher's expert from the env.
        teacher_threshold: Differences below this give no simulated feedback.
        notes: How the settings were chosen.
        make_kwargs: Keyword arguments of ``gym.make``.
        fps: The task's control rate in steps per second (a teaching window paces at it).
        lookahead: Builds the simulated teacher's look-ahead (``action -> next
            observation``, leaving the env as it was) from the env; default
            :class:`~tips_gym.feedback.lookahead.SimulatorLookahead`.
        teacher: Builds the state-space teacher from ``(env, noise, seed)`` instead of a
            :class:`~tips_gym.feedback.teachers.StateTeacher` with look-ahead (for experts
            that compute their targets, such as the heuristic lander).
        action_threshold: The action-space teacher's threshold (D-COACH).
        dcoach_error_constant: D-COACH's ``e`` in action units (Box actions).

    """

    env_id: str
    space: Callable[[], FeedbackSpace]
    wrapper: dict[str, Any]
    return_range: tuple[float, float]
    expert: Callable[[gym.Env[Any, Any]], Callable[[Any], Any]]
    teacher_threshold: float
    notes: str = ""
    make_kwargs: dict[str, Any] = field(default_factory=dict)
    fps: float = 30.0
    lookahead: Callable[[gym.Env[Any, Any]], Lookahead] | None = None
    teacher: Callable[[gym.Env[Any, Any], Any, Any], FeedbackSource] | None = None
    action_threshold: float = 0.05
    dcoach_error_constant: float = 0.5

    def make_env(self, render_mode: str | None = None, **env_kwargs: Any) -> gym.Env[Any, Any]:
        """``gym.make`` of the task with the preset's keyword arguments (and ``env_kwargs``)."""
        return gym.make(self.env_id, render_mode=render_mode, **{**self.make_kwargs, **env_kwargs})

    def normalise(self, episode_return: float) -> float:
        """Map a return onto ``[0, 1]`` by the task's return range (not clipped)."""
        low, high = self.return_range
        return (float(episode_return) - low) / (high - low)


def _cartpole_tip_velocity(obs: np.ndarray) -> np.ndarray:
    """Horizontal velocity of the pole tip: cart velocity plus pole rotation (length 1 m)."""
    obs = np.asarray(obs)
    return (obs[:, 1] + 1.0 * np.cos(obs[:, 2]) * obs[:, 3])[:, None]


def _cartpole_space() -> FeedbackSpace:
    return FeedbackSpace(["pole_tip_velocity"], _cartpole_tip_velocity)


def _cartpole_expert(env: gym.Env[Any, Any]) -> Callable[[Any], Any]:
    from tips_gym.experts import CartPoleExpert

    return CartPoleExpert(env)


_PRESETS: dict[str, Preset | str] = {
    "CartPole-v1": Preset(
        env_id="CartPole-v1",
        space=_cartpole_space,
        wrapper={
            "error_constant": 0.1,
            "n_action_samples": 10,
            "n_exploration_steps": 500,
            "t_update": 10,
            "fdm_hidden": (16, 16),
            "policy_hidden": (16, 16),
            "learning_rate": 0.005,
            "batch_size": 16,
        },
        return_range=(0.0, 500.0),
        expert=_cartpole_expert,
        teacher_threshold=0.01,
        fps=50.0,
        action_threshold=0.5,
        notes=(
            "Table 1 of the paper. The feedback coordinate is the pole tip's horizontal "
            "velocity: Gymnasium integrates CartPole with explicit Euler, so the tip's "
            "position (and the pole angle) one step ahead is the same for both actions, "
            "while its velocity responds at once. Returns range from 0 to the 500-step limit."
        ),
    ),
}


def register(env_id: str, preset: Preset | str) -> None:
    """Add a preset: a :class:`Preset`, or ``"module:function"`` that returns one.

    The string form is resolved on first use, so that registering a task does not
    import its simulator.

    Raises:
        ValueError: When ``env_id`` already has a preset, or ``preset`` is neither form.

    """
    if env_id in _PRESETS:
        raise ValueError(f"{env_id!r} already has a preset")
    if isinstance(preset, str) and preset.count(":") != 1:
        raise ValueError(f"a preset entry point looks like 'module:function', got {preset!r}")
    if not isinstance(preset, Preset | str):
        raise ValueError(f"preset must be a Preset or 'module:function', got {preset!r}")
    _PRESETS[env_id] = preset


def _reacher_space() -> FeedbackSpace:
    from tips_gym.envs.reacher import fingertip

    return FeedbackSpace(["fingertip_x", "fingertip_y"], fingertip)


def _reacher_expert(env: gym.Env[Any, Any]) -> Callable[[Any], Any]:
    from tips_gym.experts import ReacherExpert

    return ReacherExpert()


def _lunar_lander_space() -> FeedbackSpace:
    return FeedbackSpace.from_indices([3, 5], names=["vertical_velocity", "angular_velocity"])


def _lunar_lander_expert(env: gym.Env[Any, Any]) -> Callable[[Any], Any]:
    from tips_gym.experts import LunarLanderExpert

    return LunarLanderExpert()


def _lunar_lander_teacher(env: gym.Env[Any, Any], noise: Any, seed: Any) -> FeedbackSource:
    from tips_gym.experts import LunarLanderExpert
    from tips_gym.feedback.teachers import TargetTeacher

    expert = LunarLanderExpert()
    return TargetTeacher(
        expert.corrections, expert, threshold=_LUNAR_THRESHOLD, noise=noise, seed=seed, k=2
    )


#: The heuristic lander acts on corrections above 0.05 (its discrete version's rule).
_LUNAR_THRESHOLD = 0.05

_TABLE_1_CONTINUOUS = {
    "t_update": 10,
    "fdm_hidden": (64, 64),
    "policy_hidden": (32, 32),
    "learning_rate": 0.005,
    "batch_size": 32,
}

_PRESETS["TIPS/ReacherFixedTarget-v0"] = Preset(
    env_id="TIPS/ReacherFixedTarget-v0",
    space=_reacher_space,
    wrapper={
        "error_constant": 0.008,
        "n_action_samples": 500,
        "n_exploration_steps": 10_000,
        "candidate_bounds": 0.4,
        **_TABLE_1_CONTINUOUS,
    },
    return_range=(-7.4, -2.5),
    expert=_reacher_expert,
    teacher_threshold=0.0008,
    fps=50.0,
    action_threshold=0.05,
    dcoach_error_constant=0.15,
    notes=(
        "Table 1 of the paper. Feedback on the fingertip's x-y (target position plus the "
        "observed fingertip offset). As in the authors' implementation, candidates (and "
        "so the exploration, the labels and the TIPS policy's actions) lie in "
        "[-0.4, 0.4]^2, and D-COACH's error constant is 0.15. "
        "Return range: -7.4 is the mean return of leaving the arm alone (zero torque, "
        "50 seeds), -2.5 that of the expert (ReacherExpert, 50 seeds: -2.45). The "
        "teacher's threshold is a tenth of e: one step moves the fingertip by a few mm."
    ),
)

_PRESETS["LunarLanderContinuous-v3"] = Preset(
    env_id="LunarLanderContinuous-v3",
    space=_lunar_lander_space,
    wrapper={
        "error_constant": 0.15,
        "n_action_samples": 500,
        "n_exploration_steps": 20_000,
        **_TABLE_1_CONTINUOUS,
    },
    return_range=(-240.0, 285.0),
    expert=_lunar_lander_expert,
    teacher_threshold=_LUNAR_THRESHOLD,
    fps=50.0,
    teacher=_lunar_lander_teacher,
    action_threshold=0.1,
    dcoach_error_constant=1.0,
    notes=(
        "Table 1 of the paper. Feedback on the vertical and the angular velocity "
        "(observation entries 3 and 5): the authors' implementation with Table 1's "
        "e = 0.15, N_a = 500 and N_e = 20000 corrects these, and one step cannot move the "
        "vertical position or the angle by e. D-COACH's error constant is the authors' 1.0. "
        "Box2D cannot be copied for a look-ahead, so the "
        "state-space teacher follows the heuristic lander's own corrections toward its "
        "hover height and angle (TargetTeacher). Return range: -240 is the mean return "
        "of uniformly random actions, 285 that of the heuristic lander (30 seeds each: "
        "-239 and 286)."
    ),
)


def names() -> list[str]:
    """The env ids that have a preset."""
    import tips_gym.envs  # noqa: F401  (registers the TIPS/... presets)

    return sorted(_PRESETS)


def get(env_id: str) -> Preset:
    """The preset of ``env_id``.

    Raises:
        ValueError: When there is none; the message lists the ids that have one.

    """
    import tips_gym.envs  # noqa: F401  (registers the TIPS/... presets)

    try:
        entry = _PRESETS[env_id]
    except KeyError:
        raise ValueError(
            f"no TIPS preset for {env_id!r}; presets exist for {names()}. Build a "
            "TIPSWrapper with your own FeedbackSpace and settings for other envs."
        ) from None
    if isinstance(entry, str):
        import importlib

        module, function = entry.split(":")
        entry = getattr(importlib.import_module(module), function)()
        if not isinstance(entry, Preset) or entry.env_id != env_id:
            raise TypeError(f"the preset entry point of {env_id!r} returned {entry!r}")
        _PRESETS[env_id] = entry
    return entry


def make_teacher(
    env: gym.Env[Any, Any], env_id: str, noise: Any = "non_expert", seed: int | None = None
) -> FeedbackSource:
    """The task's simulated state-space teacher (an expert with look-ahead) on ``env``."""
    from tips_gym.feedback.teachers import StateTeacher

    preset = get(env_id)
    if preset.teacher is not None:
        return preset.teacher(env, noise, seed)
    return StateTeacher(
        env,
        preset.expert(env),
        preset.space(),
        threshold=preset.teacher_threshold,
        noise=noise,
        lookahead=None if preset.lookahead is None else preset.lookahead(env),
        seed=seed,
    )


def make_action_teacher(
    env: gym.Env[Any, Any], env_id: str, noise: Any = "non_expert", seed: int | None = None
) -> FeedbackSource:
    """The task's simulated action-space teacher (for D-COACH), sharing expert and noise.

    It gives ``sign(a* - a)`` per action dimension where the difference exceeds the
    preset's ``action_threshold``; for CartPole's two actions, +1 asks for the push to
    the right (action 1) and -1 for the push to the left (action 0).
    """
    from tips_gym.feedback.teachers import ActionTeacher

    preset = get(env_id)
    box = env.action_space if isinstance(env.action_space, gym.spaces.Box) else None
    return ActionTeacher(
        preset.expert(env),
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
    **overrides: Any,
) -> Any:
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
        **overrides: Replace preset wrapper settings.

    """
    from tips_gym.wrapper import TIPSWrapper

    preset = get(env_id)
    env = preset.make_env(render_mode, **(env_kwargs or {}))
    if feedback is None:
        feedback = make_teacher(env, env_id, teacher, seed=seed + 7919)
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
    **overrides: Any,
) -> Any:
    """A :class:`~tips_gym.dcoach.DCOACHWrapper` with the task's policy settings.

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
        **overrides: Replace D-COACH settings.

    """
    from tips_gym.dcoach import DCOACHWrapper

    preset = get(env_id)
    env = preset.make_env(render_mode)
    if feedback is None:
        feedback = make_action_teacher(env, env_id, teacher, seed=seed + 7919)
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
    env: gym.Env[Any, Any], env_id: str, noise: Any = "non_expert", seed: int | None = None
) -> Any:
    """The task's simulated action-space demonstrator for tele-operation.

    A :class:`~tips_gym.baselines.teleoperation.SimulatedDemonstrator` with the task's
    expert, the action-space teacher's threshold (``action_threshold``) and the same
    noise presets as the simulated teachers.
    """
    from tips_gym.baselines.teleoperation import SimulatedDemonstrator

    preset = get(env_id)
    return SimulatedDemonstrator(
        preset.expert(env),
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
    **overrides: Any,
) -> Any:
    """A tele-operation wrapper for ``env_id``: ``mode`` is ``"action"`` or ``"state"``.

    - ``"action"``: an :class:`~tips_gym.baselines.teleoperation.ActionTeleopWrapper`
      driven by :func:`make_demonstrator` (the task's expert with the noise preset
      ``teacher``), or by ``feedback``, a demonstrator ``obs -> action | None`` such as
      :class:`~tips_gym.feedback.teleop.KeyboardTeleop`.
    - ``"state"``: a :class:`~tips_gym.baselines.teleoperation.StateTeleopWrapper` with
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
        **overrides: Replace wrapper settings (state mode: TIPS's, e.g.
            ``n_exploration_steps``; both: ``neutral_action``).

    Raises:
        ValueError: An unknown mode.

    """
    from tips_gym.baselines.teleoperation import ActionTeleopWrapper, StateTeleopWrapper

    mode = mode.removeprefix("teleop-")
    if mode not in ("action", "state"):
        raise ValueError(f"mode must be 'action' or 'state', got {mode!r}")
    preset = get(env_id)
    env = preset.make_env(render_mode)
    if mode == "action":
        if feedback is None:
            feedback = make_demonstrator(env, env_id, teacher, seed=seed + 7919)
        inner = env if wrap_env is None else wrap_env(env)
        return ActionTeleopWrapper(inner, feedback, **overrides)
    if feedback is None:
        feedback = make_teacher(env, env_id, teacher, seed=seed + 7919)
    kwargs = {**preset.wrapper, **overrides}
    inner = env if wrap_env is None else wrap_env(env)
    return StateTeleopWrapper(inner, feedback, preset.space(), seed=seed, **kwargs)
