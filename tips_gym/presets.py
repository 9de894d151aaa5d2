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

__all__ = ["Preset", "get", "make_teacher", "make_wrapper", "names", "register"]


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

    def make_env(self, render_mode: str | None = None) -> gym.Env[Any, Any]:
        """``gym.make`` of the task with the preset's keyword arguments."""
        return gym.make(self.env_id, render_mode=render_mode, **self.make_kwargs)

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
    return StateTeacher(
        env,
        preset.expert(env),
        preset.space(),
        threshold=preset.teacher_threshold,
        noise=noise,
        lookahead=None if preset.lookahead is None else preset.lookahead(env),
        seed=seed,
    )


def make_wrapper(
    env_id: str,
    teacher: Any = "non_expert",
    *,
    seed: int = 0,
    feedback: FeedbackSource | None = None,
    render_mode: str | None = None,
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
        **overrides: Replace preset wrapper settings.

    """
    from tips_gym.wrapper import TIPSWrapper

    preset = get(env_id)
    env = preset.make_env(render_mode)
    if feedback is None:
        feedback = make_teacher(env, env_id, teacher, seed=seed + 7919)
    kwargs = {**preset.wrapper, **overrides}
    return TIPSWrapper(env, feedback, preset.space(), seed=seed, **kwargs)
