"""A TIPS wrapper whose simulated teacher's feedback steps are checked for label quality.

:func:`probed_wrapper` builds what :func:`tips_gym.presets.make_wrapper` builds, with the
task's simulated teacher inside a :class:`~tips_gym.feedback.labels.LabelProbe`: on
the steps it measures, the FDM's candidates are also scored through the task's exact
look-ahead (the preset's, or :class:`~tips_gym.feedback.lookahead.SimulatorLookahead`).
:func:`label_columns` is an episode's summary for ``metrics.csv``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym

from tips_gym import presets
from tips_gym.core.wrapper import TIPSWrapper
from tips_gym.feedback.labels import LabelProbe, summarise
from tips_gym.feedback.lookahead import Lookahead, SimulatorLookahead

__all__ = ["LABEL_COLUMNS", "label_columns", "lookahead_for", "probed_wrapper"]

#: The columns :func:`label_columns` adds to an episode's metrics row.
LABEL_COLUMNS = ("label_steps", "label_agreement", "label_excess_error_e")


def lookahead_for(env: gym.Env[Any, Any], env_id: str) -> Lookahead:
    """The task's exact look-ahead on ``env``: the preset's, else a simulator snapshot.

    Raises:
        TypeError: The env cannot be looked ahead in (no preset look-ahead, and not a
            classic-control or MuJoCo env).

    """
    preset = presets.get(env_id)
    return SimulatorLookahead(env) if preset.lookahead is None else preset.lookahead(env)


def probed_wrapper(
    env_id: str,
    teacher: Any = "expert",
    *,
    seed: int = 0,
    share: float = 1.0,
    limit: int | None = None,
    tolerance: float = 0.1,
    max_candidates: int | None = None,
    render_mode: str | None = None,
    wrap_env: Callable[[gym.Env[Any, Any]], gym.Env[Any, Any]] | None = None,
    teacher_model: str = "oracle",
    **overrides: Any,
) -> TIPSWrapper:
    """:func:`~tips_gym.presets.make_wrapper` with the teacher inside a label probe.

    The probe (``wrapper.feedback``) measures a share ``share`` of the feedback steps, at
    most ``limit``, with the agreement ``tolerance`` and at most ``max_candidates``
    candidates through the look-ahead (see :class:`~tips_gym.feedback.labels.LabelCheck`).
    The label distances use the task's expert and its action-space teacher (the same
    noise and seed as the state teacher's) with D-COACH's error constant.

    Raises:
        ValueError: An unknown env id, bad probe settings, or a task without an expert.
        TypeError: A task with no exact look-ahead.

    """
    preset = presets.get(env_id)
    env = preset.make_env(render_mode)
    source = presets.make_teacher(env, env_id, teacher, seed=seed + 7919, model=teacher_model)
    action_teacher = presets.make_action_teacher(env, env_id, teacher, seed=seed + 7919)
    probe = LabelProbe(
        source, lookahead_for(env, env_id), share=share, limit=limit, seed=seed,
        tolerance=tolerance, max_candidates=max_candidates,
        expert=presets.make_expert(env, env_id), action_teacher=action_teacher,
        dcoach_error=preset.dcoach_error_constant,
    )  # fmt: skip
    inner = env if wrap_env is None else wrap_env(env)
    kwargs = {**preset.wrapper, **overrides}
    wrapper = TIPSWrapper(inner, probe, preset.space(), seed=seed, **kwargs)
    probe.attach(wrapper.realiser)
    return wrapper


def label_columns(wrapper: Any, episode: int) -> dict[str, Any]:
    """Episode ``episode``'s label quality (``{}`` when the wrapper has no probe).

    ``label_steps``: feedback steps measured; ``label_agreement``: their share where
    the FDM chose what the true dynamics would; ``label_excess_error_e``: the mean of
    (realised - best error) / ``‖h * e‖``. Both are ``None`` without measured steps.
    """
    probe = getattr(wrapper, "feedback", None)
    if not isinstance(probe, LabelProbe):
        return {}
    summary = summarise(probe.episode_records(episode))
    return {
        "label_steps": summary["steps"],
        "label_agreement": summary["agreement"],
        "label_excess_error_e": summary["excess_error_e"],
    }
