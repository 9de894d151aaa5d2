"""A person's input for a method: the keyboard or gamepad source, and its teaching window.

What a person presses depends on the method's interface (:mod:`tips_gym.methods.registry`):
keys per feedback coordinate for TIPS and state tele-operation, keys per action
dimension for D-COACH, and the action itself for action tele-operation.
"""

from __future__ import annotations

import os
import sys
from typing import Any

from tips_gym import presets
from tips_gym.feedback.gamepad import GamepadFeedback
from tips_gym.feedback.keyboard import KeyboardFeedback
from tips_gym.feedback.teleop import GamepadTeleop, KeyboardTeleop, action_names
from tips_gym.methods import registry as methods
from tips_gym.runs.window import TeachingWindow

__all__ = ["MODES", "has_display", "input_source", "teaching_window"]

#: The input devices a person teaches with.
MODES = ("keyboard", "gamepad")


def has_display() -> bool:
    """Whether a window can be shown: a desktop, or ``DISPLAY``/``WAYLAND_DISPLAY`` set.

    SDL's ``dummy`` and ``offscreen`` drivers show nothing, so they count as no display.
    """
    if os.environ.get("SDL_VIDEODRIVER") in ("dummy", "offscreen"):
        return False
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def input_source(
    env_id: str,
    method: str,
    mode: str = "keyboard",
    *,
    keys: str | None = None,
    hold_key: str | None = None,
) -> Any:
    """The keyboard or gamepad source that ``method`` takes on ``env_id``.

    Args:
        env_id: An id with a preset.
        method: A registered method.
        mode: ``"keyboard"`` or ``"gamepad"``.
        keys: A key map for the keyboard (``'name=minus_key,plus_key;...'``).
        hold_key: A keyboard key that asks to keep the state (HOLD); ``tips`` only.

    Raises:
        ValueError: An unknown mode, or a hold key for another method or the gamepad.

    """
    if mode not in MODES:
        raise ValueError(f"a person's input is one of {list(MODES)}, got {mode!r}")
    if hold_key is not None and (mode != "keyboard" or method != "tips"):
        raise ValueError(
            f"--hold-key is for --feedback keyboard with --method tips (HOLD keeps the state "
            f"through the forward model), got --feedback {mode} --method {method}"
        )
    preset = presets.get(env_id)
    kind = methods.get(method).feedback
    names: tuple[str, ...] = tuple(preset.space().names)
    if kind in ("action", "demonstrator"):
        env = preset.make_env()
        space = env.action_space
        env.close()
        if kind == "demonstrator":
            return KeyboardTeleop(space, keys) if mode == "keyboard" else GamepadTeleop(space)
        names = tuple(action_names(space))
    if mode == "keyboard":
        return KeyboardFeedback(names, keys, hold_key=hold_key)
    return GamepadFeedback(names)


def teaching_window(
    source: Any,
    env_id: str,
    *,
    fps: float | None = None,
    countdown: float = 3.0,
    size: tuple[int, int] = (960, 560),
    title: str | None = None,
    kind: type[TeachingWindow] = TeachingWindow,
    **options: Any,
) -> TeachingWindow:
    """A teaching window for ``source`` at the task's pace for people (or ``fps``).

    The pace is the preset's ``people_fps``; the window shows the preset's scene (the
    keys in the task's words, arrows at the anchor) when the source's keys are the
    task's feedback coordinates (TIPS, state tele-operation), not action dimensions.
    ``kind`` is the window's class (the browser's,
    :class:`~tips_gym.runs.web.page.WebTeachingWindow`, takes ``host`` and ``port`` in
    ``options``).
    """
    preset = presets.get(env_id)
    names = tuple(row[0] for row in source.legend())
    scene = preset.scene if names == tuple(preset.space().names) else None
    return kind(
        source,
        fps=fps if fps is not None else preset.people_fps,
        countdown=countdown,
        size=size,
        title=title or f"tips_gym: teaching {env_id}",
        scene=scene,
        **options,
    )
