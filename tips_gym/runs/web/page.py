"""The teaching window in a browser: the same window, drawn for a web page instead of a screen.

:class:`WebTeachingWindow` is a :class:`~tips_gym.runs.window.TeachingWindow` whose
screen is an offscreen surface sent to the page as JPEG frames, and whose key events come
from the page (its keyboard, and a gamepad through the browser's Gamepad API, pressing
the same keys). Everything else is the window's own: the pace, the HUD and the overlay,
the window keys, practice, evaluation, the feedback log and ``session.jsonl``. The server
owns the pace; while no page is connected, or the connection is stalled, the session is
paused and the keys held are released. A participant's session of a user study hands
every teaching window the page it already serves (``server``), so the participant keeps
one address from the consent to the questionnaire.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterable
from typing import Any

from tips_gym.feedback.keyboard import RESERVED_KEYS, key_code
from tips_gym.runs.web.server import Limits, PageEvent, PageServer, TeacherLink
from tips_gym.runs.window import TRACE, TeachingWindow

__all__ = ["LOCAL_HOSTS", "WebTeachingWindow", "pygame_events", "warn_if_reachable"]

#: Addresses that only this machine reaches.
LOCAL_HOSTS = ("127.0.0.1", "localhost", "::1")
_OFFLINE = "waiting for the browser"


class WebTeachingWindow(TeachingWindow):
    """A teaching window shown in a web page, served on ``host:port``.

    Args:
        source: The person's input, as for :class:`~tips_gym.runs.window.TeachingWindow`
            (the keyboard source: the page sends key names of its key map).
        host: The address to listen on; ``127.0.0.1`` (default) is this machine only.
        port: The port; 0 (default) picks a free one.
        limits: The page's message rules and the stall time (:class:`Limits`).
        announce: Called once with the page's URL (the token included) when the server
            starts; default: printed to standard output.
        server: A page already served (a study session's): the window draws into it and
            leaves it running when it closes; ``host``, ``port``, ``limits`` and
            ``announce`` are then the server's owner's.
        **options: The window's options (``fps``, ``countdown``, ``size``, ``scene``, ...).

    Example:
        >>> from tips_gym.feedback.keyboard import KeyboardFeedback
        >>> window = WebTeachingWindow(KeyboardFeedback(["x"]), fps=50, announce=lambda url: None)
        >>> window.state
        'waiting for the browser'
        >>> window.close()

    """

    def __init__(
        self,
        source: Any,
        *,
        host: str = "127.0.0.1",
        port: int = 0,
        limits: Limits | None = None,
        announce: Callable[[str], object] | None = None,
        server: PageServer | None = None,
        **options: Any,
    ) -> None:
        if not isinstance(host, str) or not host:
            raise ValueError(f"host must be an address such as '127.0.0.1', got {host!r}")
        self._user_paused = False
        super().__init__(source, **options)
        keys = _page_keys(source)
        hello = {"keys": [list(row) for row in source.legend()], "title": self.title,
                 "fps": self.fps}  # fmt: skip
        self._owns_server = server is None
        if server is None:
            server = PageServer(TeacherLink(keys, limits, hello=hello), host, port)
        else:
            server.link.allow(keys)
            server.link.greet(**hello, help=None)  # the page's own help on teaching
        self.link = server.link
        self._server = server
        self.host, self.port = server.host, server.port
        self.url = self._server.url
        self._announce = announce or _print
        self._online = False

    @property
    def paused(self) -> bool:
        """Paused by the person (P), or no page connected (or its connection stalled)."""
        return self._user_paused or not getattr(self, "_online", False)

    @paused.setter
    def paused(self, value: bool) -> None:
        self._user_paused = bool(value)

    @property
    def state(self) -> str:
        """The window's states, and ``waiting for the browser`` while no page is connected."""
        return _OFFLINE if not self._online else super().state

    def _toggle_pause(self) -> None:
        self._user_paused = not self._user_paused

    def open(self) -> None:
        """Start the page's server (the first draw does it too) and announce its URL."""
        if self._screen is not None:
            return
        import pygame

        pygame.font.init()
        self._screen = pygame.Surface(self.size)
        self._owns_display = False
        if self._owns_server:
            self._server.start()
            warn_if_reachable(self.host, self.port)
            self._announce(self.url)
        if self.run is not None:
            self._trace = (self.run / TRACE).open("a", buffering=1)
            self._write({"event": "window", "ui": "web", "host": self.host, "port": self.port,
                         "size": list(self.size)})  # fmt: skip
            self._write_pace()

    def close(self) -> None:
        """Write the summary, tell the page the session ended and stop the server (its own)."""
        super().close()
        if self._owns_server:
            self._server.stop()

    def summary(self) -> dict[str, Any]:
        """The window's summary and the page's median round trip (``None``: never connected)."""
        rtt = self.link.round_trip()
        return {**super().summary(), "round_trip_ms": None if rtt is None else 1000 * rtt}

    def _events(self) -> list[Any]:
        """The page's keys as pygame key events; a lost page releases the keys held."""
        import pygame

        online = self.link.connected()
        keys = [event for event in self.link.events() if event.kind != "click"]
        events = pygame_events(keys, self.size)
        if online != self._online:
            self._online = online
            if not online:
                events.append(pygame.event.Event(pygame.WINDOWFOCUSLOST))
            rtt = self.link.round_trip()
            self._write({"event": "connection", "connected": online, **self._where(),
                         "round_trip_ms": None if rtt is None else 1000 * rtt})  # fmt: skip
        self.link.state = self.state
        return events

    def _present(self) -> None:
        """Hand the drawn surface to the page's server (when it can send one now)."""
        if self.link.wants_frame():
            import pygame

            self.link.publish(pygame.image.tobytes(self._screen, "RGB"), self.size)


def pygame_events(events: Iterable[PageEvent], size: tuple[int, int]) -> list[Any]:
    """A page's events as pygame's: keys (with when they were pressed), a lost focus, clicks.

    A click is the left button going down and up at its pixel in a frame of ``size``.
    """
    import pygame

    out = []
    for event in events:
        if event.kind == "blur":
            out.append(pygame.event.Event(pygame.WINDOWFOCUSLOST))
        elif event.kind == "click":
            width, height = size
            pos = (min(int(event.x * width), width - 1), min(int(event.y * height), height - 1))
            out += [pygame.event.Event(kind, pos=pos, button=1)
                    for kind in (pygame.MOUSEBUTTONDOWN, pygame.MOUSEBUTTONUP)]  # fmt: skip
        else:
            kind = pygame.KEYDOWN if event.down else pygame.KEYUP
            out.append(pygame.event.Event(kind, key=key_code(event.key), pressed_at=event.at))
    return out


def warn_if_reachable(host: str, port: int) -> None:
    """Warn on standard error when the page listens where other machines reach it."""
    if host not in LOCAL_HOSTS:
        print(
            f"tips-gym: the teaching page listens on {host}:{port}, reachable from other "
            "machines; anyone with the URL can teach. Serve it behind TLS (docs/web.md).",
            file=sys.stderr,
        )


def _page_keys(source: Any) -> list[str]:
    """The key names a page may press: the source's key map and the window's keys."""
    names = [key for _, minus, plus in source.legend() for key in (minus, plus)]
    hold = getattr(source, "hold_key", None)
    names += [hold] if hold else []
    names += [*RESERVED_KEYS, "keypad -", "keypad +"]
    for name in names:
        try:
            key_code(name)
        except ValueError:
            raise ValueError(
                f"the web page sends keys, and {type(source).__name__}'s {name!r} is none: "
                "teach with --feedback keyboard (a gamepad on the browser's machine presses "
                "the same keys through the page)"
            ) from None
    return names


def _print(url: str) -> None:
    print(f"tips-gym: teach in a browser at {url}", flush=True)
