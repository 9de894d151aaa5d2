"""How actions enter the networks: Box actions scaled to [-1, 1], Discrete ones one-hot."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
from gymnasium import spaces

__all__ = ["ActionCodec", "make_codec"]

Bounds = float | Sequence[float] | tuple[Any, Any] | None


class ActionCodec:
    """Encodes raw actions for the networks and draws candidate actions.

    Attributes:
        discrete: Whether the action space is ``Discrete``.
        raw_dim: Entries of one stored action (1 for ``Discrete``: its index).
        encoded_dim: Entries of one encoded action (``n`` for ``Discrete``: one-hot).

    """

    def __init__(self, action_space: spaces.Space[Any], bounds: Bounds = None) -> None:
        self.action_space = action_space
        self.discrete = isinstance(action_space, spaces.Discrete)
        if self.discrete:
            assert isinstance(action_space, spaces.Discrete)
            if bounds is not None:
                raise ValueError("candidate_bounds apply to Box actions only; got a Discrete space")
            self.n = int(action_space.n)
            self.start = int(action_space.start)
            self.raw_dim, self.encoded_dim = 1, self.n
            self.low = self.high = np.zeros(0, dtype=np.float32)
        else:
            assert isinstance(action_space, spaces.Box)
            self.shape = action_space.shape
            self.raw_dim = self.encoded_dim = int(np.prod(self.shape))
            self.low, self.high = _resolve_bounds(action_space, bounds)
        center = (self.high + self.low) / 2
        half = (self.high - self.low) / 2
        self._center = torch.as_tensor(center, dtype=torch.float32)
        self._half = torch.as_tensor(half, dtype=torch.float32)

    def to(self, device: torch.device) -> ActionCodec:
        """Keep the scaling constants on ``device`` (where the networks are)."""
        self._center = self._center.to(device)
        self._half = self._half.to(device)
        return self

    def encode(self, raw: torch.Tensor) -> torch.Tensor:
        """Raw stored actions of shape ``(n, raw_dim)`` to network inputs ``(n, encoded_dim)``."""
        if self.discrete:
            index = raw[:, 0].long() - self.start
            return torch.nn.functional.one_hot(index, self.n).to(torch.float32)
        return (raw - self._center) / self._half

    def decode(self, encoded: torch.Tensor) -> torch.Tensor:
        """Scaled Box actions in ``[-1, 1]`` back to the candidate bounds."""
        return encoded * self._half + self._center

    def to_raw(self, action: Any) -> np.ndarray:
        """One env action as a flat float32 vector for the buffers."""
        return np.asarray(action, dtype=np.float32).reshape(self.raw_dim)

    def to_env(self, raw: np.ndarray) -> Any:
        """A flat stored action back to what the env's ``step`` takes."""
        if self.discrete:
            return int(raw[0])
        return np.asarray(raw, dtype=self.action_space.dtype).reshape(self.shape)

    def candidates(self, n: int, generator: torch.Generator) -> torch.Tensor:
        """Encoded candidate actions, the FDM's inputs.

        Every action of a ``Discrete`` space (one-hot), or ``n`` drawn uniformly in the
        bounds (scaled to ``[-1, 1]``).
        """
        device = self._center.device
        if self.discrete:
            return torch.eye(self.n, device=device)
        unit = torch.rand((n, self.raw_dim), generator=generator) * 2 - 1
        return unit.to(device)

    def from_encoded(self, encoded: torch.Tensor) -> np.ndarray:
        """One encoded action (a row of :meth:`candidates`) as a raw flat float32 vector."""
        if self.discrete:
            return np.array([self.start + int(encoded.argmax())], dtype=np.float32)
        return self.decode(encoded).cpu().numpy().astype(np.float32)

    def random(self, rng: np.random.Generator) -> Any:
        """One uniform random action (the exploration policy)."""
        if self.discrete:
            return int(self.start + rng.integers(self.n))
        return self.to_env(rng.uniform(self.low, self.high).astype(np.float32))

    def neutral(self) -> Any:
        """The middle of the ``Box`` bounds as an env action.

        Raises:
            ValueError: For a ``Discrete`` space, which has no middle action.

        """
        if self.discrete:
            raise ValueError("a Discrete action space has no neutral (middle) action")
        return self.to_env(((self.low + self.high) / 2).astype(np.float32))

    def spec(self) -> dict[str, Any]:
        """A JSON-able description, to check a checkpoint against an env."""
        if self.discrete:
            return {"type": "Discrete", "n": self.n, "start": self.start}
        return {
            "type": "Box",
            "shape": list(self.shape),
            "bounds": [self.low.tolist(), self.high.tolist()],
        }


def make_codec(action_space: spaces.Space[Any], bounds: Bounds = None) -> ActionCodec:
    """Build the codec, with a clear error for unsupported action spaces."""
    if not isinstance(action_space, spaces.Box | spaces.Discrete):
        raise TypeError(
            f"action space {action_space} is not supported; accepted are Box (continuous, any "
            "dimension) and Discrete action spaces"
        )
    return ActionCodec(action_space, bounds)


def _resolve_bounds(space: spaces.Box, bounds: Bounds) -> tuple[np.ndarray, np.ndarray]:
    shape = (int(np.prod(space.shape)),)
    if bounds is None:
        low = space.low.astype(np.float32).reshape(shape)
        high = space.high.astype(np.float32).reshape(shape)
        if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high))):
            raise ValueError(
                f"the action space {space} is unbounded; pass candidate_bounds=b (the box "
                "[-b, b]) or candidate_bounds=(low, high) to say where candidates are drawn"
            )
    elif isinstance(bounds, tuple) and len(bounds) == 2 and not _numbers(bounds):
        low, high = (_bound_array(b, space, shape) for b in bounds)
    elif isinstance(bounds, int | float | np.number) and not isinstance(bounds, bool):
        b = float(bounds)
        low, high = np.full(shape, -b, np.float32), np.full(shape, b, np.float32)
    elif isinstance(bounds, tuple) and len(bounds) == 2 and _numbers(bounds):
        low = np.full(shape, float(bounds[0]), np.float32)
        high = np.full(shape, float(bounds[1]), np.float32)
    else:
        raise ValueError(
            f"candidate_bounds must be a number b (the box [-b, b]) or a pair (low, high) of "
            f"numbers or arrays of shape {space.shape}, got {bounds!r}"
        )
    if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high)) and np.all(high > low)):
        raise ValueError(
            f"candidate_bounds must be finite with high > low in every dimension, got "
            f"low={low.tolist()}, high={high.tolist()}"
        )
    low = np.maximum(low, space.low.reshape(shape).astype(np.float32))
    high = np.minimum(high, space.high.reshape(shape).astype(np.float32))
    if not np.all(high > low):
        raise ValueError(
            f"candidate_bounds do not overlap the action space {space}: "
            f"low={low.tolist()}, high={high.tolist()}"
        )
    return low, high


def _numbers(values: tuple[Any, ...]) -> bool:
    return all(isinstance(v, int | float | np.number) and not isinstance(v, bool) for v in values)


def _bound_array(value: Any, space: spaces.Box, shape: tuple[int]) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float32).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise ValueError(
            f"candidate_bounds entries must be numbers or arrays, got {value!r}"
        ) from exc
    if arr.size == 1:
        return np.full(shape, arr[0], np.float32)
    if arr.shape != shape:
        raise ValueError(
            f"candidate_bounds arrays must have one entry per action dimension "
            f"({shape[0]} for the action space {space}), got {arr.size}"
        )
    return arr
