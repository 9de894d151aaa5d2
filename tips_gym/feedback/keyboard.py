"""Feedback from the keyboard: held arrow keys say which way each coordinate should move.

:class:`KeyboardFeedback` is a :class:`~tips_gym.feedback.FeedbackSource` that knows
nothing of windows: whoever owns the pygame window hands it the key events
(:meth:`KeyboardFeedback.handle`), and the wrapper asks it for ``h`` at every step. A key
held down gives feedback on every step while it is held; a tap shorter than one step still
counts for the next step.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from tips_gym.core.credit import PERSON, ReactionTime
from tips_gym.core.protocol import Control

__all__ = [
    "DEFAULT_KEYS",
    "RESERVED_KEYS",
    "InteractiveSource",
    "KeyBindings",
    "KeyboardFeedback",
    "key_code",
]

#: (minus, plus) key pairs for coordinates 0, 1, 2, ... in order.
DEFAULT_KEYS: tuple[tuple[str, str], ...] = (
    ("left", "right"),
    ("down", "up"),
    ("a", "d"),
    ("s", "w"),
    ("j", "l"),
    ("k", "i"),
    ("f", "h"),
    ("g", "t"),
)

#: Keys the teaching window keeps for itself.
RESERVED_KEYS: Mapping[str, str] = {
    "space": "end the episode",
    "p": "pause / continue",
    "e": "evaluate the policy alone / teach again",
    "escape": "quit and save the run",
    "-": "slow the pace down",
    "=": "speed the pace up",
    "tab": "show / hide the model's readings",
    "backspace": "undo the last seconds of feedback",
}


def key_code(name: str) -> int:
    """The pygame key code of a key name such as ``"left"``, ``"a"`` or ``"keypad 4"``.

    Raises:
        ValueError: For a name pygame does not know.

    """
    import pygame

    try:
        with warnings.catch_warnings():  # names resolve without a window; pygame warns anyway
            warnings.simplefilter("ignore")
            return int(pygame.key.key_code(name))
    except ValueError:
        raise ValueError(
            f"unknown key {name!r}: use pygame's key names, e.g. 'left', 'right', 'up', "
            "'down', 'a', 'keypad 4'"
        ) from None


@dataclass(frozen=True)
class KeyBindings:
    """Which two keys move each feedback coordinate down (-1) and up (+1).

    Args:
        names: The coordinates' names, in order.
        keys: One ``(minus, plus)`` pair of pygame key names per coordinate.

    Example:
        >>> bindings = KeyBindings.default(["x", "z"])
        >>> bindings.keys
        (('left', 'right'), ('down', 'up'))
        >>> KeyBindings.default(["x", "z"], remap="z=s,w").keys
        (('left', 'right'), ('s', 'w'))

    """

    names: tuple[str, ...]
    keys: tuple[tuple[str, str], ...]

    def __post_init__(self) -> None:
        if len(self.keys) != len(self.names):
            raise ValueError(
                f"need one (minus, plus) key pair per coordinate {list(self.names)}, "
                f"got {len(self.keys)}"
            )
        used: dict[str, str] = {}
        for name, pair in zip(self.names, self.keys, strict=True):
            for key in pair:
                if key in RESERVED_KEYS:
                    raise ValueError(
                        f"key {key!r} ({name}) is the window's '{RESERVED_KEYS[key]}'; the "
                        f"reserved keys are {sorted(RESERVED_KEYS)}"
                    )
                if key in used:
                    raise ValueError(f"key {key!r} is bound to both {used[key]} and {name}")
                used[key] = name
                key_code(key)

    @classmethod
    def default(
        cls, names: Sequence[str], remap: str | Mapping[str, Sequence[str]] | None = None
    ) -> KeyBindings:
        """Coordinate 0 on Left/Right, 1 on Down/Up, further ones on :data:`DEFAULT_KEYS`.

        Args:
            names: The coordinates' names.
            remap: Changes, as ``{"name": ("minus", "plus")}`` or the string
                ``"name=minus,plus;name2=minus,plus"``.

        Raises:
            ValueError: Too many coordinates for the defaults, an unknown coordinate or
                key, a key bound twice or a reserved key.

        """
        names = tuple(names)
        if len(names) > len(DEFAULT_KEYS) and not remap:
            raise ValueError(
                f"{len(names)} coordinates but only {len(DEFAULT_KEYS)} default key pairs; "
                "bind the others with remap"
            )
        keys = dict(zip(names, DEFAULT_KEYS, strict=False))
        for name, pair in _parse_remap(remap).items():
            if name not in names:
                raise ValueError(f"cannot bind keys to {name!r}: the coordinates are {list(names)}")
            keys[name] = pair
        missing = [n for n in names if n not in keys]
        if missing:
            raise ValueError(f"no keys bound to {missing}")
        return cls(names, tuple(keys[n] for n in names))

    def legend(self) -> list[tuple[str, str, str]]:
        """``(coordinate, minus key, plus key)`` rows for a key table."""
        return [(n, m, p) for n, (m, p) in zip(self.names, self.keys, strict=True)]


def _hold_code(key: str, bindings: KeyBindings) -> int:
    """The HOLD key's code, refused when the window or a coordinate uses the key."""
    if key in RESERVED_KEYS:
        raise ValueError(
            f"hold_key {key!r} is the window's '{RESERVED_KEYS[key]}'; the reserved keys are "
            f"{sorted(RESERVED_KEYS)}"
        )
    bound = [name for name, pair in zip(bindings.names, bindings.keys, strict=True) if key in pair]
    if bound:
        raise ValueError(f"hold_key {key!r} is already bound to {bound[0]}")
    return key_code(key)


