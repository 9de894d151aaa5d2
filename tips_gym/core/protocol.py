"""The feedback-source protocol, control requests, and the source that never speaks."""

from __future__ import annotations

import enum
from typing import Any, Protocol, runtime_checkable

import numpy as np

__all__ = ["Control", "FeedbackSource", "NoFeedback", "check_feedback"]


class Control(enum.Enum):
    """Requests a source can make besides feedback (a key press, a button).

    A source that wants to make them defines ``control() -> Control``; the wrapper asks
    it once per step, after the feedback.
    """

    NONE = "none"
    END_EPISODE = "end_episode"
    PAUSE = "pause"
    QUIT = "quit"


@runtime_checkable
class FeedbackSource(Protocol):
    """What gives corrective feedback in state space, one step at a time.

    ``__call__`` returns ``h`` for this step: shape ``(k,)``, integers in ``{-1, 0, 1}``,
    one per coordinate of the wrapper's :class:`~tips_gym.FeedbackSpace`. ``action`` is
    the action the agent proposes; a teacher may judge it.

    Example:
        >>> import numpy as np
        >>> class AlwaysUp:
        ...     def reset(self, obs, info): pass
        ...     def __call__(self, obs, action, info): return np.array([1])
        ...     def close(self): pass
        >>> isinstance(AlwaysUp(), FeedbackSource)
        True

    """

    def reset(self, obs: Any, info: dict[str, Any]) -> None:
        """An episode starts with observation ``obs``."""

    def __call__(self, obs: Any, action: Any, info: dict[str, Any]) -> np.ndarray:
        """Feedback ``h`` on the state the agent is in, given its proposed action."""

    def close(self) -> None:
        """Release windows, devices or files."""


class NoFeedback:
    """A source that never gives feedback: the agent acts on its own.

    Args:
        k: The number of feedback coordinates.

    """

    def __init__(self, k: int) -> None:
        if not isinstance(k, int | np.integer) or k < 1:
            raise ValueError(f"k must be a positive int (the number of coordinates), got {k!r}")
        self._zero = np.zeros(int(k), dtype=np.int8)

    def reset(self, obs: Any, info: dict[str, Any]) -> None:
        """Nothing to prepare."""

    def __call__(self, obs: Any, action: Any, info: dict[str, Any]) -> np.ndarray:
        """No feedback, ever."""
        return self._zero

    def close(self) -> None:
        """Nothing to release."""


def check_feedback(h: Any, k: int) -> np.ndarray | None:
    """Validate a source's output.

    Returns:
        ``h`` as an ``int8`` array of shape ``(k,)``, or ``None`` when it held NaN or inf
        (such feedback is skipped, not trained on).

    Raises:
        ValueError: On a wrong shape or finite values outside ``{-1, 0, 1}``.

    """
    arr = np.asarray(h)
    if arr.shape != (k,):
        raise ValueError(
            f"feedback must have shape ({k},), one entry per feedback coordinate, "
            f"got shape {arr.shape}: {h!r}"
        )
    if arr.dtype.kind == "f":
        if not np.all(np.isfinite(arr)):
            return None
    elif arr.dtype.kind not in "iub":
        raise ValueError(f"feedback must be numbers in {{-1, 0, 1}}, got dtype {arr.dtype}: {h!r}")
    if not np.all((arr == -1) | (arr == 0) | (arr == 1)):
        raise ValueError(f"feedback values must be in {{-1, 0, 1}}, got {arr.tolist()}")
    return arr.astype(np.int8, copy=False)
