"""The teaching page's server: one teacher's browser, its token, its keys and its frames.

:class:`TeacherLink` is what a teaching session and the server share across threads:
the keys the page sent (validated against the session's key map), the latest frame to
show, whether a teacher is connected and heard from, and the measured round trip.
:func:`make_app` is the Starlette app that serves the page and its WebSocket;
:class:`PageServer` runs it on uvicorn in a background thread.

What a browser can do: fetch the page (with the token), open one WebSocket (with the
token, one at a time) and send small JSON messages (a key name from the session's key
map going down or up, a click at a place in the frame, "focus lost", "frame shown", the
answer to a ping), at a bounded rate. Nothing it sends names a file or reaches code: a
key name outside the key map is dropped. A frame goes to the page once it has shown the
one before, so a slow browser gets the newest frame, never a queue of old ones.
"""

from __future__ import annotations

import asyncio
import contextlib
import io
import json
import math
import queue
import secrets
import socket
import statistics
import threading
import time
from collections import deque
from collections.abc import Collection
from dataclasses import dataclass
from importlib import resources
from typing import Any, NamedTuple, TypeGuard

import uvicorn
from PIL import Image
from starlette.applications import Starlette
from starlette.requests import Request
from starlette.responses import PlainTextResponse, Response
from starlette.routing import Route, WebSocketRoute
from starlette.websockets import WebSocket, WebSocketDisconnect

__all__ = ["BUSY", "REFUSED", "Limits", "PageEvent", "PageServer", "TeacherLink", "make_app"]

#: WebSocket close codes: a wrong or missing token (the handshake is refused, HTTP 403),
#: another teacher connected, and a page breaking the message rules.
REFUSED = 1008
BUSY = 4409
_TOO_BIG = 1009
_TOO_FAST = 4429
_UNREADABLE = 1007
#: Headers of every answer: no caching, no referrer (the URL holds the token), no frames.
_HEADERS = {
    "Cache-Control": "no-store",
    "Referrer-Policy": "no-referrer",
    "X-Frame-Options": "DENY",
    "X-Content-Type-Options": "nosniff",
    "Content-Security-Policy": "default-src 'self'; img-src 'self' blob:; style-src 'self'; "
    "connect-src 'self'; frame-ancestors 'none'",
}


@dataclass(frozen=True)
class Limits:
    """The rules a page keeps to, and how often the server checks on it.

    Args:
        message_bytes: The largest message a page may send.
        messages_per_second: The sustained message rate allowed (a bucket of ``burst``).
        burst: How many messages may come at once.
        ping_seconds: How often the server pings the page.
        stall_seconds: Silence after which a connection counts as stalled (the
            session pauses, and a new connection may take its place).

    """

    message_bytes: int = 1024
    messages_per_second: float = 100.0
    burst: int = 200
    ping_seconds: float = 0.25
    stall_seconds: float = 1.0

    def __post_init__(self) -> None:
        for name in ("message_bytes", "messages_per_second", "burst", "ping_seconds"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and value > 0):
                raise ValueError(f"{name} must be a positive number, got {value!r}")
        if not self.stall_seconds > 2 * self.ping_seconds:
            raise ValueError(
                f"stall_seconds ({self.stall_seconds}) must exceed two pings "
                f"({2 * self.ping_seconds} s)"
            )


class PageEvent(NamedTuple):
    """What a page sent: a key going ``down`` or up (pressed at ``at``), ``blur``, or a click.

    A ``click`` is at ``(x, y)``, fractions of the frame's width and height from its top
    left.
    """

    kind: str
    key: str = ""
    down: bool = False
    at: float = 0.0
    x: float = 0.0
    y: float = 0.0


