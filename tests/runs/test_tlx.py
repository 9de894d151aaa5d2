"""The NASA-TLX and Likert definitions and scores (no window)."""

from __future__ import annotations

import itertools
from typing import Any

import pytest

from tips_gym.runs import tlx
from tips_gym.runs.tlx import KEYS, LikertItem

# The layout file's example: raw TLX 215 / 6.
RATINGS = {
    "mental": 55,
    "physical": 10,
    "temporal": 40,
    "performance": 30,
    "effort": 60,
    "frustration": 20,
}


def earlier_wins(seed: int = 0) -> list[list[str]]:
    """Each comparison won by the subscale earlier in KEYS: weights 5, 4, 3, 2, 1, 0."""
    return [[a, b, min(a, b, key=KEYS.index)] for a, b in tlx.pairs(seed)]


def test_the_subscales_are_the_six_of_the_tlx_in_order_with_performance_reversed() -> None:
    assert KEYS == ("mental", "physical", "temporal", "performance", "effort", "frustration")
    performance = tlx.SUBSCALES[3]
    assert (performance.low, performance.high) == ("perfect", "failure")
    assert all(s.question.endswith("?") and s.low != s.high for s in tlx.SUBSCALES)
    assert tlx.STEP == 5


def test_raw_tlx_is_the_mean_of_the_six_ratings() -> None:
    assert tlx.raw_tlx(RATINGS) == pytest.approx(215 / 6)
    assert tlx.raw_tlx(dict.fromkeys(KEYS, 100)) == 100.0
    with pytest.raises(ValueError, match="lack frustration"):
        tlx.raw_tlx({k: v for k, v in RATINGS.items() if k != "frustration"})
    with pytest.raises(ValueError, match="unknown TLX subscale"):
        tlx.raw_tlx({**RATINGS, "boredom": 5})


