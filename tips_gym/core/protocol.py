"""The feedback-source protocol, control requests, ``info["tips"]``, the silent source."""

from __future__ import annotations

import enum
from typing import Any, Protocol, TypedDict, runtime_checkable

import numpy as np

__all__ = ["Control", "FeedbackSource", "NoFeedback", "TipsInfo", "check_feedback"]


class Control(enum.Enum):
    """Requests a source can make besides feedback (a key press, a button).

    A source that wants to make them defines ``control() -> Control``; the wrapper asks
    it once per step, after the feedback.
    """

    NONE = "none"
    #: Keep the state where it is: TIPS realises ``g_des = g(s)`` on a step without
    #: other feedback; the other methods take it as no feedback. Feedback logs record
    #: it, so a replay repeats it.
    HOLD = "hold"
    END_EPISODE = "end_episode"
    PAUSE = "pause"
    QUIT = "quit"
    #: Take back the feedback of the last :data:`UNDO_SECONDS`: the methods that learn
    #: from it remove its demonstrations (and the credit still waiting for its states);
    #: feedback logs record it, so a replay repeats it.
    UNDO = "undo"


#: How far back an undo reaches, in seconds (converted with the source's pace).
UNDO_SECONDS = 3.0


class TipsInfo(TypedDict):
    """What every teaching wrapper's ``step`` reports in ``info["tips"]``.

    Every method gives every key, with these values where it has nothing to say.

    Attributes:
        feedback: ``h`` of this step, ``int8`` of shape ``(k,)``, one entry per feedback
            coordinate (``feedback_names``); zeros without feedback and where the source
            gave NaN or inf. Action tele-operation: ``sign(command - neutral)`` per action
            dimension (``Discrete``: ``[1]`` for any command).
        substituted: Whether feedback (or a command) chose the executed action instead of
            the one passed to ``step``; such steps count as ``feedback_steps``.
        action: The action executed in the env.
        desired: The desired feedback coordinates ``g(s) + h * e`` the action was chosen
            for (methods with a forward dynamics model, on a substituted step); ``None``
            otherwise.
        control: The source's control request of this step, a :class:`Control` value
            (``"none"`` without one).
        disagreement: The FDM ensemble's disagreement on the chosen action; ``0.0``
            without a selection (a step without feedback, a method without an FDM) and
            with a single model. Always finite, so that two infos of the same step
            compare equal (Gymnasium's ``check_env`` compares them).

    Example:
        >>> import gymnasium as gym
        >>> from tips_gym.methods.dcoach import DCOACHWrapper
        >>> env = DCOACHWrapper(gym.make("CartPole-v1"), NoFeedback(1), n_normalisation_steps=5)
        >>> obs, _ = env.reset(seed=0)
        >>> sorted(env.step(env.predict(obs)[0])[4]["tips"]) == sorted(TipsInfo.__required_keys__)
        True

    """

    feedback: np.ndarray
    substituted: bool
    action: Any
    desired: np.ndarray | None
    control: str
    disagreement: float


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
        self._k = int(k)

    def reset(self, obs: Any, info: dict[str, Any]) -> None:
        """Nothing to prepare."""

    def __call__(self, obs: Any, action: Any, info: dict[str, Any]) -> np.ndarray:
        """No feedback, ever: zeros, a new array each step (each info owns its own)."""
        return np.zeros(self._k, dtype=np.int8)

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
