"""Text screens between teaching episodes: consent, instructions, results, thanks.

:func:`show` draws a title, wrapped paragraphs and the keys that go on, in the teaching
window's colours, and waits for one of those keys. Esc or closing the window answers
``None``, so the caller can stop and keep what was done.

A :class:`Display` draws them somewhere else than pygame's window (a web page,
:class:`~tips_gym.runs.web.display.WebDisplay`): the screens and the questionnaire draw
on its surface, show it with its ``present`` and read its events, so that the same code
asks the same questions wherever they are shown.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any, Protocol

from tips_gym.runs.window import PALETTE

__all__ = ["Display", "close_display", "keys_text", "open_display", "show", "wrap"]

_BACKGROUND, _TEXT, _DIM, _ACCENT, _ = PALETTE
_MARGIN = 40


class Display(Protocol):
    """Where screens are shown instead of pygame's window, and where their events come from."""

    def surface(self, size: tuple[int, int]) -> Any:
        """A pygame surface of ``size`` to draw a screen on."""

    def present(self, surface: Any) -> None:
        """Show what was drawn on ``surface``."""

    def events(self, wait: float = 0.0) -> list[Any]:
        """The pygame events since the last call, waiting up to ``wait`` seconds for one."""

    def record(self, trace: Callable[[dict[str, Any]], None] | None) -> None:
        """Write what happens to the display itself to ``trace`` (``None``: stop).

        A pygame window's is its ``{"event": "window"}``; a web page's, its connection.
        """

    def set_repeat(self, delay: int = 0, interval: int = 0) -> tuple[int, int]:
        """Repeat a held key's key-down as ``pygame.key.set_repeat`` does; the old setting.

        ``delay`` and ``interval`` are milliseconds; 0 (the default) repeats no key.
        """


def wrap(text: str, fits: Callable[[str], bool]) -> list[str]:
    """``text``'s paragraphs broken into lines that ``fits``; blank lines kept."""
    lines: list[str] = []
    for paragraph in text.split("\n"):
        line = ""
        for word in paragraph.split():
            candidate = f"{line} {word}".strip()
            if line and not fits(candidate):
                lines.append(line)
                line = word
            else:
                line = candidate
        lines.append(line)
    return lines


def show(
    title: str,
    body: str,
    keys: Mapping[str, str],
    *,
    size: tuple[int, int] = (960, 560),
    caption: str = "tips_gym",
    trace: Callable[[dict[str, Any]], None] | None = None,
    name: str = "screen",
    timeout: float | None = None,
    display: Display | None = None,
) -> str | None:
    """Show a screen until one of ``keys`` is pressed; the answer is that key's name.

    Args:
        title: The heading.
        body: Paragraphs, separated by newlines.
        keys: pygame key names (``"return"``, ``"y"``) and what each does; shown at the
            bottom.
        size: The window size.
        caption: The window title.
        trace: Called with ``{"event": "window", ...}`` when the window opens and
            ``{"event": "screen", "screen": name}`` when the screen is shown.
        name: The screen's name in the trace.
        timeout: Seconds after which the first key is the answer (``None``: wait).
        display: Where the screen is shown (``None``: pygame's window, see
            :func:`open_display`).

    Returns:
        The key's name, or ``None`` after Esc or closing the window.

    """
    import pygame

    screen = open_display(size, caption, trace) if display is None else display.surface(size)
    if trace is not None:
        trace({"event": "screen", "screen": name})
    _draw(screen, title, body, keys)
    if display is None:
        pygame.display.flip()
    else:
        display.present(screen)
    end = None if timeout is None else time.monotonic() + timeout
    while end is None or time.monotonic() < end:
        for event in pygame.event.get() if display is None else display.events():
            if event.type == pygame.QUIT:
                return None
            if event.type == pygame.KEYDOWN:
                key = pygame.key.name(event.key)
                if key == "escape":
                    return None
                if key in keys:
                    return key
        time.sleep(1 / 60)
    return next(iter(keys))


def open_display(
    size: tuple[int, int],
    caption: str = "tips_gym",
    trace: Callable[[dict[str, Any]], None] | None = None,
) -> Any:
    """The open display of ``size``, or a new one (traced as ``{"event": "window"}``).

    A session opens it once: the screens, the questionnaire and the teaching window
    then all draw into the same window instead of closing and opening their own.
    """
    import pygame

    os.environ.setdefault("SDL_FRAMEBUFFER_ACCELERATION", "0")  # see runs.window.open
    pygame.display.init()
    pygame.font.init()
    current = pygame.display.get_surface()
    if current is not None and current.get_size() == tuple(size):
        return current
    screen = pygame.display.set_mode(size)
    pygame.display.set_caption(caption)
    if trace is not None:
        window = pygame.display.get_wm_info().get("window")
        trace({"event": "window", "id": window, "size": list(size)})
    return screen


def close_display() -> None:
    """Close the display :func:`open_display` opened."""
    import pygame

    pygame.display.quit()


def _draw(screen: Any, title: str, body: str, keys: Mapping[str, str]) -> None:
    import pygame

    width, height = screen.get_size()
    screen.fill(_BACKGROUND)
    heading, text, small = (pygame.font.Font(None, n) for n in (44, 28, 24))
    screen.blit(heading.render(title, True, _ACCENT), (_MARGIN, _MARGIN))
    y = _MARGIN + 60
    fits = _fits(text, width - 2 * _MARGIN)
    for line in wrap(body, fits):
        if y > height - 90:
            break
        screen.blit(text.render(line, True, _TEXT), (_MARGIN, y))
        y += 32
    footer = "    ".join(f"{_label(k)}: {what}" for k, what in keys.items()) + "    Esc: stop"
    screen.blit(small.render(footer, True, _DIM), (_MARGIN, height - _MARGIN - 10))


def _fits(font: Any, width: int) -> Callable[[str], bool]:
    return lambda line: bool(font.size(line)[0] <= width)


def _label(key: str) -> str:
    return {"return": "Enter", "space": "Space"}.get(key, key.upper())


def keys_text(legend: Sequence[tuple[str, str, str]]) -> str:
    """A source's key legend (``(name, minus, plus)`` rows) as lines for a screen."""
    return "\n".join(f"{name}: {minus} / {plus}".rstrip(" /") for name, minus, plus in legend)
