"""The teacher's effort in a run: feedback signals and key presses, per episode.

The paper's case for state space is about the person: how much they must do before the
policy performs. Two counts measure it from a run's feedback log:

* **feedback signals**: the steps at which the teacher gave any feedback;
* **key presses**: the times a coordinate's signal starts or turns round (a key goes
  down, or the other key of the same coordinate does). Holding a key over several steps
  is one press; a person's effort follows presses more than held steps.

:func:`until` adds both up to the first teaching episode after which the policy alone
reaches a normalised return (the study's learning-curve evaluation).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from tips_gym.feedback.replay import read_log

__all__ = ["THRESHOLD", "episode_effort", "until"]

#: The normalised return of the policy alone at which the effort is counted up to.
THRESHOLD = 0.8


def episode_effort(run: str | os.PathLike[str]) -> list[dict[str, int]]:
    """``{"feedback_signals", "key_presses"}`` for every finished episode of ``run``."""
    log = read_log(Path(run) / "feedback.jsonl")
    width = len(log["names"])
    counts = []
    for episode in sorted(log["ended"]):
        steps = log["episodes"].get(episode, {})
        previous = np.zeros(width, dtype=np.int64)
        signals = presses = 0
        for step in range(int(log["ended"][episode])):
            entry = steps.get(step)
            h = np.zeros(width, dtype=np.int64) if entry is None else np.asarray(entry[0])
            signals += int(h.any())
            presses += int(np.count_nonzero((h != 0) & (h != previous)))
            previous = h
        counts.append({"feedback_signals": signals, "key_presses": presses})
    return counts


def until(
    effort: Sequence[dict[str, int]],
    curve: Sequence[float | None],
    threshold: float = THRESHOLD,
) -> dict[str, Any]:
    """The effort up to the first episode after which ``curve`` reaches ``threshold``.

    Args:
        effort: :func:`episode_effort`'s rows, one per teaching episode.
        curve: The policy-alone normalised return after each teaching episode.
        threshold: The normalised return to reach.

    Returns:
        ``{"episodes", "feedback_signals", "key_presses"}``: teaching episodes (1-based
        count) and the effort summed over them; all ``None`` when the curve never
        reaches the threshold.

    """
    for index, value in enumerate(curve[: len(effort)]):
        if value is not None and value >= threshold:
            done = effort[: index + 1]
            return {
                "episodes": index + 1,
                "feedback_signals": sum(e["feedback_signals"] for e in done),
                "key_presses": sum(e["key_presses"] for e in done),
            }
    return {"episodes": None, "feedback_signals": None, "key_presses": None}