class TeacherLink:
    """The state a teaching session and its page server share (thread-safe).

    Args:
        keys: The key names (pygame's) the page may press; others are dropped.
        limits: The page's :class:`Limits`.
        hello: What the page is told when it connects (JSON-able: the key map).

    Attributes:
        token: The session's secret; the page and its WebSocket need it.
        rtts: Recent round trips, seconds.

    """

    def __init__(
        self, keys: Collection[str], limits: Limits | None = None, hello: Any = None
    ) -> None:
        self.token = secrets.token_urlsafe(24)
        self.keys = frozenset(keys)
        self.limits = limits or Limits()
        self.hello = {"type": "hello", **(hello or {})}
        self.greeted = 0  # the hello's version: a new one goes to the page at once
        self.rtts: deque[float] = deque(maxlen=40)
        self.state = ""
        self.ended = False
        self._inbox: queue.SimpleQueue[PageEvent] = queue.SimpleQueue()
        self._lock = threading.Lock()
        self._live: WebSocket | None = None
        self._heard = -math.inf
        self._offsets: deque[tuple[float, float]] = deque(maxlen=40)  # (rtt, offset)
        self._frame: tuple[int, bytes, tuple[int, int]] | None = None
        self._sending = False
        self._wake: asyncio.Event | None = None  # the live connection's sender waits on it
        self._loop: asyncio.AbstractEventLoop | None = None

    # ------------------------------------------------------------------ session side
    def token_ok(self, given: str | None) -> bool:
        """Whether ``given`` is the session's token (compared in constant time)."""
        return isinstance(given, str) and secrets.compare_digest(given, self.token)

    def connected(self) -> bool:
        """Whether a teacher is connected and was heard from within ``stall_seconds``."""
        with self._lock:
            live = self._live is not None
        return live and time.perf_counter() - self._heard < self.limits.stall_seconds

    def allow(self, keys: Collection[str]) -> None:
        """Let the page press ``keys`` too (a session's next teaching window has its own)."""
        self.keys = self.keys | frozenset(keys)

    def greet(self, **fields: Any) -> None:
        """Change what the page is told (its key map, its title) and tell it now."""
        self.hello = {**self.hello, **fields}
        self.greeted += 1
        self._poke()

    def events(self, wait: float = 0.0) -> list[PageEvent]:
        """The page's events since the last call, waiting up to ``wait`` seconds for one."""
        out = []
        if wait > 0:
            try:
                out.append(self._inbox.get(timeout=wait))
            except queue.Empty:
                return out
        while True:
            try:
                out.append(self._inbox.get_nowait())
            except queue.Empty:
                return out

    def wants_frame(self) -> bool:
        """Whether a frame would be sent now: a teacher is connected and showed the last."""
        return self._live is not None and not self._sending

    def publish(self, rgb: bytes, size: tuple[int, int]) -> None:
        """Show ``rgb`` (``width * height * 3`` bytes) next; older unsent frames are dropped."""
        with self._lock:
            number = self._frame[0] + 1 if self._frame else 0
            self._frame = (number, rgb, size)
            self._sending = True
        self._poke()

    def round_trip(self) -> float | None:
        """The median recent round trip in seconds (``None`` before the first)."""
        return statistics.median(self.rtts) if self.rtts else None

    def end(self) -> None:
        """Tell the page that the session is over."""
        self.ended = True
        self._poke()

    def _poke(self) -> None:
        loop, wake = self._loop, self._wake
        if loop is not None and wake is not None:
            with contextlib.suppress(RuntimeError):  # the loop has stopped
                loop.call_soon_threadsafe(wake.set)

    # ------------------------------------------------------------------ server side
    def attach(self, websocket: WebSocket, wake: asyncio.Event) -> tuple[bool, WebSocket | None]:
        """Take ``websocket`` as the teacher's: (taken, a stalled one it replaces).

        ``wake`` is set whenever there is something to send (a frame, the end).
        """
        with self._lock:
            old = self._live
            if old is not None and time.perf_counter() - self._heard < self.limits.stall_seconds:
                return False, None
            self._live = websocket
            self._heard = time.perf_counter()
            self._loop = asyncio.get_running_loop()
            self._wake = wake
            self._sending = False
        wake.set()  # the latest frame, at once
        return True, old

    def detach(self, websocket: WebSocket) -> None:
        """``websocket`` closed; the session pauses unless another took its place."""
        with self._lock:
            if self._live is websocket:
                self._live = None
                self._inbox.put(PageEvent("blur"))  # its held keys are released

    def take(self, text: str, websocket: WebSocket) -> bool:
        """Read one message of the page; False when it is not JSON of a known shape."""
        try:
            message = json.loads(text)
        except ValueError:
            return False
        if not isinstance(message, dict):
            return False
        now = time.perf_counter()
        with self._lock:
            if self._live is not websocket:
                return True  # a replaced connection's last words
            self._heard = now
        kind = message.get("type")
        if kind == "pong":
            return self._pong(message, now)
        if kind == "blur":
            self._inbox.put(PageEvent("blur"))
            return True
        if kind == "shown":
            self.sent()
            return True
        if kind == "key":
            return self._key(message, now)
        if kind == "click":
            return self._click(message)
        return False

    def _pong(self, message: dict[str, Any], now: float) -> bool:
        sent, browser = message.get("s"), message.get("b")
        if not (_finite(sent) and _finite(browser)) or not 0 <= now - sent < 60:
            return False
        rtt = now - sent
        self.rtts.append(rtt)
        self._offsets.append((rtt, (sent + now) / 2 - browser / 1000))
        return True

    def _key(self, message: dict[str, Any], now: float) -> bool:
        key, down, pressed = message.get("key"), message.get("down"), message.get("t")
        if not (isinstance(key, str) and isinstance(down, bool) and _finite(pressed)):
            return False
        if key in self.keys:
            self._inbox.put(PageEvent("key", key, down, self._local(pressed, now)))
        return True

    def _click(self, message: dict[str, Any]) -> bool:
        x, y = message.get("x"), message.get("y")
        if not (_finite(x) and _finite(y) and 0 <= x <= 1 and 0 <= y <= 1):
            return False
        self._inbox.put(PageEvent("click", x=float(x), y=float(y)))
        return True

    def _local(self, browser_ms: float, now: float) -> float:
        """A browser time (ms since the epoch) on this process's ``perf_counter`` clock.

        The offset comes from the ping with the shortest round trip; without one, or
        for a time in the future or more than a few seconds old, the message's arrival.
        """
        if not self._offsets:
            return now
        offset = min(self._offsets)[1]
        at = browser_ms / 1000 + offset
        return at if now - 5.0 < at <= now else now

    def frame(self) -> tuple[int, bytes, tuple[int, int]] | None:
        """The latest frame: its number, RGB bytes and size."""
        with self._lock:
            return self._frame

    def sent(self) -> None:
        """The page showed the latest frame; the next may come."""
        self._sending = False


