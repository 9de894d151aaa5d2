"""The observations a policy is asked about: checked against the space, one or a batch."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
from gymnasium import spaces

__all__ = ["observation_rows", "sb3_predict"]


def observation_rows(space: spaces.Space[Any], obs: Any) -> tuple[list[Any], bool]:
    """Check ``obs`` against ``space``; return its rows and whether it was a batch.

    A ``Box`` observation is one array of the space's shape or a batch ``(n, *shape)``;
    a ``Dict`` one is a mapping with the space's keys whose entries are all single or
    all batches of the same ``n``. Values must be numbers and finite. Other spaces are
    passed through unchecked, as one observation.

    Raises:
        TypeError: Not numbers (``None``, a string), or a ``Dict`` observation that is
            neither a mapping nor numbers (a flattened observation is taken).
        ValueError: A shape that is neither the space's nor a batch of it, missing keys,
            NaN or inf.

    Example:
        >>> box = spaces.Box(-1.0, 1.0, (2,))
        >>> rows, batched = observation_rows(box, [[0.0, 0.5], [1.0, 0.0]])
        >>> len(rows), batched
        (2, True)

    """
    if isinstance(space, spaces.Box):
        array = _numbers(obs, space)
        return _box_rows(array, space, obs)
    if isinstance(space, spaces.Dict):
        return _dict_rows(space, obs)
    return [obs], False


def sb3_predict(
    act: Callable[[Any], Any], space: spaces.Space[Any], observation: Any, state: Any
) -> tuple[Any, Any]:
    """Stable-Baselines3's ``predict`` around ``act`` (one observation to one action).

    A single observation gives ``act``'s action; a batch gives the actions stacked in
    a numpy array. ``state`` comes back unchanged (the policies are not recurrent).
    """
    rows, batched = observation_rows(space, observation)
    if not batched:
        return act(rows[0]), state
    return np.stack([np.asarray(act(row)) for row in rows]), state


def _numbers(obs: Any, space: spaces.Box) -> np.ndarray:
    # the messages are built only on the way out: repr of an array costs more than a step
    def error() -> TypeError:
        return TypeError(
            f"an observation must be numbers of shape {space.shape} (the observation "
            f"space's), got {_short(obs)} ({type(obs).__name__})"
        )

    if obs is None or isinstance(obs, str | bytes | Mapping):
        raise error()
    try:
        array = np.asarray(obs, dtype=np.float64)
    except (TypeError, ValueError):
        raise error() from None
    return array


def _box_rows(array: np.ndarray, space: spaces.Box, obs: Any) -> tuple[list[Any], bool]:
    shape = tuple(space.shape)
    if array.shape == shape:
        rows, batched = [obs if isinstance(obs, np.ndarray) else array], False  # the same object
    elif array.ndim == len(shape) + 1 and array.shape[1:] == shape and len(array):
        rows, batched = list(array), True
    else:
        raise ValueError(
            f"an observation has the observation space's shape {shape} (a batch: (n, "
            f"{', '.join(map(str, shape))})), got {_short(obs)} of shape {array.shape}"
        )
    if not np.isfinite(array).all():
        raise ValueError(f"an observation must be finite, got {_short(obs)} (NaN or inf)")
    return rows, batched


def _dict_rows(space: spaces.Dict, obs: Any) -> tuple[list[Any], bool]:
    if not isinstance(obs, Mapping):
        return _flat_rows(space, obs)
    missing = sorted(set(space.spaces) - set(obs))
    if missing:
        raise ValueError(
            f"the observation lacks the key(s) {missing} of the Dict space {sorted(space.spaces)}"
        )
    parts = {key: observation_rows(sub, obs[key]) for key, sub in space.spaces.items()}
    kinds = {(batched, len(rows)) for rows, batched in parts.values()}
    if len(kinds) > 1:
        raise ValueError(
            "a Dict observation's entries must all be single observations or all batches "
            f"of the same size, got {sorted(kinds)} (batched, size)"
        )
    ((batched, n),) = kinds
    rows = [{key: parts[key][0][i] for key in space.spaces} for i in range(n)]
    return rows, batched


def _flat_rows(space: spaces.Dict, obs: Any) -> tuple[list[Any], bool]:
    """A flattened Dict observation (``FlattenObservation`` outside), or a batch of them."""
    size = spaces.flatdim(space)

    def error() -> TypeError:
        return TypeError(
            f"an observation of a Dict space is a dict with keys {sorted(space.spaces)} or "
            f"the flattened vector of {size} numbers (gymnasium.spaces.flatten), got "
            f"{_short(obs)} ({type(obs).__name__})"
        )

    if obs is None or isinstance(obs, str | bytes):
        raise error()
    try:
        array = np.asarray(obs, dtype=np.float64)
    except (TypeError, ValueError):
        raise error() from None
    if array.shape != (size,) and not (array.ndim == 2 and array.shape[1] == size and len(array)):
        raise ValueError(
            f"an observation of shape {array.shape} is neither a dict with keys "
            f"{sorted(space.spaces)} nor the flattened vector of {size} numbers (or a batch "
            f"of them)"
        )
    if not np.isfinite(array).all():
        raise ValueError(f"an observation must be finite, got {_short(obs)} (NaN or inf)")
    if array.ndim == 1:
        return [obs], False
    return list(np.asarray(obs)), True


def _short(obs: Any) -> str:
    text = repr(obs)
    return text if len(text) <= 80 else text[:77] + "..."
