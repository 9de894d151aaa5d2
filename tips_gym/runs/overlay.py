"""What feedback does, drawn into the teaching window's frame: arrows and their words.

:class:`Overlay` keeps the latest feedback a person gave and the action it made the
agent execute, and draws them over the frame: an arrow per coordinate asked, at the
coordinate's anchor (:class:`~tips_gym.tasks.scene.Anchor`; in the frame's corner when
the task names none), an arrow of the executed action, and their words. A tap lasts
one step; its arrows stay on screen for :data:`LINGER` seconds after it, drawn hollow,
so that the person sees it was taken.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from tips_gym.tasks.scene import Anchor, Direction, Scene

__all__ = ["ASKED", "EXECUTED", "LINGER", "Frame", "Overlay"]

#: Seconds the arrows of a feedback stay on screen after the step it was given.
LINGER = 0.6
#: The colours of the asked direction and of the executed action (RGB).
ASKED = (235, 110, 20)
EXECUTED = (40, 110, 230)
_ARROW = 70  # pixels
_SHADOW = (20, 20, 20)


@dataclass(frozen=True)
class Frame:
    """Where the env's frame lies in the window: its top-left corner and its scale."""

    left: int
    top: int
    scale: float
    width: int
    height: int

    def point(self, pixel: tuple[float, float]) -> tuple[int, int]:
        """A frame pixel's position in the window."""
        return (round(self.left + pixel[0] * self.scale), round(self.top + pixel[1] * self.scale))


class Overlay:
    """The latest feedback and executed action, and how to draw them over a frame.

    Args:
        scene: The task's :class:`~tips_gym.tasks.scene.Scene` (``None``: coordinate
            names, arrows in the corner).
        names: The feedback coordinates' names.

    """

    def __init__(self, scene: Scene | None, names: tuple[str, ...]) -> None:
        self.scene = scene
        self.names = names
        self.h = np.zeros(len(names), dtype=np.int8)
        self.action: Any = None
        self.substituted = False
        self.given_at = -math.inf
        self.current = False  # the feedback shown was given at the latest step
        self.anchor: Anchor | None = None

    def note(self, tips: dict[str, Any]) -> None:
        """Take a step's ``info["tips"]``: its feedback and executed action."""
        h = np.asarray(tips["feedback"]).ravel()
        self.current = bool(h.size == len(self.names) and h.any())
        if self.current:
            self.h = h.astype(np.int8)
            self.action = tips["action"]
            self.substituted = bool(tips["substituted"])
            self.given_at = time.perf_counter()

    def clear(self) -> None:
        """Forget the shown feedback (an episode starts)."""
        self.h = np.zeros_like(self.h)
        self.given_at = -math.inf
        self.current = False

    def locate(self, env: Any) -> None:
        """Ask the scene where the coordinates sit in the frame just rendered."""
        anchor = self.scene.anchor if self.scene is not None else None
        self.anchor = anchor(getattr(env, "unwrapped", env)) if anchor is not None else None

    @property
    def showing(self) -> bool:
        """Whether there is feedback to show now."""
        lingering = time.perf_counter() - self.given_at <= LINGER
        return bool(self.h.any()) and (self.current or lingering)

    def asked(self) -> list[str]:
        """The directions asked, in the task's words (``["pole tip right"]``)."""
        out = []
        for i, sign in enumerate(self.h):
            if sign:
                cue = self.scene.cues[i] if self.scene is not None else None
                named = f"{self.names[i]}{'+' if sign > 0 else '-'}"
                out.append(cue.words(int(sign)) if cue else named)
        return out

    def executed(self) -> str | None:
        """The executed action in words, when the feedback substituted it."""
        if not (self.showing and self.substituted):
            return None
        if self.scene is not None:
            return self.scene.describe(self.action)
        values = np.atleast_1d(np.asarray(self.action, dtype=float)).ravel()
        return ", ".join(f"{v:.3g}" for v in values)

    def draw(self, screen: Any, frame: Frame, font: Any) -> None:
        """Draw the arrows and their words over ``frame`` on ``screen``."""
        if not self.showing:
            return
        hollow = not self.current
        anchor = self.anchor
        corner = (frame.left + 70, round(frame.top + frame.height * frame.scale - 70))
        at = frame.point(anchor.pixel) if anchor is not None else corner
        for i, sign in enumerate(self.h):
            if not sign:
                continue
            direction = _direction(anchor, i)
            _arrow(screen, at, direction, int(sign), ASKED, hollow)
        words = self.asked()
        label = font.render("asked: " + ", ".join(words), True, ASKED)
        screen.blit(label, (at[0] + 14, at[1] - 44))
        executed = self.executed()
        if executed is None:
            return
        push = anchor.action_pixel if anchor is not None else None
        pointing = self.scene.action_direction if self.scene is not None else None
        where = frame.point(push) if push is not None else (at[0], at[1] + 60)
        if pointing is not None:
            _arrow(screen, where, pointing(self.action), 1, EXECUTED, hollow)
        text = font.render("executed: " + executed, True, EXECUTED)
        screen.blit(text, (where[0] + 14, where[1] + 10))


