"""Paired differences over seeds: the study's way of comparing two arms.

Two arms (two methods, or one method with and without an option) run with the same
seeds; seed ``k`` of one arm meets the same env episodes and the same teacher noise
as seed ``k`` of the other, so the per-seed difference removes what the seed itself
contributes. :func:`paired_difference` gives the mean difference with a Student-t
confidence interval, and how many seeds favour each arm.

>>> d = paired_difference({0: 0.5, 1: 0.6, 2: 0.7}, {0: 0.6, 1: 0.8, 2: 0.7})
>>> round(d.mean, 3), d.n, d.better, d.worse
(0.1, 3, 2, 0)
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

__all__ = ["PairedDifference", "paired_difference"]


@dataclass(frozen=True)
class PairedDifference:
    """``b - a`` over the seeds both arms finished.

    Attributes:
        mean: Mean of the per-seed differences ``b[k] - a[k]``.
        low: Lower end of the ``confidence`` interval of the mean (NaN with one seed).
        high: Upper end.
        n: Seeds in the comparison.
        better: Seeds where ``b`` is above ``a``.
        worse: Seeds where ``b`` is below ``a``.
        confidence: The interval's level.

    """

    mean: float
    low: float
    high: float
    n: int
    better: int
    worse: int
    confidence: float = 0.95

    @property
    def excludes_zero(self) -> bool:
        """Whether the interval lies wholly on one side of 0."""
        return self.low > 0.0 or self.high < 0.0

    def __str__(self) -> str:
        level = f"{100 * self.confidence:.0f} %"
        return (
            f"{self.mean:+.3f} [{self.low:+.3f}, {self.high:+.3f}] ({level}, n={self.n}, "
            f"better on {self.better})"
        )


def paired_difference(
    a: Mapping[int, float | None],
    b: Mapping[int, float | None],
    confidence: float = 0.95,
) -> PairedDifference | None:
    """The mean of ``b[seed] - a[seed]`` with a Student-t interval; ``None`` without a pair.

    Seeds missing from one side, or whose value is ``None`` or not finite (a failed
    job), are left out of the pairs.

    Raises:
        ValueError: ``confidence`` outside (0, 1).

    """
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must lie in (0, 1), got {confidence!r}")
    diffs = [
        float(b[seed]) - float(a[seed])  # type: ignore[arg-type]
        for seed in sorted(set(a) & set(b))
        if _finite(a[seed]) and _finite(b[seed])
    ]
    if not diffs:
        return None
    n = len(diffs)
    mean = sum(diffs) / n
    if n < 2:
        low = high = math.nan
    else:
        sd = math.sqrt(sum((d - mean) ** 2 for d in diffs) / (n - 1))
        from scipy import stats  # here: scipy.stats takes 0.7 s to import, one seed needs none

        half = float(stats.t.ppf(0.5 + confidence / 2, n - 1)) * sd / math.sqrt(n)
        low, high = mean - half, mean + half
    return PairedDifference(
        mean=mean,
        low=low,
        high=high,
        n=n,
        better=sum(d > 0 for d in diffs),
        worse=sum(d < 0 for d in diffs),
        confidence=confidence,
    )


def _finite(value: float | None) -> bool:
    return value is not None and math.isfinite(float(value))