def _parse_remap(remap: str | Mapping[str, Sequence[str]] | None) -> dict[str, tuple[str, str]]:
    if not remap:
        return {}
    if isinstance(remap, str):
        out: dict[str, tuple[str, str]] = {}
        for item in filter(None, (part.strip() for part in remap.split(";"))):
            name, sep, pair = item.partition("=")
            keys = [k.strip() for k in pair.split(",")]
            if not sep or len(keys) != 2 or not all(keys):
                raise ValueError(
                    f"key binding {item!r} must look like 'name=minus_key,plus_key' "
                    "(several separated by ';')"
                )
            out[name.strip()] = (keys[0], keys[1])
        return out
    pairs: dict[str, tuple[str, str]] = {}
    for name, given in remap.items():
        if isinstance(given, str) or len(given) != 2:
            raise ValueError(f"bind {name!r} to a (minus_key, plus_key) pair, got {given!r}")
        pairs[name] = (str(given[0]), str(given[1]))
    return pairs


class InteractiveSource:
    """What a person's input device shares: control requests, presses, reaction time.

    The teaching window calls :meth:`request` (Space ends the episode, Esc quits); the
    wrapper collects the request through :meth:`control` after the step's feedback.

    Args:
        k: The number of feedback coordinates.
        reaction_time: How late the person answers what they saw
            (:class:`~tips_gym.core.credit.ReactionTime`); default
            :data:`~tips_gym.core.credit.PERSON`, 0.4 s on average, 0.2-0.6 s.

    Attributes:
        reaction_time: The person's reaction time, which credit assignment reads.
        step_seconds: The seconds one env step lasts on screen: one over the teaching
            window's pace, set by the window when it opens and whenever the person
            changes the pace (``None`` until a window paces the source).

    """

    def __init__(self, k: int, *, reaction_time: ReactionTime = PERSON) -> None:
        if not isinstance(reaction_time, ReactionTime):
            raise TypeError(
                f"reaction_time must be a tips_gym.core.credit.ReactionTime (e.g. "
                f"ReactionTime(mean=0.4, spread=0.1)), got {reaction_time!r}"
            )
        self.k = k
        self.reaction_time = reaction_time
        self.step_seconds: float | None = None
        self._request = Control.NONE
        self._pressed_at: float | None = None
        self.latencies: list[float] = []

    def request(self, control: Control) -> None:
        """Ask for ``control`` at the next step."""
        self._request = control

    def control(self) -> Control:
        """The pending request, once."""
        control, self._request = self._request, Control.NONE
        return control

    def restart_clock(self) -> None:
        """Count a pending press's latency from now (after a countdown or a pause)."""
        if self._pressed_at is not None:
            self._pressed_at = time.perf_counter()

    def _note_press(self, event: Any) -> None:
        """Start the latency clock at a press, unless a press is already waiting.

        A web page's key event carries ``pressed_at``, when the browser saw it (on
        :func:`time.perf_counter`'s clock), so that the latency includes the network.
        """
        if self._pressed_at is None:
            now = time.perf_counter()
            self._pressed_at = min(getattr(event, "pressed_at", now), now)

    def _note_feedback(self, h: np.ndarray) -> None:
        """Record how long ago the input that produced the first feedback arrived."""
        if self._pressed_at is not None and h.any():
            self.latencies.append(time.perf_counter() - self._pressed_at)
            self._pressed_at = None

    def reset(self, obs: Any, info: dict[str, Any]) -> None:
        """An episode starts; held keys stay held."""

    def close(self) -> None:
        """Nothing to release: the window owns pygame."""


