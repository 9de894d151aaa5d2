"""The feedback space: which functions of the observation a teacher gives feedback on."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
from gymnasium import spaces

__all__ = [
    "MAX_OBSERVATION_SIZE",
    "FeedbackSpace",
    "IndexSelect",
    "batch_of_one",
    "batch_unflatten",
    "check_observation_space",
    "dict_layout",
]

FeedbackFn = Callable[[Any], np.ndarray]

#: The key order of a Dict observation, nested: ``((key, sub-layout or None), ...)``.
Layout = tuple[tuple[str, "Layout | None"], ...]


class FeedbackSpace:
    """The ``k`` feedback coordinates ``g(s)`` of a task.

    A teacher says, per coordinate, whether it should increase (+1), decrease (-1) or
    stay (0). ``fn`` is vectorised: it maps a batch of observations (an array of shape
    ``(n, ...)``, or for ``Dict`` observations a dict of such arrays) to an array of
    shape ``(n, k)``.

    Args:
        names: One name per coordinate, e.g. ``("tip_x", "tip_y")``.
        fn: The vectorised map from observations to feedback coordinates.
        indices: Set by :meth:`from_indices`; the flat observation indices, when the
            coordinates are raw state dimensions.

    ``Dict`` observations: :meth:`from_indices` counts positions in Gymnasium's own
    flattening (:func:`gymnasium.spaces.flatten`: the space's key order, which Gymnasium
    sorts unless the space was built from an ``OrderedDict``), whether the wrapper calls
    it on flattened observations or a teacher on a raw observation dict.

    A space built from module-level functions (or :meth:`from_indices`) pickles, and so
    does a wrapper that uses it; a ``lambda`` does not.

    Example:
        >>> import numpy as np
        >>> space = FeedbackSpace(["sum"], lambda obs: obs.sum(axis=1, keepdims=True))
        >>> space(np.ones((3, 4), dtype=np.float32)).tolist()
        [[4.0], [4.0], [4.0]]
        >>> FeedbackSpace.from_indices([3], names=["pole_velocity"]).names
        ('pole_velocity',)

    """

    def __init__(
        self,
        names: Sequence[str],
        fn: FeedbackFn,
        *,
        indices: Sequence[int] | None = None,
    ) -> None:
        if isinstance(names, str) or not isinstance(names, Sequence):
            raise TypeError(
                f"names must be a sequence of coordinate names such as ('x', 'y'), got {names!r}"
            )
        names = tuple(names)
        if not names:
            raise ValueError("a FeedbackSpace needs at least one coordinate name, got none")
        for name in names:
            if not isinstance(name, str) or not name:
                raise TypeError(f"every coordinate name must be a non-empty str, got {name!r}")
        if len(set(names)) != len(names):
            raise ValueError(f"coordinate names must be unique, got {names!r}")
        if not callable(fn):
            raise TypeError(f"fn must be callable (a batch of observations -> (n, k)), got {fn!r}")
        self.names: tuple[str, ...] = names
        self.fn = fn
        self.indices: tuple[int, ...] | None = None if indices is None else tuple(indices)

    @classmethod
    def from_indices(
        cls,
        indices: Sequence[int],
        names: Sequence[str] | None = None,
        *,
        observation_space: spaces.Space[Any] | None = None,
    ) -> FeedbackSpace:
        """Feedback on raw dimensions of the flattened observation.

        Args:
            indices: Positions in the observation as :func:`gymnasium.spaces.flatten`
                lays it out (``Dict``: the entries one after the other in the space's
                key order, sorted by default; ``FetchPush-v4``'s 0-2 are
                ``achieved_goal``).
            names: One name per index; defaults to ``("s3",)`` style names.
            observation_space: The observation space, for a ``Dict`` whose keys are not
                sorted (built from an ``OrderedDict`` or with ``sort_keys=False``); the
                wrapper gives its env's when it checks the space.

        Example:
            >>> from gymnasium import spaces
            >>> obs_space = spaces.Dict({"b": spaces.Box(0, 1, (2,)), "a": spaces.Box(0, 1, (1,))})
            >>> space = FeedbackSpace.from_indices([0, 1])  # "a" comes first: sorted keys
            >>> space({"b": np.array([[0.2, 0.3]]), "a": np.array([[0.1]])}).tolist()
            [[0.1, 0.2]]

        """
        if isinstance(indices, int | np.integer):
            indices = [int(indices)]
        idx = [int(i) for i in indices]
        if not idx:
            raise ValueError("from_indices needs at least one index, got none")
        if len(set(idx)) != len(idx):
            raise ValueError(f"indices must be unique, got {idx!r}")
        if names is None:
            names = [f"s{i}" for i in idx]
        if len(names) != len(idx):
            raise ValueError(
                f"from_indices got {len(idx)} indices but {len(names)} names; "
                "give one name per index"
            )
        select = IndexSelect(idx)
        if observation_space is not None:
            select.bind(observation_space)
        return cls(names, select, indices=idx)

    @property
    def k(self) -> int:
        """The number of feedback coordinates."""
        return len(self.names)

    def __call__(self, obs: Any) -> np.ndarray:
        """Map a batch of observations to their feedback coordinates, shape ``(n, k)``."""
        return np.asarray(self.fn(obs), dtype=np.float64)

    def validate(self, observation_space: spaces.Space[Any], sample: Any) -> None:
        """Check the map against one observation of the environment it will be used with.

        Raises:
            ValueError: When the map's output does not have shape ``(1, k)``, is not
                finite, or an index lies outside the flattened observation.

        """
        if self.indices is not None:
            if isinstance(self.fn, IndexSelect):
                self.fn.bind(observation_space)
            dim = spaces.flatdim(observation_space)
            bad = [i for i in self.indices if not -dim <= i < dim]
            if bad:
                raise ValueError(
                    f"FeedbackSpace indices {bad} lie outside the flattened observation of "
                    f"size {dim}; accepted are indices in [0, {dim})"
                )
        batch = batch_of_one(sample)
        try:
            out = np.asarray(self.fn(batch))
        except Exception as exc:
            raise ValueError(
                f"the FeedbackSpace map failed on a batch of one observation: {exc!r}; it must "
                "accept a batch of shape (n, ...) (a dict of such arrays for Dict observations)"
            ) from exc
        if out.shape != (1, self.k):
            raise ValueError(
                f"the FeedbackSpace map returned shape {out.shape} for a batch of one "
                f"observation; expected (1, {self.k}) for the names {self.names}"
            )
        if not np.all(np.isfinite(out.astype(np.float64))):
            raise ValueError(f"the FeedbackSpace map returned non-finite values {out!r}")
        pair = _batch_of_two(sample)
        try:
            shape = np.shape(self.fn(pair))
        except Exception as exc:
            raise ValueError(
                f"the FeedbackSpace map failed on a batch of two observations: {exc!r}"
            ) from exc
        if shape != (2, self.k):
            raise ValueError(
                f"the FeedbackSpace map returned shape {shape} for a batch of two observations; "
                f"expected (2, {self.k}): it must map every row of the batch, not only one"
            )

    def __repr__(self) -> str:
        if self.indices is not None:
            return f"FeedbackSpace.from_indices({list(self.indices)}, names={list(self.names)})"
        return f"FeedbackSpace(names={list(self.names)}, fn={self.fn!r})"


class IndexSelect:
    """Columns of a batch of flattened observations: :meth:`FeedbackSpace.from_indices`'s map.

    A batch of ``Dict`` observations is flattened as :func:`gymnasium.spaces.flatten`
    does: entries in the observation space's key order once :meth:`bind` has seen it,
    sorted keys (Gymnasium's default order) before. A class, not a closure: it pickles.

    Args:
        indices: The positions in the flattened observation.

    """

    def __init__(self, indices: Sequence[int]) -> None:
        self.columns = np.asarray(list(indices), dtype=np.intp)
        self.layout: Layout | None = None

    def bind(self, observation_space: spaces.Space[Any]) -> None:
        """Take the key order of a ``Dict`` observation space.

        Raises:
            ValueError: When bound to a ``Dict`` of another key order before: the
                same indices would name other entries.

        """
        layout = dict_layout(observation_space)
        if layout is None:
            return
        if self.layout is not None and self.layout != layout:
            raise ValueError(
                f"this FeedbackSpace's indices were bound to a Dict observation laid out as "
                f"{self.layout}, not {layout}; build one FeedbackSpace per observation layout"
            )
        self.layout = layout

    def __call__(self, obs: Any) -> np.ndarray:
        """The selected columns of a batch, shape ``(n, len(indices))``."""
        return _flat_batch(obs, self.layout)[:, self.columns]

    def __repr__(self) -> str:
        return f"IndexSelect({self.columns.tolist()})"


def dict_layout(observation_space: spaces.Space[Any]) -> Layout | None:
    """The (nested) key order of a ``Dict`` space; ``None`` for other spaces."""
    if not isinstance(observation_space, spaces.Dict):
        return None
    return tuple((key, dict_layout(sub)) for key, sub in observation_space.spaces.items())


def _flat_batch(obs: Any, layout: Layout | None = None) -> np.ndarray:
    """A batch as rows of the flattened observation (Dicts in ``layout`` or sorted order)."""
    if isinstance(obs, Mapping):
        order = layout if layout is not None else tuple((key, None) for key in sorted(obs))
        missing = [key for key, _ in order if key not in obs]
        if missing:
            raise KeyError(f"the observation has no entries {missing}; it has {sorted(obs)}")
        return np.concatenate([_flat_batch(obs[key], sub) for key, sub in order], axis=1)
    obs = np.asarray(obs)
    return obs.reshape(len(obs), -1)


def batch_of_one(obs: Any) -> Any:
    """One observation as a batch of one: ``(1, ...)`` arrays, dicts of them for Dicts."""
    if isinstance(obs, Mapping):
        return {key: batch_of_one(value) for key, value in obs.items()}
    return np.asarray(obs)[None]


def _batch_of_two(obs: Any) -> Any:
    if isinstance(obs, Mapping):
        return {key: _batch_of_two(value) for key, value in obs.items()}
    return np.stack([np.asarray(obs)] * 2)


def batch_unflatten(observation_space: spaces.Space[Any], flat: np.ndarray) -> Any:
    """Undo :func:`gymnasium.spaces.flatten` for a batch of shape ``(n, flatdim)``.

    ``Box`` spaces give an array of shape ``(n, *shape)``; ``Dict`` spaces a dict of
    such arrays (nested dicts allowed).
    """
    if isinstance(observation_space, spaces.Box):
        return flat.reshape((len(flat), *observation_space.shape))
    if isinstance(observation_space, spaces.Dict):
        out: dict[str, Any] = {}
        start = 0
        for key, sub in observation_space.spaces.items():
            size = spaces.flatdim(sub)
            out[key] = batch_unflatten(sub, flat[:, start : start + size])
            start += size
        return out
    raise TypeError(
        f"observations of type {type(observation_space).__name__} are not supported; "
        "accepted are Box and Dict (of Box) observation spaces"
    )


#: The most entries a flattened observation may have: the models are small MLPs over a
#: low-dimensional state, and the experience buffer holds 2 x capacity x entries floats.
MAX_OBSERVATION_SIZE = 4096


def _check_size(observation_space: spaces.Space[Any]) -> None:
    size = spaces.flatdim(observation_space)
    if size > MAX_OBSERVATION_SIZE:
        raise ValueError(
            f"observation space {observation_space} has {size} entries; TIPS models a "
            f"low-dimensional state of at most {MAX_OBSERVATION_SIZE} entries (its "
            "experience buffer would hold twice experience_capacity times that many floats)"
        )


def check_observation_space(observation_space: spaces.Space[Any]) -> None:
    """Raise a clear error for observation spaces the wrapper cannot model.

    Accepted are ``Box`` and ``Dict`` (of ``Box``) spaces of a low-dimensional state: at
    most ``MAX_OBSERVATION_SIZE`` entries, and no images (``uint8`` arrays of 2 or 3
    dimensions, e.g. from ``AddRenderObservation``).

    Raises:
        TypeError: Another kind of space.
        ValueError: An image, or more entries than ``MAX_OBSERVATION_SIZE``.

    """
    if isinstance(observation_space, spaces.Box):
        if observation_space.dtype == np.uint8 and len(observation_space.shape) in (2, 3):
            raise ValueError(
                f"observation space {observation_space} holds images; TIPS models a "
                "low-dimensional state (positions, velocities): give the wrapper the env's "
                "state observations, not rendered frames"
            )
        _check_size(observation_space)
        return
    if isinstance(observation_space, spaces.Dict):
        for key, sub in observation_space.spaces.items():
            if not isinstance(sub, spaces.Box | spaces.Dict):
                raise TypeError(
                    f"Dict observation entry {key!r} is a {type(sub).__name__}; accepted are "
                    "Box entries (and nested Dicts of Box)"
                )
            check_observation_space(sub)
        _check_size(observation_space)
        return
    raise TypeError(
        f"observation space {observation_space} is not supported; accepted are Box and "
        "Dict (of Box) observation spaces"
    )
