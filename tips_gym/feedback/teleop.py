"""Inputs for the study's other interfaces, in the same teaching window.

- **Action-space feedback** (D-COACH): :func:`action_feedback` is a
  :class:`~tips_gym.feedback.keyboard.KeyboardFeedback` whose coordinates are the action's
  dimensions, so that ``h`` says per action dimension "more" or "less".
- **State-space tele-operation**: the person commands the desired state with the same
  :class:`~tips_gym.feedback.keyboard.KeyboardFeedback` as TIPS; the action comes from the
  forward dynamics model.
- **Action-space tele-operation**: :class:`KeyboardTeleop` and :class:`GamepadTeleop`
  command the action itself.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from gymnasium import spaces

from tips_gym.feedback.gamepad import Joystick, open_joystick
from tips_gym.feedback.keyboard import (
    InteractiveSource,
    KeyBindings,
    KeyboardFeedback,
    key_code,
)

__all__ = ["GamepadTeleop", "KeyboardTeleop", "action_feedback", "action_names"]


def action_names(action_space: spaces.Space[Any]) -> list[str]:
    """Names of an action space's dimensions: ``action`` for Discrete, ``action_i`` for Box."""
    if isinstance(action_space, spaces.Discrete):
        return ["action"]
    if isinstance(action_space, spaces.Box) and len(action_space.shape) == 1:
        return [f"action_{i}" for i in range(action_space.shape[0])]
    raise TypeError(f"action inputs take Discrete or 1-D Box action spaces, got {action_space}")


def action_feedback(
    action_space: spaces.Space[Any],
    bindings: KeyBindings | str | Mapping[str, Sequence[str]] | None = None,
) -> KeyboardFeedback:
    """Keyboard feedback per action dimension (for D-COACH); Left/Right for dimension 0.

    For a Discrete action the single coordinate ``action`` says "a higher-numbered
    action" (+1) or "a lower one" (-1).
    """
    return KeyboardFeedback(action_names(action_space), bindings)


class _Teleop:
    """Shared by the tele-operation inputs: the action space and the neutral action."""

    def __init__(self, action_space: spaces.Space[Any]) -> None:
        self.names = action_names(action_space)
        self.action_space = action_space
        if isinstance(action_space, spaces.Box):
            low, high = action_space.low, action_space.high
            self.neutral: Any = np.clip(np.zeros_like(low), low, high).astype(action_space.dtype)
        else:
            self.neutral = None

    def _box(self, direction: np.ndarray, magnitude: np.ndarray) -> np.ndarray:
        box = self.action_space
        assert isinstance(box, spaces.Box)
        return np.clip(self.neutral + direction * magnitude, box.low, box.high).astype(box.dtype)


class KeyboardTeleop(_Teleop, InteractiveSource):
    """Tele-operation in action space from held keys.

    Discrete actions: with two actions, Left commands the first and Right the second;
    with more, the number keys ``1`` ... ``9`` command them in order. Box actions: one
    key pair per dimension (Left/Right, Down/Up, ...); a held key commands that
    dimension's bound (or ``±magnitude``), a released one the neutral value (0, clipped).

    Args:
        action_space: The env's action space (Discrete or 1-D Box).
        bindings: Key pairs for Box dimensions (as for
            :class:`~tips_gym.feedback.keyboard.KeyBindings`).
        magnitude: The command of a held key per Box dimension (default: the bound).

    Example:
        >>> import pygame
        >>> from gymnasium.spaces import Discrete
        >>> teleop = KeyboardTeleop(Discrete(2))
        >>> teleop(None) is None  # nothing held: no command
        True
        >>> _ = teleop.handle(pygame.event.Event(pygame.KEYDOWN, key=pygame.K_RIGHT))
        >>> teleop(None)
        1

    """

    def __init__(
        self,
        action_space: spaces.Space[Any],
        bindings: KeyBindings | str | Mapping[str, Sequence[str]] | None = None,
        magnitude: float | Sequence[float] | None = None,
    ) -> None:
        _Teleop.__init__(self, action_space)
        InteractiveSource.__init__(self, len(self.names))
        if isinstance(action_space, spaces.Discrete):
            n = int(action_space.n)
            if n > 9:
                raise ValueError(f"keyboard tele-operation takes up to 9 actions, got {n}")
            keys = ["left", "right"] if n == 2 else [str(i + 1) for i in range(n)]
            self._codes = {key_code(k): int(action_space.start) + i for i, k in enumerate(keys)}
            self._legend = [(f"action {a}", key, "") for key, a in zip(keys, range(n), strict=True)]
            self._feedback: KeyboardFeedback | None = None
        else:
            self._feedback = KeyboardFeedback(self.names, bindings)
            self._legend = self._feedback.legend()
            assert isinstance(action_space, spaces.Box)
            bound = np.maximum(np.abs(action_space.low), np.abs(action_space.high))
            self._magnitude = (
                bound
                if magnitude is None
                else np.broadcast_to(np.asarray(magnitude, dtype=np.float64), bound.shape)
            )
        self._held: list[int] = []

    def handle(self, event: Any) -> bool:
        """Take a pygame key event; True when it was one of this input's keys."""
        import pygame

        if self._feedback is not None:
            used = self._feedback.handle(event)
            if used and event.type == pygame.KEYDOWN:
                self._note_press(event)
            return used
        code = getattr(event, "key", None)
        if code not in self._codes or event.type not in (pygame.KEYDOWN, pygame.KEYUP):
            return False
        if code in self._held:
            self._held.remove(code)
        if event.type == pygame.KEYDOWN:
            self._held.append(code)
            self._note_press(event)
        return True

    def __call__(self, obs: Any) -> Any:
        """The commanded action, or None when no key commands one (Discrete)."""
        if self._feedback is not None:
            direction = self._feedback(obs, None, {}).astype(np.float64)
            self._note_feedback(direction)
            return self._box(direction, self._magnitude)
        if not self._held:
            return None
        self._note_feedback(np.ones(1))
        return self._codes[self._held[-1]]  # the latest key wins

    def active(self) -> list[str]:
        """The held keys, for a display."""
        if self._feedback is not None:
            return self._feedback.active()
        return [f"action {self._codes[c]}" for c in self._held]

    def legend(self) -> list[tuple[str, str, str]]:
        """``(what, key, key)`` rows."""
        return list(self._legend)