def _direction(anchor: Anchor | None, index: int) -> Direction:
    """Coordinate ``index``'s screen direction: the anchor's, else right, up, ... ."""
    if anchor is not None and index < len(anchor.directions):
        return anchor.directions[index]
    return ((1.0, 0.0), (0.0, -1.0), (0.7, -0.7))[index % 3]


def _arrow(
    screen: Any, at: tuple[int, int], direction: Direction, sign: int, colour: Any, hollow: bool
) -> None:
    """An arrow from ``at`` along ``sign * direction`` (a turning arrow for ``None``)."""
    import pygame

    if direction is None:
        _turn(screen, at, sign, colour, hollow)
        return
    dx, dy = sign * direction[0], sign * direction[1]
    if dx == 0 and dy == 0:
        pygame.draw.circle(screen, colour, at, 10, 0 if not hollow else 3)
        return
    end = (at[0] + dx * _ARROW, at[1] + dy * _ARROW)
    _line(screen, at, end, colour, hollow)
    _head(screen, end, (dx, dy), colour, hollow)


def _line(screen: Any, start: Any, end: Any, colour: Any, hollow: bool) -> None:
    import pygame

    pygame.draw.line(screen, _SHADOW, start, end, 9)
    pygame.draw.line(screen, colour if not hollow else (250, 250, 250), start, end, 5)
    if hollow:
        pygame.draw.line(screen, colour, start, end, 2)


def _head(screen: Any, tip: Any, direction: tuple[float, float], colour: Any, hollow: bool) -> None:
    import pygame

    dx, dy = direction
    back = (tip[0] - 18 * dx, tip[1] - 18 * dy)
    side = (-dy * 11, dx * 11)
    points = [tip, (back[0] + side[0], back[1] + side[1]), (back[0] - side[0], back[1] - side[1])]
    pygame.draw.polygon(screen, colour, points, 0 if not hollow else 3)
    pygame.draw.polygon(screen, _SHADOW, points, 1)


def _turn(screen: Any, at: tuple[int, int], sign: int, colour: Any, hollow: bool) -> None:
    """A three-quarter circle around ``at``, its head counter-clockwise for ``+1``."""
    import pygame

    radius = 34
    rect = pygame.Rect(at[0] - radius, at[1] - radius, 2 * radius, 2 * radius)
    pygame.draw.arc(screen, _SHADOW, rect, 0.3, 4.2, 8)
    pygame.draw.arc(screen, colour, rect, 0.3, 4.2, 5 if not hollow else 2)
    angle = 4.2 if sign > 0 else 0.3  # the arc's end where the head points on
    tip = (at[0] + radius * math.cos(angle), at[1] - radius * math.sin(angle))
    turn = -1.0 if sign > 0 else 1.0
    tangent = (turn * math.sin(angle), turn * math.cos(angle))
    _head(screen, tip, tangent, colour, hollow)
