"""One web page for a participant's whole session: the screens, the teaching, the questionnaire.

:class:`WebDisplay` is a :class:`~tips_gym.runs.screens.Display` served in a browser.
The consent, instructions and result screens (:func:`~tips_gym.runs.screens.show`) and
the :class:`~tips_gym.runs.questionnaire.Questionnaire` draw on its offscreen surfaces
with their own code, which it sends to the page as frames; they read the page's keys
and clicks as pygame events. Each teaching window of the session
(:class:`~tips_gym.runs.web.page.WebTeachingWindow`, :meth:`WebDisplay.window_options`)
draws into the same page, so the participant keeps one address and one token from the
consent to the last questionnaire.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable
from typing import Any

from tips_gym.runs.questionnaire import KEYS as QUESTIONNAIRE_KEYS
from tips_gym.runs.web.page import WebTeachingWindow, pygame_events, warn_if_reachable
from tips_gym.runs.web.server import Limits, PageEvent, PageServer, TeacherLink

__all__ = ["SCREEN_KEYS", "KeyRepeat", "WebDisplay"]

#: The keys the page may press before a teaching window adds its own: the screens' keys
#: (a consent's Y and N, Enter, Esc) and the questionnaire's.
SCREEN_KEYS = ("y", "n", *QUESTIONNAIRE_KEYS)
_WAITING = "waiting for your answer"
_HELP = (
    "Keep this page in front and answer with the keys written at the bottom of each "
    "screen; on the questionnaire a click on the scale or a box answers too. While this "
    "page is closed or its connection is lost, the session waits."
)


class KeyRepeat:
    """Repeated key-downs for the page's held keys, as ``pygame.key.set_repeat`` makes them.

    The page sends one key-down per press (it drops the browser's own repeats), so a
    key held on a screen that repeats (the questionnaire's scales) is repeated here: a
    key-down ``delay`` seconds after the press, then one every ``interval``, until its
    key-up or a lost focus. A key pressed before :meth:`set` is not repeated. Times are
    ``time.perf_counter``'s, as the page's events have them.

    Example:
        >>> repeat = KeyRepeat()
        >>> repeat.set(400, 50)
        (0, 0)
        >>> events = repeat.feed([PageEvent("key", "right", True, at=10.0)], now=10.5)
        >>> [round(event.at - 10, 2) for event in events]
        [0.0, 0.4, 0.45, 0.5]

    """

    def __init__(self) -> None:
        self._setting = (0, 0)
        self._due: dict[str, tuple[float, int]] = {}  # a held key's first repeat, repeats so far

    def set(self, delay: int = 0, interval: int = 0) -> tuple[int, int]:
        """Repeat after ``delay`` ms, then every ``interval`` ms (0: no repeat); the old setting."""
        if delay < 0 or interval < 0:
            raise ValueError(f"a repeat's delay and interval are >= 0 ms, got {delay}, {interval}")
        old, self._setting = self._setting, (int(delay), int(interval or delay))
        self._due.clear()
        return old

    def wait(self, now: float) -> float:
        """Seconds from ``now`` to the next repeat (``math.inf``: none is due)."""
        return max(0.0, min(map(self._next, self._due.values())) - now) if self._due else math.inf

    def feed(self, events: Iterable[PageEvent], now: float) -> list[PageEvent]:
        """``events`` with the repeats due among them and up to ``now``, in time order."""
        out: list[PageEvent] = []
        for event in events:
            if event.kind == "key":
                out += self._repeats(event.at)
            out.append(event)
            self._track(event)
        return out + self._repeats(now)

    def _track(self, event: PageEvent) -> None:
        if event.kind == "blur":
            self._due.clear()
        elif event.kind == "key" and event.down and self._setting[0] > 0:
            self._due[event.key] = (event.at + self._setting[0] / 1000, 0)
        elif event.kind == "key":
            self._due.pop(event.key, None)

    def _next(self, due: tuple[float, int]) -> float:
        first, done = due
        return first + done * self._setting[1] / 1000

    def _repeats(self, until: float) -> list[PageEvent]:
        out = []
        for key, (first, done) in self._due.items():
            while (at := self._next((first, done))) <= until:
                out.append(PageEvent("key", key, True, at))
                done += 1
            self._due[key] = (first, done)
        return sorted(out, key=lambda event: event.at)


class WebDisplay:
    """A participant's session served as one web page on ``host:port``.

    Args:
        host: The address to listen on; ``127.0.0.1`` (default) is this machine only.
        port: The port; 0 (default) picks a free one.
        limits: The page's message rules (:class:`~tips_gym.runs.web.server.Limits`).
        announce: Called once with the page's URL (the token included) when the server
            starts; default: printed to standard output.
        title: The page's title.

    Example:
        >>> display = WebDisplay(announce=lambda url: None)
        >>> display.surface((640, 420)).get_size()
        (640, 420)
        >>> "token=" in display.url
        True
        >>> display.stop()

    """

    def __init__(
        self,
        *,
        host: str = "127.0.0.1",
        port: int = 0,
        limits: Limits | None = None,
        announce: Callable[[str], object] | None = None,
        title: str = "tips_gym",
    ) -> None:
        if not isinstance(host, str) or not host:
            raise ValueError(f"host must be an address such as '127.0.0.1', got {host!r}")
        hello = {"keys": [], "title": title, "help": _HELP}
        self.link = TeacherLink(SCREEN_KEYS, limits, hello=hello)
        self.server = PageServer(self.link, host, port)
        self.host, self.port, self.url = host, self.server.port, self.server.url
        self._announce = announce or _print
        self.title = title
        self._size = (1, 1)
        self._shown: bytes | None = None
        self._repeat = KeyRepeat()
        self._trace: Callable[[dict[str, Any]], None] | None = None
        self._traced: tuple[int, int] | None = None  # the size of the last window entry
        self._online: bool | None = None  # the connection, as last traced
        self._started = self._stopped = False

    def start(self) -> None:
        """Serve the page and announce its URL (once; the first screen does it too)."""
        if self._stopped:
            raise RuntimeError(f"the page at {self.host}:{self.port} was stopped")
        if self._started:
            return
        self.server.start()
        self._started = True
        warn_if_reachable(self.host, self.port)
        self._announce(self.url)

    def stop(self) -> None:
        """Tell the page the session ended and stop serving it (the port is let go)."""
        if not self._stopped:
            self._stopped = True
            self.server.stop()

    def __enter__(self) -> WebDisplay:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def surface(self, size: tuple[int, int]) -> Any:
        """An offscreen surface of ``size`` (no window, no video driver)."""
        import pygame

        pygame.font.init()
        self.start()
        if self.link.hello.get("help") != _HELP:  # after a teaching window: its keys are over
            self.link.greet(keys=[], help=_HELP, title=self.title)
        self._size, self._shown = (int(size[0]), int(size[1])), None
        self._trace_window()
        return pygame.Surface(self._size)

    def present(self, surface: Any) -> None:
        """Send what ``surface`` shows to the page, when it changed since the last."""
        import pygame

        rgb = pygame.image.tobytes(surface, "RGB")
        if rgb != self._shown:
            self._shown = rgb
            self.link.publish(rgb, surface.get_size())

    def events(self, wait: float = 0.0) -> list[Any]:
        """The page's keys and clicks as pygame events (clicks at the surface's pixels).

        A held key's repeats (:meth:`set_repeat`) come as key-downs; the wait ends at
        the next one.
        """
        self.link.state = _WAITING
        self._trace_connection()
        wait = min(wait, self._repeat.wait(time.perf_counter()))
        page = self._repeat.feed(self.link.events(wait), time.perf_counter())
        return pygame_events(page, self._size)

    def set_repeat(self, delay: int = 0, interval: int = 0) -> tuple[int, int]:
        """Repeat a held key's key-down as ``pygame.key.set_repeat`` does (:class:`KeyRepeat`)."""
        return self._repeat.set(delay, interval)

    def record(self, trace: Callable[[dict[str, Any]], None] | None) -> None:
        """Write the page to ``trace`` (``None``: stop), as a teaching window writes its own.

        ``{"event": "window", "ui": "web", "host", "port", "size"}`` when a screen of a
        new size is drawn, and ``{"event": "connection", "connected", "round_trip_ms"}``
        when a screen finds the page connected, lost (or stalled) or back (the first
        screen after this call writes both, the page connected or not).
        """
        self._trace, self._traced, self._online = trace, None, None

    def _trace_window(self) -> None:
        if self._trace is not None and self._traced != self._size:
            self._traced = self._size
            self._trace({"event": "window", "ui": "web", "host": self.host, "port": self.port,
                         "size": list(self._size)})  # fmt: skip

    def _trace_connection(self) -> None:
        online = self.link.connected()
        if online == self._online:
            return
        self._online = online
        if self._trace is not None:
            rtt = self.link.round_trip()
            self._trace({"event": "connection", "connected": online,
                         "round_trip_ms": None if rtt is None else 1000 * rtt})  # fmt: skip

    def window_options(self) -> dict[str, Any]:
        """What a teaching window takes to draw into this page (for ``teaching_window``)."""
        return {"kind": WebTeachingWindow, "server": self.server}


def _print(url: str) -> None:
    print(f"tips-gym: the participant's session is in a browser at {url}", flush=True)
