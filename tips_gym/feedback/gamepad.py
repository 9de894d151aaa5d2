"""Feedback from a gamepad: a stick pushed past its dead zone gives the sign.

:class:`GamepadFeedback` reads one pygame joystick axis per feedback coordinate (the
left stick's x for coordinate 0, its y, pushed up, for coordinate 1, ...) and the D-pad
as a second way to press. Like the keyboard, it leaves the window to its owner, which
pumps pygame's events before every step.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Protocol

import numpy as np

from tips_gym.core.credit import PERSON, ReactionTime
from tips_gym.feedback.keyboard import InteractiveSource

__all__ = ["GamepadFeedback", "Joystick", "open_joystick"]


class Joystick(Protocol):
    """The part of ``pygame.joystick.JoystickType`` a gamepad source reads."""

    def get_numaxes(self) -> int:
        """How many axes the device has."""

    def get_axis(self, axis: int, /) -> float:
        """Axis ``axis``'s position in ``[-1, 1]``."""

    def get_numhats(self) -> int:
        """How many hats (D-pads) the device has."""

    def get_hat(self, hat: int, /) -> tuple[int, int]:
        """Hat ``hat``'s ``(x, y)`` in ``{-1, 0, 1}``."""


def open_joystick(index: int = 0) -> Any:
    """Open pygame joystick ``index``.

    Raises:
        ValueError: When pygame sees no joystick with that index.

    """
    import pygame

    pygame.joystick.init()
    count = pygame.joystick.get_count()
    if not 0 <= index < count:
        raise ValueError(
            f"no gamepad {index}: pygame sees {count} joystick(s). Connect one, or teach "
            "with --feedback keyboard"
        )
    joystick = pygame.joystick.Joystick(index)
    joystick.init()
    return joystick


class GamepadFeedback(InteractiveSource):
    """Binary corrective feedback from gamepad axes (and the D-pad for the first two).

    Args:
        names: The feedback coordinates' names.
        joystick: A pygame joystick (default: :func:`open_joystick` ``(0)``).
        axes: The axis of each coordinate (default ``0, 1, 2, ...``).
        invert: Per coordinate, whether pushing the axis negative means +1 (default:
            coordinate 1 inverted, so that pushing the stick up means up).
        dead_zone: An axis within ``[-dead_zone, dead_zone]`` gives no feedback.
        reaction_time: The person's reaction time, which credit assignment reads
            (default :data:`~tips_gym.core.credit.PERSON`; see
            :class:`~tips_gym.feedback.keyboard.InteractiveSource`, which also
            describes ``step_seconds``).

    Example:
        >>> class Stick:  # any object with pygame's joystick methods
        ...     def get_numaxes(self): return 2
        ...     def get_axis(self, i): return (0.9, 0.1)[i]
        ...     def get_numhats(self): return 0
        ...     def get_hat(self, i): return (0, 0)
        >>> GamepadFeedback(["x", "z"], joystick=Stick())(None, None, {}).tolist()
        [1, 0]

    """

    def __init__(
        self,
        names: Sequence[str],
        *,
        joystick: Joystick | None = None,
        axes: Sequence[int] | None = None,
        invert: Sequence[bool] | None = None,
        dead_zone: float = 0.5,
        reaction_time: ReactionTime = PERSON,
    ) -> None:
        super().__init__(len(names), reaction_time=reaction_time)
        self.names = tuple(names)
        self.joystick = open_joystick() if joystick is None else joystick
        self.axes = tuple(range(self.k)) if axes is None else tuple(int(a) for a in axes)
        n_axes = self.joystick.get_numaxes()
        if len(self.axes) != self.k or not all(0 <= a < n_axes for a in self.axes):
            raise ValueError(
                f"need one axis in 0..{n_axes - 1} per coordinate {list(self.names)}, "
                f"got {list(self.axes)}"
            )
        signs = [i == 1 for i in range(self.k)] if invert is None else list(invert)
        if len(signs) != self.k:
            raise ValueError(f"invert needs one entry per coordinate, got {len(signs)}")
        self._signs = np.where(signs, -1.0, 1.0)
        if not 0.0 <= dead_zone < 1.0:
            raise ValueError(f"dead_zone must be in [0, 1), got {dead_zone!r}")
        self.dead_zone = float(dead_zone)
        self._last = np.zeros(self.k, dtype=np.int8)

    def handle(self, event: Any) -> bool:
        """Note when a stick or the D-pad first moves (for the latency record)."""
        import pygame

        if event.type in (pygame.JOYAXISMOTION, pygame.JOYHATMOTION):
            if self._pressed_at is None and not self._last.any():
                import time

                self._pressed_at = time.perf_counter()
            return True
        return False

    def __call__(self, obs: Any, action: Any, info: dict[str, Any]) -> np.ndarray:
        """``h`` from where the sticks (and D-pad) are now."""
        values = np.array([self.joystick.get_axis(a) for a in self.axes]) * self._signs
        h = np.where(np.abs(values) > self.dead_zone, np.sign(values), 0).astype(np.int8)
        if self.joystick.get_numhats():
            hat_x, hat_y = self.joystick.get_hat(0)
            for index, value in ((0, hat_x), (1, hat_y)):
                if index < self.k and value and not h[index]:
                    h[index] = np.int8(np.sign(value))
        self._last = h
        self._note_feedback(h)
        return h

    def active(self) -> list[str]:
        """The coordinates being pushed at the last step, as ``"name+"``/``"name-"``."""
        return [
            f"{name}{'+' if value > 0 else '-'}"
            for name, value in zip(self.names, self._last, strict=True)
            if value
        ]

    def legend(self) -> list[tuple[str, str, str]]:
        """``(coordinate, minus, plus)`` rows naming the stick directions."""
        rows = []
        for i, (name, axis) in enumerate(zip(self.names, self.axes, strict=True)):
            low, high = ("axis -", "axis +") if self._signs[i] > 0 else ("axis +", "axis -")
            rows.append((name, f"{low}{axis}", f"{high}{axis}"))
        return rows
