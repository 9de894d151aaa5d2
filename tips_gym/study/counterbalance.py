"""The order in which each participant meets the conditions: counterbalancing schemes.

- ``"latin-square"``: a balanced Latin square (Williams design). Every condition takes
  every position equally often, and every condition follows every other one equally
  often, over each full set of rows: ``n`` rows for an even number of conditions,
  ``2n`` (each row and its reverse) for an odd number. Participant ``i`` gets row
  ``i mod rows``.
- ``"permutations"``: every order of the conditions once (``n!`` rows), participant
  ``i`` getting row ``i mod n!``.
- ``"fixed"``: the protocol's order for everyone (a pilot, or one condition).

The seed relabels the conditions before the rows are built (and shuffles the
permutations), so that two studies with other seeds give other, equally balanced, orders.

>>> orders("latin-square", ["a", "b", "c", "d"], seed=0, participants=4)
[['c', 'a', 'd', 'b'], ['a', 'b', 'c', 'd'], ['b', 'd', 'a', 'c'], ['d', 'c', 'b', 'a']]
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence

import numpy as np

__all__ = ["SCHEMES", "order", "orders", "rows", "williams"]

#: The counterbalancing schemes, by name.
SCHEMES = ("latin-square", "permutations", "fixed")


def williams(n: int) -> list[list[int]]:
    """The rows of a balanced Latin square of ``n`` symbols (``2n`` rows when ``n`` is odd)."""
    if n < 1:
        raise ValueError(f"a Latin square needs at least one condition, got {n}")
    first, low, high = [0], 1, n - 1
    while len(first) < n:
        first.append(low)
        low += 1
        if len(first) < n:
            first.append(high)
            high -= 1
    square = [[(symbol + shift) % n for symbol in first] for shift in range(n)]
    if n % 2:
        square += [row[::-1] for row in square]
    return square


def rows(scheme: str, conditions: Sequence[str], seed: int) -> list[list[str]]:
    """Every row of ``scheme`` for ``conditions``, in the order participants get them."""
    if scheme not in SCHEMES:
        raise ValueError(f"scheme must be one of {list(SCHEMES)}, got {scheme!r}")
    names = list(conditions)
    if len(set(names)) != len(names) or not names:
        raise ValueError(f"conditions must be distinct names, got {names}")
    rng = np.random.default_rng(seed)
    if scheme == "fixed":
        return [names]
    if scheme == "permutations":
        every = [list(p) for p in itertools.permutations(names)]
        return [every[i] for i in rng.permutation(len(every))]
    labels = [names[i] for i in rng.permutation(len(names))]
    return [[labels[symbol] for symbol in row] for row in williams(len(names))]


def order(scheme: str, conditions: Sequence[str], seed: int, index: int) -> list[str]:
    """The order of participant ``index`` (from 0)."""
    if index < 0:
        raise ValueError(f"a participant's index is >= 0, got {index}")
    every = rows(scheme, conditions, seed)
    return list(every[index % len(every)])


def orders(
    scheme: str, conditions: Sequence[str], *, seed: int, participants: int
) -> list[list[str]]:
    """The orders of participants ``0 .. participants - 1``."""
    every = rows(scheme, conditions, seed)
    return [list(every[i % len(every)]) for i in range(participants)]
