"""A TIPS wrapper whose simulated teacher's feedback steps are checked for label quality.

:func:`probed_wrapper` builds what :func:`tips_gym.presets.make_wrapper` builds, with the
task's simulated teacher inside a :class:`~tips_gym.feedback.labels.LabelProbe`: on
the steps it measures, the FDM's candidates are also scored through the task's exact
look-ahead (the preset's, or :class:`~tips_gym.feedback.lookahead.SimulatorLookahead`).
:func:`label_columns` is an episode's summary for ``metrics.csv``.
"""

from __future__ import annotations

import csv
import io
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym

from tips_gym import presets
from tips_gym.core import atomic
from tips_gym.core.protocol import FeedbackSource
from tips_gym.core.wrapper import TIPSWrapper
from tips_gym.feedback.labels import LabelProbe, summarise
from tips_gym.feedback.lookahead import Lookahead, SimulatorLookahead

__all__ = [
    "LABELS_FILE",
    "LABEL_COLUMNS",
    "LabelsFile",
    "check_label_share",
    "label_columns",
    "lookahead_for",
    "probe_source",
    "probe_teacher",
    "probed_wrapper",
]

#: The columns :func:`label_columns` adds to an episode's metrics row.
LABEL_COLUMNS = ("label_steps", "label_agreement", "label_excess_error_e")
#: A run's per-episode label quality, when it is checked.
LABELS_FILE = "labels.csv"


def check_label_share(share: Any, method: str, feedback: Any = None) -> None:
    """Refuse a label share outside ``(0, 1]``, or one for a method other than TIPS.

    Any feedback source can be checked: a simulated teacher, or a person's keyboard or
    gamepad (the agreement needs only the task's look-ahead, not an expert).

    Raises:
        ValueError: A bad share, or a method other than TIPS.

    """
    if share is None:
        return
    if isinstance(share, bool) or not isinstance(share, int | float) or not 0 < share <= 1:
        raise ValueError(f"label_share must be a number in (0, 1], got {share!r}")
    if method != "tips":
        raise ValueError(
            "label quality is checked for TIPS, whose labels come from its forward model; "
            f"got method {method!r}"
        )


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
    source: FeedbackSource | None = None,
    perfect_model: bool = False,
    **overrides: Any,
) -> TIPSWrapper:
    """:func:`~tips_gym.presets.make_wrapper` with the teacher inside a label probe.

    The probe (``wrapper.feedback``) measures a share ``share`` of the feedback steps, at
    most ``limit``, with the agreement ``tolerance`` and at most ``max_candidates``
    candidates through the look-ahead (see :class:`~tips_gym.feedback.labels.LabelCheck`).
    The label distances use the task's expert and its action-space teacher (the same
    noise and seed as the state teacher's) with D-COACH's error constant. With
    ``source`` (a person's keyboard or gamepad, a feedback source of one's own) that
    source is probed instead of a simulated teacher (:func:`probe_source`).
    ``perfect_model``: the wrapper chooses with the true dynamics instead of its FDM
    (:class:`~tips_gym.feedback.labels.TrueDynamicsSelector`), the probe still
    measuring what the FDM would have chosen.

    Raises:
        ValueError: An unknown env id, bad probe settings, or a task without an expert.
        TypeError: A task with no exact look-ahead.

    """
    preset = presets.get(env_id)
    env = preset.make_env(render_mode)
    check = {
        "limit": limit, "tolerance": tolerance, "max_candidates": max_candidates,
        "perfect_model": perfect_model,
    }  # fmt: skip
    if source is None:
        teacher_source = presets.make_teacher(
            env, env_id, teacher, seed=seed + 7919, model=teacher_model
        )
        probe = probe_teacher(teacher_source, env, env_id, teacher, seed, share, **check)
    else:
        probe = probe_source(source, env, env_id, seed, share, **check)
    inner = env if wrap_env is None else wrap_env(env)
    kwargs = {**preset.wrapper, **overrides}
    wrapper = TIPSWrapper(inner, probe, preset.space(), seed=seed, **kwargs)
    probe.attach(wrapper.realiser)
    return wrapper


def probe_teacher(
    source: FeedbackSource,
    env: gym.Env[Any, Any],
    env_id: str,
    teacher: Any,
    seed: int,
    share: float = 1.0,
    **check: Any,
) -> LabelProbe:
    """The task's teacher ``source`` on ``env`` inside a label probe (not yet attached).

    The label distances use the task's expert and its action-space teacher (noise
    ``teacher``, seed ``seed + 7919`` as the state teacher's) with D-COACH's error
    constant; ``check`` holds ``limit``, ``perfect_model`` and
    :class:`~tips_gym.feedback.labels.LabelCheck`'s keyword arguments.
    """
    preset = presets.get(env_id)
    action_teacher = presets.make_action_teacher(env, env_id, teacher, seed=seed + 7919)
    return LabelProbe(
        source, lookahead_for(env, env_id), share=share, seed=seed,
        expert=presets.make_expert(env, env_id), action_teacher=action_teacher,
        dcoach_error=preset.dcoach_error_constant, **check,
    )  # fmt: skip


def probe_source(
    source: FeedbackSource,
    env: gym.Env[Any, Any],
    env_id: str,
    seed: int,
    share: float = 1.0,
    **check: Any,
) -> LabelProbe:
    """A feedback source of one's own (a person's keys) on ``env`` inside a label probe.

    The agreement needs only the task's look-ahead; TIPS's label is also compared with
    the task's expert where the preset has one (D-COACH's label, which needs an
    action-space teacher at the same state, is not). ``check`` as for
    :func:`probe_teacher`.
    """
    preset = presets.get(env_id)
    expert = None if preset.expert is None else presets.make_expert(env, env_id)
    return LabelProbe(
        source, lookahead_for(env, env_id), share=share, seed=seed, expert=expert, **check
    )


class LabelsFile:
    """A teaching callback that appends each episode's label quality to a CSV file.

    Args:
        path: The file (``<run>/labels.csv``); its header is written with the first row.

    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)

    def on_episode(self, wrapper: Any, row: dict[str, Any]) -> None:
        """Append ``episode`` and :data:`LABEL_COLUMNS` of ``row`` (empty cells: none)."""
        names = ["episode", *LABEL_COLUMNS]
        line = io.StringIO()
        out = csv.DictWriter(line, names)
        if not self.path.exists():
            out.writeheader()
        out.writerow({k: "" if row.get(k) is None else row.get(k) for k in names})
        atomic.append_text(self.path, line.getvalue(), newline="")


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