def _finite(value: Any) -> TypeGuard[float]:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def _jpeg(rgb: bytes, size: tuple[int, int]) -> bytes:
    out = io.BytesIO()
    Image.frombytes("RGB", size, rgb).save(out, "JPEG", quality=85)
    return out.getvalue()


def _static(name: str) -> bytes:
    return resources.files(__package__).joinpath("static", name).read_bytes()


def make_app(link: TeacherLink) -> Starlette:
    """The Starlette app: the page at ``/?token=...``, its script and style, its WebSocket."""
    page, script, style = _static("teach.html"), _static("teach.js"), _static("teach.css")

    async def serve_page(request: Request) -> Response:
        if not link.token_ok(request.query_params.get("token")):
            return PlainTextResponse(
                "This teaching session needs its token: open the whole URL tips-gym printed.",
                status_code=403,
                headers=_HEADERS,
            )
        return Response(page, media_type="text/html", headers=_HEADERS)

    async def serve_script(request: Request) -> Response:
        return Response(script, media_type="text/javascript", headers=_HEADERS)

    async def serve_style(request: Request) -> Response:
        return Response(style, media_type="text/css", headers=_HEADERS)

    async def serve_socket(websocket: WebSocket) -> None:
        await _Teacher(link, websocket).run()

    return Starlette(
        routes=[
            Route("/", serve_page),
            Route("/teach.js", serve_script),
            Route("/teach.css", serve_style),
            WebSocketRoute("/socket", serve_socket),
        ]
    )


