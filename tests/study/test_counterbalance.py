"""Counterbalancing: balanced Latin squares, permutations, fixed order."""

from __future__ import annotations

import itertools
from collections import Counter

import pytest

from tips_gym.study import counterbalance


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 6])
def test_williams_squares_are_balanced_for_position_and_carry_over(n: int) -> None:
    square = counterbalance.williams(n)
    assert len(square) == (n if n % 2 == 0 else 2 * n)
    for row in square:
        assert sorted(row) == list(range(n))
    for position in range(n):  # each symbol equally often at each position
        counts = Counter(row[position] for row in square)
        assert set(counts) == set(range(n)) and len(set(counts.values())) == 1
    follows = Counter((a, b) for row in square for a, b in itertools.pairwise(row))
    if n > 1:  # each ordered pair of distinct symbols equally often
        assert set(follows) == {(a, b) for a in range(n) for b in range(n) if a != b}
        assert len(set(follows.values())) == 1


def test_latin_square_orders_cycle_through_the_rows_and_depend_on_the_seed() -> None:
    names = ["teleop-action", "teleop-state", "dcoach", "tips"]
    orders = counterbalance.orders("latin-square", names, seed=3, participants=9)
    assert orders[:4] == orders[4:8] and orders[8] == orders[0]
    assert len({tuple(o) for o in orders[:4]}) == 4
    for position in range(4):
        assert sorted(o[position] for o in orders[:4]) == sorted(names)
    other = counterbalance.orders("latin-square", names, seed=4, participants=4)
    assert other != orders[:4]
    assert counterbalance.order("latin-square", names, 3, 6) == orders[6]


def test_permutations_give_every_order_once_per_cycle() -> None:
    orders = counterbalance.orders("permutations", list("abc"), seed=1, participants=7)
    assert sorted(map(tuple, orders[:6])) == sorted(itertools.permutations("abc"))
    assert orders[6] == orders[0]


def test_fixed_keeps_the_protocol_order() -> None:
    assert counterbalance.orders("fixed", ["b", "a"], seed=9, participants=2) == [
        ["b", "a"],
        ["b", "a"],
    ]


def test_bad_arguments_are_refused_with_what_is_accepted() -> None:
    with pytest.raises(ValueError, match="scheme must be one of"):
        counterbalance.rows("balanced", ["a"], 0)
    with pytest.raises(ValueError, match="distinct"):
        counterbalance.rows("fixed", ["a", "a"], 0)
    with pytest.raises(ValueError, match=">= 0"):
        counterbalance.order("fixed", ["a"], 0, -1)
