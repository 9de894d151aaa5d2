"""The preset registry: each task's settings (the paper's Table 1), looked up by env id."""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

from tips_gym.core.protocol import FeedbackSource
from tips_gym.core.spaces import FeedbackSpace
from tips_gym.feedback.lookahead import Lookahead
from tips_gym.tasks.scene import Scene

__all__ = ["PEOPLE_FPS", "Preset", "get", "load", "names", "origin", "register", "require"]

#: A teaching window's pace for people when a preset names none (steps per second, and
#: never faster than the task's own rate): a person's reaction time, 0.2-0.6 s
#: (:data:`tips_gym.core.credit.PERSON`), then spans 2-6 steps.
PEOPLE_FPS = 10.0


@dataclass(frozen=True)
class Preset:
    """Everything needed to teach one task with TIPS.

    Attributes:
        env_id: The Gymnasium id.
        space: Builds the task's feedback space.
        wrapper: Keyword arguments of :class:`~tips_gym.TIPSWrapper` (Table 1).
        return_range: ``(low, high)`` episode returns that normalise to 0 and 1.
        expert: Builds the simulated teacher's expert from the env; ``None`` for a task
            taught only with the user's own feedback source (a person, a teacher of
            one's own): then no simulated teacher or demonstrator can be made for it.
        teacher_threshold: Differences below this give no simulated feedback.
        teacher_horizon: ``None``: the oracle compares the next states after the expert's
            and the agent's actions; ``k``: the expert's state ``k`` steps ahead with the
            current one (``StateTeacher(horizon=k)``).
        notes: How the settings were chosen.
        make_kwargs: Keyword arguments of ``gym.make``.
        fps: The task's control rate in steps per second (the env's own time step).
        people_fps: The teaching window's default pace for a person, in steps per
            second: slow enough that a person's reaction time (0.2-0.6 s) spans few
            steps. Default ``0``: ``PEOPLE_FPS`` (10), or ``fps`` when that is slower.
            A simulated teacher ignores it.
        scene: How the teaching window shows the task's feedback
            (:class:`~tips_gym.tasks.scene.Scene`: words, an arrow at the coordinate's
            anchor in the frame); ``None``: coordinate names and no arrows.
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
    expert: Callable[[gym.Env[Any, Any]], Callable[[Any], Any]] | None = None
    teacher_threshold: float = 0.0
    notes: str = ""
    make_kwargs: dict[str, Any] = field(default_factory=dict)
    fps: float = 30.0
    lookahead: Callable[[gym.Env[Any, Any]], Lookahead] | None = None
    teacher: Callable[[gym.Env[Any, Any], Any, Any], FeedbackSource] | None = None
    action_threshold: float = 0.05
    dcoach_error_constant: float = 0.5
    teacher_horizon: int | None = None
    people_fps: float = 0.0
    scene: Scene | None = None

    def __post_init__(self) -> None:
        if self.people_fps == 0.0:
            object.__setattr__(self, "people_fps", min(float(self.fps), PEOPLE_FPS))
        value = self.people_fps
        if isinstance(value, bool) or not isinstance(value, int | float) or not value > 0:
            raise ValueError(f"people_fps must be a number of steps per second > 0, got {value!r}")
        object.__setattr__(self, "people_fps", float(value))

    @property
    def step_error(self) -> Any:
        """The change one step of feedback asks for: ``error_constant`` over the held steps.

        A preset that holds each candidate for ``horizon`` steps (Reacher's) asks for
        ``horizon`` steps' worth of change; the teachers' thresholds and the competence
        check, which look one step at a time, use one step's.
        """
        error, steps = self.wrapper["error_constant"], self.wrapper.get("horizon", 1)
        return error if steps == 1 else np.divide(error, steps).tolist()

    def make_env(self, render_mode: str | None = None, **env_kwargs: Any) -> gym.Env[Any, Any]:
        """``gym.make`` of the task with the preset's keyword arguments (and ``env_kwargs``)."""
        return gym.make(self.env_id, render_mode=render_mode, **{**self.make_kwargs, **env_kwargs})

    def normalise(self, episode_return: float) -> float:
        """Map a return onto ``[0, 1]`` by the task's return range (not clipped)."""
        low, high = self.return_range
        return (float(episode_return) - low) / (high - low)


_PRESETS: dict[str, Preset | str] = {}
_ORIGINS: dict[str, str] = {}  # env id -> the "module:function" its preset came from
_LOADED: set[str] = set()  # the entry points load() has called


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
    if isinstance(preset, str):
        _ORIGINS[env_id] = preset


def load(entry: str) -> list[str]:
    """Call ``"module:function"``, which registers presets or returns one; the ids added.

    A returned :class:`Preset` is registered. Every preset the call added remembers
    ``entry`` (:func:`origin`), so a run taught with it records it (as provenance: a
    later command loads it only when told to, see :func:`require`). Loading the same
    entry again does nothing.

    Raises:
        ValueError: ``entry`` is not ``module:function``, the module or function cannot
            be found, or importing the module or calling the function raises.
        TypeError: The function returns something other than a ``Preset`` or ``None``.

    """
    module_name, sep, function_name = str(entry).partition(":")
    if not sep or not module_name or not function_name or ":" in function_name:
        raise ValueError(f"a preset entry point looks like 'module:function', got {entry!r}")
    if entry in _LOADED:
        return [env_id for env_id, where in _ORIGINS.items() if where == entry]
    before = set(_PRESETS)
    result = _call(entry, module_name, function_name)
    if isinstance(result, Preset):
        if result.env_id not in _PRESETS:
            _PRESETS[result.env_id] = result
    elif result is not None:
        raise TypeError(
            f"the preset entry point {entry!r} must register presets or return a Preset, "
            f"returned {result!r}"
        )
    _LOADED.add(entry)
    added = sorted(set(_PRESETS) - before)
    for env_id in added:
        _ORIGINS.setdefault(env_id, entry)
    return added


def _call(entry: str, module_name: str, function_name: str) -> Any:
    """Import ``module_name`` and call its ``function_name``; any failure a ``ValueError``."""
    try:
        function = getattr(importlib.import_module(module_name), function_name)
    except (ImportError, AttributeError) as exc:
        raise ValueError(f"cannot load the preset entry point {entry!r}: {exc}") from exc
    except Exception as exc:  # the module's own code failed while it was imported
        raise ValueError(
            f"cannot load the preset entry point {entry!r}: importing {module_name} raised "
            f"{type(exc).__name__}: {exc}"
        ) from exc
    try:
        return function()
    except Exception as exc:
        raise ValueError(
            f"the preset entry point {entry!r} raised {type(exc).__name__}: {exc}"
        ) from exc


def require(entry: str | None, what: str) -> None:
    """Refuse to go on when ``what`` names a preset entry point this process has not loaded.

    A run folder, a checkpoint or a log records ``"module:function"`` as provenance
    only: reading one never imports or calls code. The caller loads the entry point
    itself (``--preset module:function`` on the command line, :func:`load` in Python),
    or registers the preset in code under that entry point (:func:`register`).

    Raises:
        ValueError: ``entry`` is given and neither loaded nor registered here; the
            message says how to load it.

    """
    if entry is None or entry in _LOADED or entry in _ORIGINS.values():
        return
    raise ValueError(
        f"{what} was taught with the preset {str(entry)!r}, and a run's files never load "
        f"code: give `--preset {entry}` on the command line (in Python, call "
        f"tips_gym.presets.load({str(entry)!r}) first) if you trust that module"
    )


def origin(env_id: str) -> str | None:
    """The ``"module:function"`` the preset of ``env_id`` came from (``None``: code)."""
    return _ORIGINS.get(env_id)


def names() -> list[str]:
    """The env ids that have a preset."""
    return sorted(_PRESETS)


def get(env_id: str) -> Preset:
    """The preset of ``env_id``.

    Raises:
        ValueError: When there is none; the message lists the ids that have one.
        TypeError: When a registered entry point returns something else.

    """
    try:
        entry = _PRESETS[env_id]
    except KeyError:
        raise ValueError(
            f"no TIPS preset for {env_id!r}; presets exist for {names()}. Register one "
            "(tips_gym.presets.register), name its module on the command line "
            "(--preset module:function), or build a TIPSWrapper with your own "
            "FeedbackSpace and settings."
        ) from None
    if isinstance(entry, str):
        module, function = entry.split(":")
        try:
            entry = getattr(importlib.import_module(module), function)()
        except ImportError:
            raise  # a simulator that is not installed: its own message says which
        except Exception as exc:
            raise ValueError(
                f"the preset entry point {entry!r} of {env_id!r} raised {type(exc).__name__}: {exc}"
            ) from exc
        if not isinstance(entry, Preset) or entry.env_id != env_id:
            raise TypeError(f"the preset entry point of {env_id!r} returned {entry!r}")
        _PRESETS[env_id] = entry
    return entry