class GamepadTeleop(_Teleop, InteractiveSource):
    """Tele-operation in action space from gamepad axes, proportional past the dead zone.

    Box actions: axis ``i`` commands dimension ``i`` (axis 1 inverted, so up is +),
    scaled from the dead zone's edge to the bound. Discrete actions with two choices:
    the stick's x past the dead zone picks left (first) or right (second).

    Args:
        action_space: Discrete (two actions) or 1-D Box.
        joystick: A pygame joystick (default: the first one).
        dead_zone: Axis values within it command nothing.

    """

    def __init__(
        self,
        action_space: spaces.Space[Any],
        *,
        joystick: Joystick | None = None,
        dead_zone: float = 0.2,
    ) -> None:
        _Teleop.__init__(self, action_space)
        InteractiveSource.__init__(self, len(self.names))
        if isinstance(action_space, spaces.Discrete) and action_space.n != 2:
            raise ValueError(f"gamepad tele-operation takes 2 discrete actions, got {action_space}")
        if not 0.0 <= dead_zone < 1.0:
            raise ValueError(f"dead_zone must be in [0, 1), got {dead_zone!r}")
        self.dead_zone = float(dead_zone)
        self.joystick = open_joystick() if joystick is None else joystick
        if self.joystick.get_numaxes() < self.k:
            raise ValueError(
                f"the gamepad has {self.joystick.get_numaxes()} axes; {self.k} are needed"
            )
        self._signs = np.where(np.arange(self.k) == 1, -1.0, 1.0)

    def handle(self, event: Any) -> bool:
        """Gamepad events carry no state this input needs (axes are read when asked)."""
        return False

    def __call__(self, obs: Any) -> Any:
        """The commanded action, or None when the stick rests (Discrete)."""
        values = np.array([self.joystick.get_axis(i) for i in range(self.k)]) * self._signs
        past = np.clip((np.abs(values) - self.dead_zone) / (1 - self.dead_zone), 0, 1)
        command = np.sign(values) * past
        if isinstance(self.action_space, spaces.Discrete):
            if not command[0]:
                return None
            return int(self.action_space.start) + int(command[0] > 0)
        box = self.action_space
        assert isinstance(box, spaces.Box)
        return self._box(command, np.maximum(np.abs(box.low), np.abs(box.high)))

    def active(self) -> list[str]:
        """Axes past the dead zone."""
        return [
            name
            for i, name in enumerate(self.names)
            if abs(self.joystick.get_axis(i)) > self.dead_zone
        ]

    def legend(self) -> list[tuple[str, str, str]]:
        """``(dimension, minus, plus)`` rows naming the axes."""
        return [(n, f"axis {i} -", f"axis {i} +") for i, n in enumerate(self.names)]
