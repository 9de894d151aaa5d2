"""Reaction time and credit assignment: feedback given late, credited to what it answered.

A person answers what they saw some 200-600 ms earlier (at 50 Hz, 10-30 steps). Read
as feedback on the current step, such an answer labels a state that the person never
judged. The corrective-feedback methods that this package implements deal with it by
*credit assignment*: a signal that arrives at step ``t`` is credited to the recent
states ``s_{t-k}`` that the person may have been reacting to, weighted by the
probability of a reaction time of ``k`` steps (TAMER, Knox and Stone 2009; COACH,
Celemin and Ruiz-del-Solar 2019, whose credit assigner D-COACH keeps).

:class:`ReactionTime` is that distribution, in seconds; a feedback source declares its
own (``source.reaction_time``), and the seconds a step lasts as the person sees it
(``source.step_seconds``: the env's control period, or the teaching window's pace).
:class:`CreditAssigner` turns the signals of an episode into one credited ``h`` per
past state: the sign of the reaction-time-weighted sum of the signals that arrived
while the state was within reach, decided once no later signal can reach it.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from statistics import NormalDist
from typing import Any, Generic, TypeVar

import numpy as np

__all__ = [
    "NO_DELAY",
    "PERSON",
    "CreditAssigner",
    "ReactionTime",
    "control_period",
    "declared",
    "step_seconds",
]

Record = TypeVar("Record")

#: The spreads a reaction time's distribution reaches on either side of its mean.
SPREADS = 2.0


def _seconds(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise TypeError(f"{name} must be a number of seconds >= 0, got {value!r}")
    if not (math.isfinite(value) and value >= 0):
        raise ValueError(f"{name} must be a finite number of seconds >= 0, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class ReactionTime:
    """How long after a state a person answers it: a distribution in seconds.

    A normal distribution of mean ``mean`` and standard deviation ``spread``, cut to
    ``mean ± 2 spread`` (and to no less than 0): the reaction time of one answer is
    drawn from it, and a signal's credit is spread over the steps it covers.

    Args:
        mean: The mean reaction time, in seconds.
        spread: Its standard deviation, in seconds (0: always ``mean``).

    Example:
        >>> person = ReactionTime(mean=0.4, spread=0.1)
        >>> person.low, person.high
        (0.2, 0.6)
        >>> lags, weights = person.weights(step_seconds=0.1)
        >>> lags.tolist(), weights.round(3).tolist()
        ([2, 3, 4, 5, 6], [0.046, 0.253, 0.401, 0.253, 0.046])

    """

    mean: float = 0.0
    spread: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "mean", _seconds("mean", self.mean))
        object.__setattr__(self, "spread", _seconds("spread", self.spread))

    @property
    def none(self) -> bool:
        """Whether answers come at once (mean and spread 0): nothing to credit."""
        return self.mean == 0.0 and self.spread == 0.0

    @property
    def low(self) -> float:
        """The shortest reaction time, in seconds."""
        return round(max(0.0, self.mean - SPREADS * self.spread), 12)

    @property
    def high(self) -> float:
        """The longest reaction time, in seconds."""
        return round(self.mean + SPREADS * self.spread, 12)

    def draw(self, rng: np.random.Generator) -> float:
        """One reaction time in seconds (one uniform number from ``rng``, inverted)."""
        if self.spread == 0.0:
            return self.mean
        dist = NormalDist(self.mean, self.spread)
        lo, hi = dist.cdf(self.low), dist.cdf(self.high)
        return min(max(dist.inv_cdf(lo + float(rng.random()) * (hi - lo)), self.low), self.high)

    def steps(self, seconds: float, step_seconds: float) -> int:
        """A reaction time of ``seconds`` in whole steps of ``step_seconds``."""
        return math.floor(seconds / step_seconds + 0.5)

    def weights(self, step_seconds: float) -> tuple[np.ndarray, np.ndarray]:
        """The lags in steps a signal may answer, and the probability of each (sum 1).

        Lag ``k`` gets the probability of a reaction time that rounds to ``k`` steps.

        Raises:
            ValueError: ``step_seconds`` is not a positive number.

        """
        if not (isinstance(step_seconds, int | float) and step_seconds > 0):
            raise ValueError(f"step_seconds must be a number > 0, got {step_seconds!r}")
        first, last = self.steps(self.low, step_seconds), self.steps(self.high, step_seconds)
        lags = np.arange(first, last + 1)
        if self.spread == 0.0:
            return lags, np.ones(1)
        dist = NormalDist(self.mean, self.spread)
        edges = np.clip((np.append(lags, last + 1) - 0.5) * step_seconds, self.low, self.high)
        mass = np.diff([dist.cdf(float(edge)) for edge in edges])
        keep = mass > 0
        return lags[keep], mass[keep] / mass[keep].sum()

    def to_dict(self) -> dict[str, float]:
        """``{"mean", "spread"}`` in seconds (feedback logs and run folders keep it)."""
        return {"mean": self.mean, "spread": self.spread}

    @classmethod
    def from_dict(cls, value: Any) -> ReactionTime:
        """The reaction time :meth:`to_dict` wrote (``None``: :data:`NO_DELAY`).

        Raises:
            ValueError: Not a mapping with ``mean`` and ``spread``.

        """
        if value is None:
            return NO_DELAY
        if not isinstance(value, dict) or set(value) != {"mean", "spread"}:
            raise ValueError(
                f"a reaction time is {{'mean': seconds, 'spread': seconds}}, got {value!r}"
            )
        return cls(**value)


NO_DELAY = ReactionTime()
"""Answers at once: what the simulated teachers without a reaction time give."""

PERSON = ReactionTime(mean=0.4, spread=0.1)
"""A person at a keyboard or gamepad: 0.4 s on average, from 0.2 to 0.6 s.