class _Teacher:
    """One page's WebSocket: refused, or taken as the teacher's until it closes."""

    def __init__(self, link: TeacherLink, websocket: WebSocket) -> None:
        self.link = link
        self.websocket = websocket
        self._tokens = float(link.limits.burst)
        self._filled = time.perf_counter()
        self._wake = asyncio.Event()
        self._out = asyncio.Lock()  # one message at a time on the socket
        self._greeted = 0  # the version of the hello the page has

    async def run(self) -> None:
        link, websocket = self.link, self.websocket
        if not link.token_ok(websocket.query_params.get("token")):
            await websocket.close(code=REFUSED)  # before accepting: HTTP 403
            return
        await websocket.accept()
        taken, stalled = link.attach(websocket, self._wake)
        if not taken:
            await websocket.close(BUSY, "another teacher is connected to this session")
            return
        if stalled is not None:
            with contextlib.suppress(Exception):
                await stalled.close(1001, "replaced by a new connection")
        tasks: list[asyncio.Task[None]] = []
        try:
            self._greeted = link.greeted
            await websocket.send_json(link.hello)
            tasks = [asyncio.create_task(self._send()), asyncio.create_task(self._ping())]
            await self._receive()
        except WebSocketDisconnect:
            pass
        finally:
            for task in tasks:
                task.cancel()
            link.detach(websocket)

    async def _receive(self) -> None:
        limits = self.limits
        while True:
            message = await self.websocket.receive()
            if message["type"] == "websocket.disconnect":
                return
            text = message.get("text")
            if text is None or len(text) > limits.message_bytes:
                await self.websocket.close(_TOO_BIG, "messages are short JSON texts")
                return
            if not self._allowed():
                await self.websocket.close(_TOO_FAST, "too many messages")
                return
            if not self.link.take(text, self.websocket):
                await self.websocket.close(_UNREADABLE, "unknown message")
                return

    @property
    def limits(self) -> Limits:
        return self.link.limits

    def _allowed(self) -> bool:
        """A token bucket: ``burst`` messages at once, ``messages_per_second`` after."""
        now = time.perf_counter()
        rate = self.limits.messages_per_second
        self._tokens = min(self.limits.burst, self._tokens + (now - self._filled) * rate)
        self._filled = now
        if self._tokens < 1:
            return False
        self._tokens -= 1
        return True

    async def _send(self) -> None:
        link, last = self.link, -1
        while True:
            await self._wake.wait()
            self._wake.clear()
            if link.greeted != self._greeted:
                self._greeted = link.greeted
                async with self._out:
                    await self.websocket.send_json(link.hello)
            frame = link.frame()
            if frame is not None and frame[0] != last:
                last = frame[0]
                data = await asyncio.to_thread(_jpeg, frame[1], frame[2])
                async with self._out:
                    await self.websocket.send_bytes(data)
                # The next frame goes once the page says it showed this one ("shown"):
                # a slow browser gets fewer frames, never a queue of old ones.
            if link.ended:
                async with self._out:
                    await self.websocket.send_json({"type": "end"})
                return

    async def _ping(self) -> None:
        link = self.link
        while not link.ended:
            rtt = link.round_trip()
            async with self._out:
                await self.websocket.send_json({
                    "type": "ping",
                    "s": time.perf_counter(),
                    "rtt_ms": None if rtt is None else round(1000 * rtt, 1),
                    "state": link.state,
                })  # fmt: skip
            await asyncio.sleep(link.limits.ping_seconds)


class PageServer:
    """The app on uvicorn, in a background thread, on a socket bound before it starts.

    Args:
        link: The session's :class:`TeacherLink`.
        host: The address to listen on (``127.0.0.1``: this machine only).
        port: The port (0: a free one, see :attr:`port`).

    Raises:
        OSError: When the address cannot be bound (a port in use), naming it.

    """

    def __init__(self, link: TeacherLink, host: str = "127.0.0.1", port: int = 0) -> None:
        if not (isinstance(port, int) and 0 <= port <= 65535):
            raise ValueError(f"port must be an int in 0..65535 (0: a free one), got {port!r}")
        self.link = link
        self.host = host
        family = socket.AF_INET6 if ":" in host else socket.AF_INET
        self._socket = socket.socket(family, socket.SOCK_STREAM)
        self._socket.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            self._socket.bind((host, port))
        except OSError as exc:
            self._socket.close()
            raise OSError(f"cannot listen on {host}:{port} for the teaching page: {exc}") from exc
        self.port = int(self._socket.getsockname()[1])
        config = uvicorn.Config(
            make_app(link),
            log_level="warning",
            lifespan="off",
            ws_max_size=link.limits.message_bytes,
            ws_ping_interval=None,  # the link pings, and measures the round trip
        )
        self._server = uvicorn.Server(config)
        self._thread = threading.Thread(
            target=self._server.run, kwargs={"sockets": [self._socket]}, daemon=True,
            name="tips-gym teaching page",
        )  # fmt: skip

    @property
    def url(self) -> str:
        """The page's address with the token: whoever holds it may teach."""
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}/?token={self.link.token}"

    def start(self, timeout: float = 10.0) -> None:
        """Start serving; returns once the server listens."""
        self._thread.start()
        end = time.monotonic() + timeout
        while not self._server.started:
            if not self._thread.is_alive() or time.monotonic() > end:
                raise RuntimeError(f"the teaching page's server did not start on {self.url}")
            time.sleep(0.01)

    def stop(self, timeout: float = 5.0) -> None:
        """Tell the page the session ended, then stop the server."""
        self.link.end()
        time.sleep(min(0.2, timeout))  # the page's last message goes out
        self._server.should_exit = True
        if self._thread.is_alive():
            self._thread.join(timeout)
        self._socket.close()