def test_weights_count_the_choices_and_the_weighted_tlx_uses_them() -> None:
    weights = tlx.weights(earlier_wins())
    assert weights == {
        "mental": 5,
        "physical": 4,
        "temporal": 3,
        "performance": 2,
        "effort": 1,
        "frustration": 0,
    }
    assert sum(weights.values()) == 15
    # (55*5 + 10*4 + 40*3 + 30*2 + 60*1 + 20*0) / 15
    assert tlx.weighted_tlx(RATINGS, weights) == pytest.approx(555 / 15)
    equal = dict.fromkeys(KEYS, 0) | {"mental": 5, "effort": 5, "frustration": 5}
    assert tlx.weighted_tlx(RATINGS, equal) == pytest.approx((55 + 60 + 20) / 3)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda c: c[:14], "all 15 pairwise choices, got 14"),
        (lambda c: [*c[:14], c[0]], "compared twice"),
        (
            lambda c: [[c[0][0], c[0][1], "effort" if "effort" not in c[0] else "mental"], *c[1:]],
            "chosen subscale must be",
        ),
        (lambda c: [["mental", "mental", "mental"], *c[1:]], "two different subscales"),
        (lambda c: [["mental", "boredom", "mental"], *c[1:]], "two different subscales"),
        (lambda c: [c[0][:2], *c[1:]], r"must be \[a, b, chosen\]"),
    ],
)
def test_weights_refuse_choices_that_are_not_each_pair_once(change: Any, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        tlx.weights(change(earlier_wins()))


def test_the_weighted_tlx_refuses_weights_that_do_not_sum_to_15() -> None:
    with pytest.raises(ValueError, match="sum to 15"):
        tlx.weighted_tlx(RATINGS, dict.fromkeys(KEYS, 2))
    with pytest.raises(ValueError, match="integer 0 to 5, got 6"):
        tlx.weighted_tlx(RATINGS, {"mental": 6, "physical": 5, "temporal": 4})
    with pytest.raises(ValueError, match="unknown subscale"):
        tlx.weighted_tlx(RATINGS, {"boredom": 15})


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("mental", 101, "integer 0 to 100, got 101"),
        ("mental", -5, "integer 0 to 100"),
        ("mental", 52, "multiple of 5, got 52"),
        ("mental", 50.0, "integer 0 to 100, got 50.0"),
        ("mental", True, "integer 0 to 100, got True"),
        ("boredom", 50, "unknown TLX subscale 'boredom'; the subscales are mental"),
    ],
)
def test_ratings_off_the_scale_are_refused(key: str, value: Any, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        tlx.check_rating(key, value)


def test_ratings_on_the_scale_pass() -> None:
    assert [tlx.check_rating("effort", v) for v in (0, 5, 100)] == [0, 5, 100]


def test_pairs_are_seeded_and_cover_every_pair_once_on_both_sides() -> None:
    first = tlx.pairs(0)
    assert first == tlx.pairs(0)
    assert len(first) == 15
    assert {frozenset(p) for p in first} == {frozenset(p) for p in itertools.combinations(KEYS, 2)}
    orders = {tuple(tlx.pairs(seed)) for seed in range(20)}
    assert len(orders) == 20  # the seed changes the order
    in_key_order = [KEYS.index(a) < KEYS.index(b) for seed in range(5) for a, b in tlx.pairs(seed)]
    assert any(in_key_order) and not all(in_key_order)  # either subscale can be on the left
    with pytest.raises(TypeError, match="seed must be an integer"):
        tlx.pairs("0")  # type: ignore[arg-type]


def test_likert_items_come_from_dicts_with_defaults() -> None:
    item = LikertItem.from_dict({"id": "trust_2", "text": "I trusted it."})
    assert (item.points, item.anchors) == (7, ("strongly disagree", "strongly agree"))
    item = LikertItem.from_dict(
        {"id": "ease", "text": "Easy.", "points": 5, "anchors": ["no", "yes"]}
    )
    assert (item.points, item.anchors) == (5, ("no", "yes"))


@pytest.mark.parametrize(
    ("data", "message"),
    [
        (
            {"id": "a", "text": "t", "scale": 5},
            r"key\(s\) 'scale'.*accepted: id, text, points, anchors",
        ),
        ({"text": "t"}, "needs 'id'"),
        ({"id": "a"}, "needs 'text'"),
        ({"id": "Trust", "text": "t"}, "lower-case letters, digits and _, got 'Trust'"),
        ({"id": "a b", "text": "t"}, "lower-case letters"),
        ({"id": "a", "text": " "}, "needs a text"),
        ({"id": "a", "text": "t", "points": 1}, "points must be an integer 2 to 11, got 1"),
        ({"id": "a", "text": "t", "points": 12}, "2 to 11, got 12"),
        ({"id": "a", "text": "t", "points": True}, "2 to 11, got True"),
        ({"id": "a", "text": "t", "anchors": ["only"]}, "anchors must be two words"),
        ({"id": "a", "text": "t", "anchors": "ab"}, "anchors must be two words"),
        (["id", "a"], "must be a table of keys"),
    ],
)
def test_likert_items_that_are_wrong_are_refused_saying_why(data: Any, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        LikertItem.from_dict(data)


def full_answers(items: tuple[LikertItem, ...] = ()) -> dict[str, Any]:
    answers = tlx.empty_answers("2026-12-18T18:00:00+00:00")
    answers["tlx"]["ratings"] = dict(RATINGS)
    answers["tlx"]["pairs"] = earlier_wins()
    answers["likert"] = {item.id: 1 for item in items}
    return tlx.score(answers, items)


def test_score_fills_the_scores_only_when_everything_they_need_is_answered() -> None:
    items = (LikertItem("trust", "I trusted it.", points=5),)
    empty = tlx.score(tlx.empty_answers(), items)
    assert empty["complete"] is False
    assert (empty["tlx"]["raw"], empty["tlx"]["weights"], empty["tlx"]["weighted"]) == (None,) * 3

    rated = tlx.empty_answers()
    rated["tlx"]["ratings"] = dict(reversed(RATINGS.items()))
    rated = tlx.score(rated, items)
    assert list(rated["tlx"]["ratings"]) == list(KEYS)  # in the subscales' order
    assert rated["tlx"]["raw"] == pytest.approx(215 / 6)
    assert rated["tlx"]["weighted"] is None and rated["complete"] is False
    assert tlx.score(rated, items, weighting=False)["complete"] is False  # the item is missing

    full = full_answers(items)
    assert full["complete"] is True
    assert full["tlx"]["weights"]["mental"] == 5
    assert full["tlx"]["weighted"] == pytest.approx(37.0)
    assert tlx.score(full, (*items, LikertItem("ease", "Easy.")))["complete"] is False


def test_score_without_the_tlx_only_needs_the_items() -> None:
    items = (LikertItem("trust", "I trusted it."),)
    answers = tlx.empty_answers()
    answers["likert"] = {"trust": 7}
    assert tlx.score(answers, items, tlx=False)["complete"] is True
    assert tlx.score(answers, items)["complete"] is False


def test_check_answers_accepts_what_score_writes() -> None:
    items = (LikertItem("trust", "I trusted it.", points=5),)
    answers = full_answers(items)
    assert tlx.check_answers(answers, items) is answers
    assert tlx.check_answers(tlx.score(tlx.empty_answers())) is not None


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda a: a.pop("likert"), r"P01/questionnaire.json: missing \['likert'\]"),
        (lambda a: a.update(extra=1), r"unknown \['extra'\]"),
        (
            lambda a: a["tlx"]["ratings"].update(mental=52),
            "'tlx': TLX rating 'mental' must be a multiple",
        ),
        (lambda a: a["tlx"].update(raw=40.0), r"'tlx'.raw is 40.0 but .* give 35.8"),
        (lambda a: a["tlx"]["weights"].update(mental=4), "'tlx'.weights is"),
        (lambda a: a["tlx"]["pairs"].pop(), "'tlx'.weights is .* give None"),
        (lambda a: a["tlx"]["pairs"].append(a["tlx"]["pairs"][0]), "compared twice"),
        (lambda a: a["likert"].update(trust=6), "'trust' must be an integer 1 to 5, got 6"),
        (lambda a: a["likert"].update(ease=1), "unknown item 'ease'; the items are trust"),
        (lambda a: a.update(complete="yes"), "'complete' must be true or false"),
        (lambda a: a.update(started="yesterday"), "'started' must be an ISO 8601 time"),
    ],
)
def test_check_answers_refuses_files_that_are_wrong_saying_where(change: Any, message: str) -> None:
    items = (LikertItem("trust", "I trusted it.", points=5),)
    answers = full_answers(items)
    change(answers)
    with pytest.raises(ValueError, match=message):
        tlx.check_answers(answers, items, source="P01/questionnaire.json")


def test_check_answers_without_items_accepts_any_item_answer_of_one_or_more() -> None:
    answers = full_answers()
    answers["likert"] = {"anything": 9}
    assert tlx.check_answers(answers)["likert"] == {"anything": 9}
    answers["likert"] = {"anything": 0}
    with pytest.raises(ValueError, match="integer 1 or more, got 0"):
        tlx.check_answers(answers)