class KeyboardFeedback(InteractiveSource):
    """Binary corrective feedback from held keys, one key pair per coordinate.

    Args:
        names: The feedback coordinates' names (those of the wrapper's FeedbackSpace).
        bindings: A :class:`KeyBindings`, or remappings for :meth:`KeyBindings.default`.
        hold_key: A key that says "keep the state here" (e.g. ``"return"``): while it is
            held (or after a tap, at the next step) and no direction key gives feedback,
            :meth:`control` returns :attr:`~tips_gym.core.protocol.Control.HOLD`, which
            TIPS realises as ``g_des = g(s)``. Default ``None``: no HOLD key.
        reaction_time: The person's reaction time (see :class:`InteractiveSource`).

    Attributes:
        latencies: Seconds from the event that pressed a key (as handed to
            :meth:`handle`) to the step whose feedback it produced.

    Example:
        >>> import pygame
        >>> keyboard = KeyboardFeedback(["pole_tip_velocity"])
        >>> keyboard.handle(pygame.event.Event(pygame.KEYDOWN, key=pygame.K_RIGHT))
        True
        >>> keyboard(None, 0, {}).tolist()
        [1]

    """

    def __init__(
        self,
        names: Sequence[str],
        bindings: KeyBindings | str | Mapping[str, Sequence[str]] | None = None,
        hold_key: str | None = None,
        *,
        reaction_time: ReactionTime = PERSON,
    ) -> None:
        if not isinstance(bindings, KeyBindings):
            bindings = KeyBindings.default(names, bindings)
        if bindings.names != tuple(names):
            raise ValueError(f"bindings are for {bindings.names}, the coordinates are {names}")
        super().__init__(len(bindings.names), reaction_time=reaction_time)
        self.hold_key = hold_key
        self._hold = None if hold_key is None else _hold_code(hold_key, bindings)
        self._holding = False  # the HOLD key is held, or was tapped since the last step
        self._hold_down = False
        self.bindings = bindings
        self._codes = {
            key_code(key): (i, sign)
            for i, pair in enumerate(bindings.keys)
            for key, sign in zip(pair, (-1, 1), strict=True)
        }
        self._held: set[int] = set()
        self._tapped: dict[int, int] = {}  # coordinate -> sign of its latest press

    def handle(self, event: Any) -> bool:
        """Take a pygame event; True when it was one of this source's keys.

        A key-down event may carry ``pressed_at`` (see :meth:`InteractiveSource._note_press`).
        """
        import pygame

        if event.type == pygame.WINDOWFOCUSLOST:
            self._held.clear()
            self._hold_down = False
            return False
        code = getattr(event, "key", None)
        if code is not None and code == self._hold and event.type == pygame.KEYDOWN:
            self._holding = self._hold_down = True
            return True
        if code is not None and code == self._hold and event.type == pygame.KEYUP:
            self._hold_down = False
            return True
        if code not in self._codes or event.type not in (pygame.KEYDOWN, pygame.KEYUP):
            return False
        if event.type == pygame.KEYDOWN:
            self._held.add(code)
            index, sign = self._codes[code]
            self._tapped[index] = sign
            self._note_press(event)
        else:
            self._held.discard(code)
        return True

    def __call__(self, obs: Any, action: Any, info: dict[str, Any]) -> np.ndarray:
        """``h`` from the keys held now, else from the latest tap since the last step.

        Both keys of a coordinate held cancel out.
        """
        h = np.zeros(self.k, dtype=np.int8)
        held = np.zeros(self.k, dtype=bool)
        for code in self._held:
            index, sign = self._codes[code]
            h[index] += sign
            held[index] = True
        for index, sign in self._tapped.items():
            if not held[index]:
                h[index] = sign
        self._tapped.clear()
        if self._holding and not h.any() and self._request is Control.NONE:
            self._request = Control.HOLD
        self._holding = self._hold_down
        self._note_feedback(h)
        return h

    def active(self) -> list[str]:
        """The keys held now, as ``"name+"``/``"name-"``, for a display."""
        out = []
        for code in sorted(self._held):
            index, sign = self._codes[code]
            out.append(f"{self.bindings.names[index]}{'+' if sign > 0 else '-'}")
        return out

    def legend(self) -> list[tuple[str, str, str]]:
        """``(coordinate, minus key, plus key)`` rows."""
        return self.bindings.legend()
