"""Preallocated ring buffers: the experience buffer E and the demonstration buffer D."""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

__all__ = ["DemonstrationBatch", "DemonstrationBuffer", "ExperienceBatch", "ExperienceBuffer"]


class ExperienceBatch(NamedTuple):
    """Transitions ``(s, a, s')`` as float32 arrays."""

    observations: np.ndarray
    actions: np.ndarray
    next_observations: np.ndarray


class DemonstrationBatch(NamedTuple):
    """Demonstrated pairs ``(s, a_des)``."""

    observations: np.ndarray
    actions: np.ndarray


class _RingBuffer:
    """Fixed-capacity storage of named arrays; the oldest rows are overwritten first."""

    def __init__(self, capacity: int, fields: dict[str, tuple[tuple[int, ...], Any]]) -> None:
        if not isinstance(capacity, int | np.integer) or capacity < 1:
            raise ValueError(f"buffer capacity must be a positive int, got {capacity!r}")
        self.capacity = int(capacity)
        self._data = {
            name: np.zeros((self.capacity, *shape), dtype=dtype)
            for name, (shape, dtype) in fields.items()
        }
        self.pos = 0
        self.full = False

    def __len__(self) -> int:
        return self.capacity if self.full else self.pos

    def _add(self, **values: Any) -> None:
        for name, value in values.items():
            self._data[name][self.pos] = value
        self.pos += 1
        if self.pos == self.capacity:
            self.pos = 0
            self.full = True

    def _indices(self, batch_size: int, rng: np.random.Generator) -> np.ndarray:
        size = len(self)
        if size == 0:
            raise ValueError("cannot sample from an empty buffer")
        return rng.integers(0, size, size=batch_size)

    def _ordered(self, name: str) -> np.ndarray:
        """The stored rows of one field, oldest first."""
        data = self._data[name]
        if not self.full:
            return data[: self.pos]
        return np.concatenate([data[self.pos :], data[: self.pos]])

    def sampled_rows(self) -> dict[str, np.ndarray]:
        """The stored rows of every field as sampling indexes them (storage order)."""
        return {name: data[: len(self)] for name, data in self._data.items()}

    def state_dict(self) -> dict[str, Any]:
        """The stored rows (oldest first) and the capacity, for checkpoints."""
        return {
            "capacity": self.capacity,
            **{name: self._ordered(name).copy() for name in self._data},
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore rows saved by :meth:`state_dict` (keeps the newest if capacity shrank)."""
        rows = {name: np.asarray(state[name]) for name in self._data}
        n = min(len(next(iter(rows.values()))), self.capacity)
        for name, values in rows.items():
            expected = self._data[name].shape[1:]
            if values.shape[1:] != expected:
                raise ValueError(
                    f"buffer field {name!r} has rows of shape {values.shape[1:]}, "
                    f"expected {expected}"
                )
            self._data[name][:n] = values[len(values) - n :]
        self.pos = n % self.capacity
        self.full = n == self.capacity


class ExperienceBuffer(_RingBuffer):
    """The experience buffer E of transitions ``(s, a, s')`` (flat float32 vectors).

    Example:
        >>> import numpy as np
        >>> buffer = ExperienceBuffer(2, obs_dim=3, action_dim=1)
        >>> for i in range(3):
        ...     buffer.add(np.full(3, i), np.zeros(1), np.full(3, i + 1))
        >>> len(buffer), buffer.all().observations[:, 0].tolist()
        (2, [1.0, 2.0])

    """

    def __init__(self, capacity: int, obs_dim: int, action_dim: int) -> None:
        super().__init__(
            capacity,
            {
                "observations": ((obs_dim,), np.float32),
                "actions": ((action_dim,), np.float32),
                "next_observations": ((obs_dim,), np.float32),
            },
        )

    def add(self, obs: np.ndarray, action: np.ndarray, next_obs: np.ndarray) -> None:
        """Append one transition (copied)."""
        self._add(observations=obs, actions=action, next_observations=next_obs)

    def sample(self, batch_size: int, rng: np.random.Generator) -> ExperienceBatch:
        """A batch drawn uniformly with replacement."""
        idx = self._indices(batch_size, rng)
        d = self._data
        return ExperienceBatch(
            d["observations"][idx], d["actions"][idx], d["next_observations"][idx]
        )

    def all(self) -> ExperienceBatch:
        """Every stored transition, oldest first."""
        return ExperienceBatch(*(self._ordered(name) for name in self._data))

    def latest(self, n: int) -> ExperienceBatch:
        """The ``n`` newest transitions (fewer when fewer are stored), oldest first."""
        n = min(int(n), len(self))
        idx = (self.pos - n + np.arange(n)) % self.capacity
        d = self._data
        return ExperienceBatch(
            d["observations"][idx], d["actions"][idx], d["next_observations"][idx]
        )


class DemonstrationBuffer(_RingBuffer):
    """The demonstration buffer D of pairs ``(s, a_des)``.

    Actions are stored as float32 vectors (a ``Discrete`` action as one entry, its index).
    """

    def __init__(self, capacity: int, obs_dim: int, action_dim: int) -> None:
        super().__init__(
            capacity,
            {"observations": ((obs_dim,), np.float32), "actions": ((action_dim,), np.float32)},
        )

    def add(self, obs: np.ndarray, action: np.ndarray) -> None:
        """Append one demonstrated pair (copied)."""
        self._add(observations=obs, actions=action)

    def sample(self, batch_size: int, rng: np.random.Generator) -> DemonstrationBatch:
        """A batch drawn uniformly with replacement."""
        idx = self._indices(batch_size, rng)
        return DemonstrationBatch(self._data["observations"][idx], self._data["actions"][idx])

    def all(self) -> DemonstrationBatch:
        """Every stored pair, oldest first."""
        return DemonstrationBatch(*(self._ordered(name) for name in self._data))

    def remove_newest(self, n: int) -> None:
        """Take the ``n`` newest pairs back out (all of them when fewer are stored)."""
        n = min(int(n), len(self))
        if n <= 0:
            return
        rows = {name: self._ordered(name)[: len(self) - n].copy() for name in self._data}
        self.pos, self.full = 0, False
        for name in self._data:
            self._data[name][:] = 0
        self.load_state_dict({"capacity": self.capacity, **rows})
