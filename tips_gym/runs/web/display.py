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

from collections.abc import Callable
from typing import Any

from tips_gym.runs.questionnaire import KEYS as QUESTIONNAIRE_KEYS
from tips_gym.runs.web.page import WebTeachingWindow, pygame_events, warn_if_reachable
from tips_gym.runs.web.server import Limits, PageServer, TeacherLink

__all__ = ["SCREEN_KEYS", "WebDisplay"]

#: The keys the page may press before a teaching window adds its own: the screens' keys
#: (a consent's Y and N, Enter, Esc) and the questionnaire's.
SCREEN_KEYS = ("y", "n", *QUESTIONNAIRE_KEYS)
_WAITING = "waiting for your answer"
_HELP = (
    "Keep this page in front and answer with the keys written at the bottom of each "
    "screen; on the questionnaire a click on the scale or a box answers too. While this "
    "page is closed or its connection is lost, the session waits."
)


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
        return pygame.Surface(self._size)

    def present(self, surface: Any) -> None:
        """Send what ``surface`` shows to the page, when it changed since the last."""
        import pygame

        rgb = pygame.image.tobytes(surface, "RGB")
        if rgb != self._shown:
            self._shown = rgb
            self.link.publish(rgb, surface.get_size())

    def events(self, wait: float = 0.0) -> list[Any]:
        """The page's keys and clicks as pygame events (clicks at the surface's pixels)."""
        self.link.state = _WAITING
        return pygame_events(self.link.events(wait), self._size)

    def window_options(self) -> dict[str, Any]:
        """What a teaching window takes to draw into this page (for ``teaching_window``)."""
        return {"kind": WebTeachingWindow, "server": self.server}


def _print(url: str) -> None:
    print(f"tips-gym: the participant's session is in a browser at {url}", flush=True)
