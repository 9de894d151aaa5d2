"""A scripted person who sees only the screen: CartPole's pole read from the window's pixels.

:class:`PixelPerson` grabs the teaching window from the X server (a screenshot, never
the env's state), finds the cart's axle and the pole by their colours, estimates the
cart's position and the pole's angle and their rates from successive frames, looks
ahead by its own lag (as a person who knows it does), judges which way the pole tip
should go (the sign of CartPole's LQR push, the expert's rule written for a person: a
pole falling right wants its tip slowed, "pole tip left") and presses or releases the
arrow keys through xdotool a fixed reaction time after the frame it judged.
"""

from __future__ import annotations

import ctypes
import math
import subprocess
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from tips_gym.tasks.experts import CartPoleExpert

#: The pole's and the axle's colours in CartPole's frame, packed as 0xRRGGBB.
POLE = 0xCA9865
AXLE = 0x8184CB
#: CartPole's drawing: 600 pixels for 4.8 m, so 125 pixels a metre; 0.02 s a step.
PIXELS_PER_METRE = 125.0
TAU = 0.02


class _XImage(ctypes.Structure):
    _fields_ = [
        ("width", ctypes.c_int), ("height", ctypes.c_int), ("xoffset", ctypes.c_int),
        ("format", ctypes.c_int), ("data", ctypes.c_void_p), ("byte_order", ctypes.c_int),
        ("bitmap_unit", ctypes.c_int), ("bitmap_bit_order", ctypes.c_int),
        ("bitmap_pad", ctypes.c_int), ("depth", ctypes.c_int),
        ("bytes_per_line", ctypes.c_int), ("bits_per_pixel", ctypes.c_int),
    ]  # fmt: skip  # the leading fields of Xlib's XImage


_ERROR_HANDLER = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p)


