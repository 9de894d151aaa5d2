"""A headless teaching window that posts scheduled key events (SDL's dummy driver)."""

from __future__ import annotations

from typing import Any

import pygame

from tips_gym.runs.window import TeachingWindow

Schedule = dict[tuple[int, int], list[pygame.event.Event]]


class ScheduledWindow(TeachingWindow):
    """Posts key events when the window reaches (episode, step), as a person would."""

    def __init__(self, schedule: Schedule, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.schedule = schedule

    def pump(self) -> None:
        for event in self.schedule.pop(self._position, []):
            pygame.event.post(event)
        super().pump()


def key(kind: int, code: int) -> pygame.event.Event:
    """A key event of ``kind`` (``pygame.KEYDOWN``/``KEYUP``) for key ``code``."""
    return pygame.event.Event(kind, key=code)
