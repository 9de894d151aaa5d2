"""How well the FDM predicts the feedback coordinates: the model-learning report.

TIPS realises ``g(s) + h * e`` through the FDM, so what matters is the model's error on
the feedback coordinates ``g``, measured on transitions it has not trained on yet, next
to two scales: how far one step moves ``g`` anyway (``change``) and the error constant
``e``. When the error comes near ``e``, the action chosen to move a coordinate by ``e``
moves it by chance as much as by design. :class:`ModelReport` keeps these numbers: one
*round* per batch of exploration steps (measured before the FDM trains on them) and one
entry per teaching episode (measured on that episode's transitions before the update
after it).

>>> report = ModelReport(("x_dot",))
>>> report.add_round(1000, np.array([0.02]), np.array([0.1]))
>>> report.add_round(1500, np.array([0.019]), np.array([0.1]))
>>> report.improving()
False
>>> report.too_large(np.array([0.03]))
('x_dot',)
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import torch

from tips_gym.core.actions import ActionCodec
from tips_gym.core.buffers import ExperienceBatch
from tips_gym.core.ensemble import DynamicsModel

__all__ = [
    "AUTO",
    "AUTO_ERROR_SCALE",
    "ERROR_PERCENTILE",
    "EXPLORATION_FACTOR",
    "IMPROVEMENT",
    "TOO_LARGE",
    "ModelReport",
    "coordinate_change",
    "coordinate_error",
    "exploration_cap",
]

#: ``error_constant="auto"``: sized at the end of the model-learning phase.
AUTO = "auto"

#: An ``"auto"`` error constant is this many times one step's root mean square change of
#: each feedback coordinate under exploration (chosen on the any-env suite).
AUTO_ERROR_SCALE = 3.0

#: A phase that sizes itself explores at most this many times ``n_exploration_steps``
#: (``max_exploration_steps=None``, the default: 4000 steps for the default 500).
EXPLORATION_FACTOR = 8

#: The held-out error is this percentile of the absolute miss over the measured steps.
ERROR_PERCENTILE = 90

#: A round of exploration counts as an improvement when it lowers the held-out error
#: (relative to one step's change, averaged over the coordinates) by this fraction.
IMPROVEMENT = 0.1

#: The held-out error of a coordinate is too large for its error constant above this
#: fraction of it.
TOO_LARGE = 0.5


def exploration_cap(n_exploration_steps: Any, max_exploration_steps: Any) -> Any:
    """``max_exploration_steps`` resolved: ``None`` is :data:`EXPLORATION_FACTOR` × ``N_e``.

    Anything else is returned as given, for the configuration to check.
    """
    if max_exploration_steps is None and isinstance(n_exploration_steps, int):
        return EXPLORATION_FACTOR * n_exploration_steps
    return max_exploration_steps


def coordinate_error(
    fdm: DynamicsModel,
    codec: ActionCodec,
    coordinates: Callable[[np.ndarray], np.ndarray],
    batch: ExperienceBatch,
    device: torch.device,
) -> np.ndarray:
    """The FDM's typical miss of ``g(s')`` on ``batch``: the 90th percentile of ``|error|``.

    One entry per feedback coordinate, in the coordinates' own units, for the FDM's
    (mean) prediction. A percentile rather than the root mean square, so that a rare
    step no model foresees (a wall that stops the body) does not hide how well the
    ordinary steps are predicted.
    """
    with torch.no_grad():
        obs = torch.as_tensor(batch.observations, device=device)
        actions = codec.encode(torch.as_tensor(batch.actions, device=device))
        predicted = fdm.predict(obs, actions).cpu().numpy()
    miss = coordinates(predicted) - coordinates(batch.next_observations)
    return np.percentile(np.abs(miss), ERROR_PERCENTILE, axis=0)


def coordinate_change(
    coordinates: Callable[[np.ndarray], np.ndarray], batch: ExperienceBatch
) -> np.ndarray:
    """The root mean square of one step's change ``g(s') - g(s)`` over ``batch``."""
    change = coordinates(batch.next_observations) - coordinates(batch.observations)
    return np.sqrt(np.mean(np.square(change), axis=0))


def _floats(values: Any) -> list[float]:
    return [float(v) for v in np.asarray(values, dtype=np.float64).reshape(-1)]


class ModelReport:
    """The FDM's held-out error on the feedback coordinates, as learning goes on.

    Args:
        names: The feedback coordinates' names.

    Attributes:
        rounds: ``{"steps", "error", "change"}`` per round of exploration: the steps
            explored when the round's transitions were measured, the error on them of
            the FDM trained on the earlier ones, and their one-step change; a round
            explored between teaching episodes also has ``"episode"``, the episode after
            which it ran.
        episodes: ``{"episode", "error"}`` per teaching episode.
        change: One step's change under exploration (every explored transition).
        explored: Exploration steps taken (in the phase and between episodes).

    """

    def __init__(self, names: Sequence[str]) -> None:
        self.names = tuple(names)
        self.rounds: list[dict[str, Any]] = []
        self.episodes: list[dict[str, Any]] = []
        self.change: list[float] | None = None
        self.explored = 0

    def add_round(
        self, steps: int, error: np.ndarray, change: np.ndarray, episode: int | None = None
    ) -> None:
        """Record one round's held-out error (and its transitions' one-step change).

        ``episode``: the teaching episode after which the round explored (none in the
        model-learning phase).
        """
        round_ = {"steps": int(steps), "error": _floats(error), "change": _floats(change)}
        if episode is not None:
            round_["episode"] = int(episode)
        self.rounds.append(round_)

    def add_episode(self, episode: int, error: np.ndarray) -> list[float]:
        """Record one teaching episode's held-out error; returns it as a list."""
        values = _floats(error)
        self.episodes.append({"episode": int(episode), "error": values})
        return values

    @property
    def error(self) -> np.ndarray | None:
        """The latest held-out error per coordinate (``None`` before any measurement)."""
        latest = self.episodes[-1] if self.episodes else self.rounds[-1] if self.rounds else None
        return None if latest is None else np.asarray(latest["error"])

    def relative(self) -> np.ndarray | None:
        """The latest error over one step's change, per coordinate (``None``: unknown)."""
        error = self.error
        if error is None or self.change is None:
            return None
        change = np.asarray(self.change)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(change > 0, error / change, np.inf)

    def improving(self) -> bool:
        """Whether another round may still help: the last round lowered the error.

        True with fewer than two measured rounds; otherwise whether the last round's
        error relative to its one-step change (mean over coordinates) is at least
        :data:`IMPROVEMENT` below the best earlier round's.
        """
        if len(self.rounds) < 2:
            return True
        scores = [_score(r) for r in self.rounds]
        return scores[-1] < (1.0 - IMPROVEMENT) * min(scores[:-1])

    def too_large(self, error_constant: np.ndarray, last: int = 1) -> tuple[str, ...]:
        """The coordinates whose error exceeded :data:`TOO_LARGE` of ``e`` ``last`` times.

        In each of the ``last`` latest measurements (rounds, then episodes); none when
        fewer were made. ``last=2`` is what the wrapper warns on: a first teaching episode
        that goes where exploration never went is missed once, then learnt.
        """
        latest = [m["error"] for m in (self.rounds + self.episodes)[-last:]]
        if len(latest) < last or not latest:
            return ()
        over = np.all(np.asarray(latest) > TOO_LARGE * np.asarray(error_constant), axis=0)
        return tuple(n for n, o in zip(self.names, over, strict=True) if o)

    def line(self, error_constant: np.ndarray) -> str:
        """One line for a progress bar or a log: error, change and ``e`` per coordinate."""
        error = self.error
        if error is None:
            return "held-out error: not measured yet"
        change = self.change  # during the phase: the latest round's
        if change is None and self.rounds:
            change = self.rounds[-1]["change"]
        steps = [None] * len(self.names) if change is None else list(change)
        parts = [
            f"{name} {err:.3g} (" + ("" if chg is None else f"step {chg:.3g}, ") + f"e {e:.3g})"
            for name, err, chg, e in zip(self.names, error, steps, error_constant, strict=True)
        ]
        return "held-out error " + ", ".join(parts)

    def to_dict(self, error_constant: np.ndarray) -> dict[str, Any]:
        """Everything, JSON-ready, with ``e`` and the coordinates too large for it."""
        relative = self.relative()
        return {
            "names": list(self.names),
            "explored": self.explored,
            "change": self.change,
            "error_constant": _floats(error_constant),
            "error": None if self.error is None else _floats(self.error),
            "error_over_change": None
            if relative is None
            else [v if np.isfinite(v) else None for v in _floats(relative)],
            "too_large_for_e": list(self.too_large(error_constant)),
            "rounds": self.rounds,
            "episodes": self.episodes,
        }

    def state_dict(self) -> dict[str, Any]:
        """The report, for checkpoints."""
        return {
            "names": list(self.names),
            "rounds": self.rounds,
            "episodes": self.episodes,
            "change": self.change,
            "explored": self.explored,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what :meth:`state_dict` saved."""
        self.rounds = [dict(r) for r in state["rounds"]]
        self.episodes = [dict(e) for e in state["episodes"]]
        self.change = None if state["change"] is None else list(state["change"])
        self.explored = int(state["explored"])


def _score(round_: dict[str, Any]) -> float:
    error, change = np.asarray(round_["error"]), np.asarray(round_["change"])
    return float(np.mean(error / np.maximum(change, np.finfo(np.float64).tiny)))