class Screen:
    """Screenshots of one X window through Xlib's XGetImage (a window's pixels only)."""

    def __init__(self, display: str, window: int) -> None:
        self._x = ctypes.cdll.LoadLibrary("libX11.so.6")
        self._x.XOpenDisplay.restype = ctypes.c_void_p
        self._x.XOpenDisplay.argtypes = [ctypes.c_char_p]
        self._x.XGetImage.restype = ctypes.POINTER(_XImage)
        self._x.XGetImage.argtypes = [
            ctypes.c_void_p, ctypes.c_ulong, ctypes.c_int, ctypes.c_int, ctypes.c_uint,
            ctypes.c_uint, ctypes.c_ulong, ctypes.c_int,
        ]  # fmt: skip
        self._x.XFree.argtypes = [ctypes.c_void_p]
        self._x.XCloseDisplay.argtypes = [ctypes.c_void_p]
        # Xlib's default handler exits the process on an error, such as a grab of the
        # window just after it closed; this one lets XGetImage answer NULL instead.
        self._handler = _ERROR_HANDLER(lambda display, event: 0)
        self._x.XSetErrorHandler(self._handler)
        self._display = self._x.XOpenDisplay(display.encode())
        if not self._display:
            raise RuntimeError(f"cannot open X display {display}")
        self.window = window

    def grab(self, width: int, height: int) -> np.ndarray | None:
        """The window's top-left ``width x height`` pixels as 0xRRGGBB integers.

        ``None`` when the window is gone.
        """
        image = self._x.XGetImage(self._display, self.window, 0, 0, width, height, 0xFFFFFFFF, 2)
        if not image:
            return None
        try:
            info = image.contents
            if info.bits_per_pixel != 32:
                raise RuntimeError(f"need a 24-bit X screen, got {info.bits_per_pixel} bits")
            size = info.bytes_per_line * info.height
            raw = np.ctypeslib.as_array(ctypes.cast(info.data, ctypes.POINTER(ctypes.c_uint32)),
                                        shape=(size // 4,))  # fmt: skip
            rows = raw.reshape(info.height, info.bytes_per_line // 4)[:, : info.width]
            return rows & 0xFFFFFF
        finally:
            self._x.XFree(image.contents.data)
            self._x.XFree(image)

    def close(self) -> None:
        self._x.XCloseDisplay(self._display)


@dataclass
class Reading:
    """What one screenshot shows: when it was taken, the cart's x (m), the pole's angle."""

    t: float
    x: float
    theta: float


@dataclass
class PixelPerson:
    """Watches the window on ``display`` and presses Left/Right ``reaction`` s later.

    Args:
        display: The X display (``:N``).
        window: The window's X id.
        fps: The pace the window shows steps at (the person sees it on the HUD).
        reaction: Seconds from the frame judged to the key event sent.
        dead_zone: No key while the LQR push is weaker than this (a person who lets
            the pole be when it is nearly still).
        episode_seconds: Press Space once an episode has run this long (``None``:
            never), as a person who has seen the pole stay up long enough.

    """

    display: str
    window: int
    fps: float
    reaction: float = 0.3
    dead_zone: float = 0.5
    episode_seconds: float | None = None
    judged: int = 0
    _episode_start: float = math.inf
    sent: list[tuple[float, float, str, bool]] = field(default_factory=list)
    _box: tuple[int, int, int, int] | None = None
    _last: Reading | None = None
    _last_pixels: bytes = b""
    _pending: deque[tuple[float, float, str | None]] = field(default_factory=deque)
    _held: str | None = None
    _lock: threading.Condition = field(default_factory=threading.Condition)
    _open: bool = True

    def __post_init__(self) -> None:
        expert = CartPoleExpert()
        self._gain = np.asarray(expert.gain, dtype=float).ravel()
        geometry = self._xdotool("getwindowgeometry", "--shell", str(self.window)).stdout
        values = dict(line.split("=", 1) for line in geometry.split() if "=" in line)
        self._window_box = (
            int(values["X"]), int(values["Y"]),
            int(values["X"]) + int(values["WIDTH"]), int(values["Y"]) + int(values["HEIGHT"]),
        )  # fmt: skip
        self._screen = Screen(self.display, self.window)
        self._sender = threading.Thread(target=self._send, daemon=True)
        self._sender.start()

    def look(self) -> None:
        """One screenshot: judge it when it shows a new frame; send the keys now due."""
        now = time.monotonic()
        box = self._window_box
        image = self._screen.grab(box[2] - box[0] - 340, box[3] - box[1])  # not the HUD
        if image is None:
            return
        reading = self._read(image, now)
        if reading is not None:
            self._judge(reading)

    def release(self) -> None:
        """Stop pressing; let go of the key held (the session ends)."""
        with self._lock:
            self._open = False
            self._pending.clear()
            self._lock.notify()
        self._sender.join(timeout=10)
        self._screen.close()
        if self._held is not None:
            self._key(self._held, False, time.monotonic())

    def _read(self, image: np.ndarray, now: float) -> Reading | None:
        frame = image
        pixels = frame.tobytes()
        if pixels == self._last_pixels:
            return None  # the same frame as last time
        self._last_pixels = pixels
        axle = np.argwhere(frame == AXLE)
        pole = np.argwhere(frame == POLE)
        if len(axle) < 5 or len(pole) < 20:
            return None  # no pole on screen: a countdown, model learning, the HUD alone
        scale = self._scale(frame)
        pivot = axle.mean(axis=0)  # (row, column)
        up = pivot[0] - pole[:, 0].astype(float)
        side = pole[:, 1].astype(float) - pivot[1]
        far = up > 0.5 * up.max()  # the pole's upper half: clear of the cart and the axle
        theta = math.atan2(float(side[far].mean()), float(up[far].mean()))
        x = (pivot[1] / scale - 300.0) / PIXELS_PER_METRE
        return Reading(now, x, theta)

    def _scale(self, frame: np.ndarray) -> float:
        """Window pixels per frame pixel: the white frame's width over CartPole's 600."""
        white = frame == 0xFFFFFF
        columns = np.flatnonzero(white.any(axis=0))
        return (columns[-1] - columns[0] + 1) / 600.0 if len(columns) else 1.0

    def _judge(self, reading: Reading) -> None:
        last, self._last = self._last, reading
        jumped = last is not None and (
            abs(reading.theta - last.theta) > 0.15 or abs(reading.x - last.x) > 0.2
        )
        if last is None or jumped or reading.t - last.t > 1.0:
            self._decide(reading.t, None)  # a new episode: let go, and judge it afresh
            self._episode_start = reading.t
            return  # rates need two frames of the same run of steps
        limit = self.episode_seconds
        if limit is not None and reading.t - self._episode_start > limit:
            self._decide(reading.t, "space")  # long enough: end the episode
            self._episode_start = reading.t + 2.0  # about when the next one starts
            return
        steps = max(1, round((reading.t - last.t) * self.fps))
        seconds = TAU * steps  # of the cart's own time
        x_rate, theta_rate = (reading.x - last.x) / seconds, (reading.theta - last.theta) / seconds
        # Where the cart and the pole will be when the key lands: a person who knows
        # their own lag looks ahead by it (the reaction and the frame still to come).
        ahead = TAU * (self.reaction + 1.0 / self.fps) * self.fps
        state = np.array(
            [reading.x + ahead * x_rate, x_rate, reading.theta + ahead * theta_rate, theta_rate]
        )
        push = -float(self._gain @ state)  # > 0: the expert pushes right
        self.judged += 1
        key = None if abs(push) < self.dead_zone else ("Left" if push > 0 else "Right")
        self._decide(reading.t, key)

    def _decide(self, seen: float, key: str | None) -> None:
        """Hold ``key`` (``None``: none) from ``reaction`` seconds after ``seen``."""
        with self._lock:
            self._pending.append((seen + self.reaction, seen, key))
            self._lock.notify()

    def _send(self) -> None:
        """The sender thread: each decision's key events at its due time."""
        while True:
            with self._lock:
                while self._open and not self._pending:
                    self._lock.wait()
                if not self._open:
                    return
                due, seen, key = self._pending.popleft()
            time.sleep(max(0.0, due - time.monotonic()))
            if key == "space":
                self.sent.append((seen, time.monotonic(), key, True))
                self._xdotool("key", key)
                continue
            if key == self._held:
                continue
            if self._held is not None:
                self._key(self._held, False, seen)
            if key is not None:
                self._key(key, True, seen)

    def _key(self, key: str, down: bool, seen: float) -> None:
        self.sent.append((seen, time.monotonic(), key, down))
        self._xdotool("keydown" if down else "keyup", key)
        self._held = key if down else None

    def _xdotool(self, *args: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            ["xdotool", *args],
            check=True,
            capture_output=True,
            text=True,
            env={"DISPLAY": self.display, "PATH": "/usr/bin:/bin"},
            timeout=30,
        )


@dataclass
class Lesson:
    """What a scripted person's session measured."""

    output: str
    returncode: int
    seconds: float
    frames_judged: int
    keys: list[tuple[float, float, str, bool]]

    @property
    def reaction_ms(self) -> list[float]:
        """Milliseconds from each judged frame's screenshot to its key event's send."""
        return [1000 * (sent - seen) for seen, sent, _, _ in self.keys]


def teach(
    run: Path,
    display: str,
    episodes: int,
    *extra: str,
    episode_seconds: float | None = None,
    timeout: float = 420,
) -> Lesson:
    """``tips-gym teach CartPole-v1 --feedback keyboard`` taught by a :class:`PixelPerson`."""
    import x11

    start = time.monotonic()
    session = x11.start(run, display, "CartPole-v1", "--episodes", str(episodes), *extra)
    window = int(session.wait_for("window")["id"])
    pace = session.wait_for("pace")["fps"]
    person = PixelPerson(display, window, fps=float(pace), episode_seconds=episode_seconds)
    try:
        while session.process.poll() is None and time.monotonic() - start < timeout:
            person.look()
            time.sleep(0.005)
    finally:
        if session.process.poll() is None:
            person.release()
            session.process.kill()
    output, _ = session.process.communicate(timeout=60)
    return Lesson(
        output, session.process.returncode, time.monotonic() - start, person.judged, person.sent
    )