Simple reaction times to a visual change are some 0.2-0.3 s, and choosing a key and
judging a moving state add to them; TAMER and COACH credit human signals over windows
of this order.
"""


def declared(source: Any) -> ReactionTime:
    """The reaction time a feedback source declares (``reaction_time``), else none.

    Raises:
        TypeError: The source's ``reaction_time`` is not a :class:`ReactionTime`.

    """
    value = getattr(source, "reaction_time", None)
    if value is None:
        return NO_DELAY
    if not isinstance(value, ReactionTime):
        raise TypeError(
            f"a feedback source's reaction_time must be a tips_gym.core.credit.ReactionTime "
            f"or None, got {value!r}"
        )
    return value


def step_seconds(source: Any, env: Any) -> float:
    """The seconds a step lasts for the person: ``source.step_seconds``, else the env's.

    The env's control period is its ``dt`` (MuJoCo tasks), its ``tau`` (CartPole) or one
    over its ``metadata["render_fps"]``.

    Raises:
        ValueError: Neither the source nor the env says how long a step lasts.

    """
    value = getattr(source, "step_seconds", None)
    if value is None:
        value = control_period(env)
    if value is None:
        raise ValueError(
            "credit assignment needs the seconds a step lasts: give the feedback source a "
            "step_seconds attribute, or use an env with dt, tau or metadata['render_fps']"
        )
    return float(value)


def control_period(env: Any) -> float | None:
    """The env's seconds per step (``dt``, ``tau`` or ``1 / render_fps``), if it says."""
    unwrapped = getattr(env, "unwrapped", env)
    for name in ("dt", "tau", "control_timestep"):
        value = getattr(unwrapped, name, None)
        if isinstance(value, int | float) and value > 0:
            return float(value)
    fps = (getattr(env, "metadata", None) or {}).get("render_fps")
    return 1.0 / float(fps) if isinstance(fps, int | float) and fps > 0 else None


class CreditAssigner(Generic[Record]):
    """Credits the signals of one episode to the past steps they answer.

    Every step is :meth:`push`-ed with what the method needs to label it later (its
    record) and the signal that arrived at it. A signal ``h`` arriving at step ``t``
    adds ``w_k * h`` to the vote of step ``t - k`` for every lag ``k`` of the reaction
    time; a step is decided once the longest lag has passed (or the episode ended,
    :meth:`flush`): its credited feedback is the sign of its vote, and it is returned
    only when some coordinate is non-zero.

    Args:
        reaction: The source's reaction time.
        seconds: The seconds a step lasts, for the first signal (see :meth:`push`).
        k: The number of feedback coordinates.

    Example:
        >>> credit = CreditAssigner(ReactionTime(mean=0.2), seconds=0.1, k=1)
        >>> [credit.push(t, np.array([1 if t == 5 else 0])) for t in range(6)][-1]
        [(3, array([1], dtype=int8))]

    """

    def __init__(self, reaction: ReactionTime, seconds: float, k: int) -> None:
        self.reaction = reaction
        self._k = k
        self._seconds = -1.0
        self._pending: deque[tuple[Record, np.ndarray]] = deque()
        self._set_pace(seconds)

    @property
    def lags(self) -> np.ndarray:
        """The lags in steps a signal is credited to, at the present pace."""
        return self._lags.copy()

    def _set_pace(self, seconds: float) -> None:
        if seconds != self._seconds:
            self._seconds = seconds
            self._lags, self._weights = self.reaction.weights(seconds)
            self._reach = int(self._lags[-1])

    def push(
        self, record: Record, h: np.ndarray | None, seconds: float | None = None
    ) -> list[tuple[Record, np.ndarray]]:
        """Add a step and the signal that arrived at it; return the steps decided now.

        ``seconds``: the step's length as the person sees it now (the window's pace may
        change during an episode); the lags of this step's signal follow it.
        """
        if seconds is not None:
            self._set_pace(seconds)
        self._pending.append((record, np.zeros(self._k)))
        self._credit(h, newest=len(self._pending) - 1)
        decided = []
        while len(self._pending) > self._reach:
            decided += self._decide(self._pending.popleft())
        return decided

    def late(self, signals: list[np.ndarray]) -> None:
        """Credit signals that arrived after the episode's last step, one a step."""
        newest = len(self._pending) - 1
        for offset, h in enumerate(signals, start=1):
            self._credit(np.asarray(h), newest + offset)

    def flush(self) -> list[tuple[Record, np.ndarray]]:
        """The episode ended: decide every step still waiting, oldest first."""
        decided = []
        while self._pending:
            decided += self._decide(self._pending.popleft())
        return decided

    def _credit(self, h: np.ndarray | None, newest: int) -> None:
        if h is None or not h.any():
            return
        for lag, weight in zip(self._lags, self._weights, strict=True):
            index = newest - int(lag)
            if 0 <= index < len(self._pending):
                self._pending[index][1][:] += weight * h

    @staticmethod
    def _decide(item: tuple[Record, np.ndarray]) -> list[tuple[Record, np.ndarray]]:
        record, vote = item
        h = np.sign(vote).astype(np.int8)
        return [(record, h)] if h.any() else []
