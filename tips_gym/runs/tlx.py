"""NASA Task Load Index (TLX) and custom Likert items: definitions, checks and scores.

The TLX asks six ratings (:data:`SUBSCALES`) on a 0 to 100 scale in steps of
:data:`STEP`. Their mean is the raw TLX. The weighted TLX also asks the 15 pairwise
comparisons of the subscales ("which contributed more to your workload?"): a subscale's
weight is how often it was chosen (0 to 5, summing to 15), and the score is the
weighted mean of the ratings. :class:`LikertItem` is a custom statement rated 1 to
``points``.

The answers of one questionnaire are a plain dict, the content of ``questionnaire.json``
(:func:`empty_answers`, :func:`score`, :func:`check_answers`). Nothing here draws:
:mod:`tips_gym.runs.questionnaire` is the screen that asks.

>>> ratings = {"mental": 55, "physical": 10, "temporal": 40, "performance": 30,
...            "effort": 60, "frustration": 20}
>>> round(raw_tlx(ratings), 2)
35.83
>>> choices = [(a, b, a) for a, b in pairs(seed=0)]
>>> sum(weights(choices).values())
15
"""

from __future__ import annotations

import copy
import datetime
import itertools
import math
import random
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

__all__ = [
    "KEYS",
    "PAIRS",
    "STEP",
    "SUBSCALES",
    "Answers",
    "LikertItem",
    "Subscale",
    "check_answers",
    "check_rating",
    "empty_answers",
    "pairs",
    "raw_tlx",
    "score",
    "weighted_tlx",
    "weights",
]

#: The content of ``questionnaire.json``: see :func:`empty_answers` for its keys.
Answers = dict[str, Any]

STEP = 5
PAIRS = 15
_ID = re.compile(r"[a-z0-9_]+")
_ANSWER_KEYS = ("complete", "tlx", "likert", "started", "finished")
_TLX_KEYS = ("ratings", "pairs", "weights", "raw", "weighted")


@dataclass(frozen=True)
class Subscale:
    """One TLX subscale: its key, title, question and the words at both ends of its scale."""

    key: str
    title: str
    question: str
    low: str
    high: str


SUBSCALES: tuple[Subscale, ...] = (
    Subscale(
        "mental",
        "Mental demand",
        "How much thinking, deciding and remembering did the task ask of you?",
        "very low",
        "very high",
    ),
    Subscale(
        "physical",
        "Physical demand",
        "How much physical activity (pressing keys, moving, holding still) did it take?",
        "very low",
        "very high",
    ),
    Subscale(
        "temporal",
        "Temporal demand",
        "How hurried or rushed did the pace of the task make you feel?",
        "very low",
        "very high",
    ),
    Subscale(
        "performance",
        "Performance",
        "How well did you manage to do what you were asked to do?",
        "perfect",
        "failure",
    ),
    Subscale(
        "effort",
        "Effort",
        "How hard did you have to work to reach the level of performance you reached?",
        "very low",
        "very high",
    ),
    Subscale(
        "frustration",
        "Frustration",
        "How irritated, stressed or annoyed did you feel during the task?",
        "very low",
        "very high",
    ),
)
KEYS: tuple[str, ...] = tuple(s.key for s in SUBSCALES)


@dataclass(frozen=True)
class LikertItem:
    """A custom statement rated on a scale of 1 to ``points``.

    Args:
        id: The answer's key in ``questionnaire.json``: lower-case letters, digits, ``_``.
        text: The statement or question shown.
        points: How many points the scale has (2 to 11).
        anchors: The words at the low and the high end of the scale.

    Example:
        >>> LikertItem.from_dict({"id": "confidence", "text": "I trust the robot."}).points
        7

    """

    id: str
    text: str
    points: int = 7
    anchors: tuple[str, str] = ("strongly disagree", "strongly agree")

    def __post_init__(self) -> None:
        if not (isinstance(self.id, str) and _ID.fullmatch(self.id)):
            raise ValueError(
                f"a Likert item's id must be lower-case letters, digits and _, got {self.id!r}"
            )
        if not (isinstance(self.text, str) and self.text.strip()):
            raise ValueError(f"Likert item {self.id!r} needs a text, got {self.text!r}")
        points = self.points
        if isinstance(points, bool) or not isinstance(points, int) or not 2 <= points <= 11:
            raise ValueError(
                f"Likert item {self.id!r}: points must be an integer 2 to 11, got {points!r}"
            )
        anchors = self.anchors
        if not (
            isinstance(anchors, Sequence)
            and not isinstance(anchors, str)
            and len(anchors) == 2
            and all(isinstance(a, str) and a.strip() for a in anchors)
        ):
            raise ValueError(
                f"Likert item {self.id!r}: anchors must be two words (low end, high end), "
                f"got {anchors!r}"
            )
        object.__setattr__(self, "anchors", (anchors[0], anchors[1]))

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> LikertItem:
        """The item a protocol file describes, e.g. ``{"id": ..., "text": ...}``.

        Raises:
            ValueError: For a missing or unknown key, or a value :class:`LikertItem` refuses.

        """
        if not isinstance(data, Mapping):
            raise ValueError(f"a Likert item must be a table of keys, got {data!r}")
        accepted = ("id", "text", "points", "anchors")
        unknown = sorted(set(data) - set(accepted))
        if unknown:
            raise ValueError(
                f"unknown key(s) {', '.join(map(repr, unknown))} in Likert item "
                f"{data.get('id', '?')!r}; accepted: {', '.join(accepted)}"
            )
        missing = [k for k in ("id", "text") if k not in data]
        if missing:
            raise ValueError(
                f"a Likert item needs {' and '.join(map(repr, missing))}; got {dict(data)!r}"
            )
        return cls(**data)


def check_rating(key: str, value: Any) -> int:
    """``value`` as a TLX rating of subscale ``key``: an integer 0 to 100 in steps of 5.

    Raises:
        ValueError: For an unknown subscale or a value off the scale.

    """
    if key not in KEYS:
        raise ValueError(f"unknown TLX subscale {key!r}; the subscales are {', '.join(KEYS)}")
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= 100:
        raise ValueError(f"TLX rating {key!r} must be an integer 0 to 100, got {value!r}")
    if value % STEP:
        raise ValueError(f"TLX rating {key!r} must be a multiple of {STEP}, got {value!r}")
    return value


def _check_ratings(ratings: Mapping[str, Any]) -> dict[str, int]:
    missing = [k for k in KEYS if k not in ratings]
    if missing:
        raise ValueError(f"TLX ratings lack {', '.join(missing)}; all six are needed")
    extra = sorted(set(ratings) - set(KEYS))
    if extra:
        raise ValueError(f"unknown TLX subscale(s) {', '.join(extra)}; known: {', '.join(KEYS)}")
    return {k: check_rating(k, ratings[k]) for k in KEYS}


def raw_tlx(ratings: Mapping[str, int]) -> float:
    """The raw TLX: the mean of the six ratings (0 to 100).

    Raises:
        ValueError: When a rating is missing, unknown or off the scale.

    """
    return sum(_check_ratings(ratings).values()) / len(KEYS)


def pairs(seed: int) -> list[tuple[str, str]]:
    """The 15 pairs of subscales in a seeded random order, each side seeded too.

    Every unordered pair of :data:`KEYS` occurs once, as ``(left, right)``.
    """
    if isinstance(seed, bool) or not isinstance(seed, int):
        raise TypeError(f"seed must be an integer, got {seed!r}")
    rng = random.Random(seed)
    out = list(itertools.combinations(KEYS, 2))
    rng.shuffle(out)
    return [(b, a) if rng.random() < 0.5 else (a, b) for a, b in out]


def _check_choice(choice: Any) -> tuple[str, str, str]:
    """One comparison ``(a, b, chosen)``: two different subscales and one of them."""
    if isinstance(choice, str) or not isinstance(choice, Sequence) or len(choice) != 3:
        raise ValueError(f"a pairwise choice must be [a, b, chosen], got {choice!r}")
    a, b, chosen = choice
    if a not in KEYS or b not in KEYS or a == b:
        raise ValueError(
            f"a pairwise choice compares two different subscales of {', '.join(KEYS)}, "
            f"got {choice!r}"
        )
    if chosen not in (a, b):
        raise ValueError(f"the chosen subscale must be {a!r} or {b!r}, got {chosen!r}")
    return a, b, chosen


def _check_choices(choices: Sequence[Any]) -> list[tuple[str, str, str]]:
    """Pairwise choices, each pair at most once (any number up to 15)."""
    if isinstance(choices, str) or not isinstance(choices, Sequence):
        raise ValueError(f"pairwise choices must be a list of [a, b, chosen], got {choices!r}")
    checked, seen = [], set()
    for choice in choices:
        a, b, chosen = _check_choice(choice)
        if frozenset((a, b)) in seen:
            raise ValueError(f"the pair {a!r}/{b!r} is compared twice; each pair counts once")
        seen.add(frozenset((a, b)))
        checked.append((a, b, chosen))
    return checked


def weights(choices: Sequence[Sequence[str]]) -> dict[str, int]:
    """How often each subscale was chosen in the 15 comparisons (sums to 15).

    Args:
        choices: ``(a, b, chosen)`` for each of the 15 pairs, each pair once.

    Raises:
        ValueError: For a malformed choice, a pair twice, or other than 15 choices.

    """
    checked = _check_choices(choices)
    if len(checked) != PAIRS:
        raise ValueError(f"the weights need all {PAIRS} pairwise choices, got {len(checked)}")
    counts = dict.fromkeys(KEYS, 0)
    for _, _, chosen in checked:
        counts[chosen] += 1
    return counts


def weighted_tlx(ratings: Mapping[str, int], weights: Mapping[str, int]) -> float:
    """The weighted TLX: the sum of rating times weight over 15 (0 to 100).

    Args:
        ratings: The six ratings.
        weights: Each subscale's count of choices (0 to 5; a missing one counts 0),
            summing to 15, as :func:`weights` returns.

    Raises:
        ValueError: For bad ratings or weights.

    """
    checked = _check_ratings(ratings)
    extra = sorted(set(weights) - set(KEYS))
    if extra:
        raise ValueError(f"weights of unknown subscale(s) {', '.join(extra)}")
    for key, weight in weights.items():
        if isinstance(weight, bool) or not isinstance(weight, int) or not 0 <= weight <= 5:
            raise ValueError(f"the weight of {key!r} must be an integer 0 to 5, got {weight!r}")
    total = sum(weights.values())
    if total != PAIRS:
        raise ValueError(f"the weights must sum to {PAIRS} (one per pair), got {total}")
    return sum(checked[k] * weights.get(k, 0) for k in KEYS) / PAIRS


def _now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")


def empty_answers(started: str | None = None) -> Answers:
    """The answers of a questionnaire that nobody has answered yet.

    Args:
        started: When it started (ISO 8601); now when ``None``.

    Example:
        >>> answers = empty_answers("2026-12-18T18:00:00+00:00")
        >>> answers["complete"], answers["tlx"]["ratings"], answers["finished"]
        (False, {}, None)

    """
    return {
        "complete": False,
        "tlx": {"ratings": {}, "pairs": [], "weights": None, "raw": None, "weighted": None},
        "likert": {},
        "started": started if started is not None else _now(),
        "finished": None,
    }


def score(
    answers: Answers,
    items: Sequence[LikertItem] = (),
    *,
    tlx: bool = True,
    weighting: bool = True,
) -> Answers:
    """A copy of ``answers`` with the scores and ``complete`` filled in.

    ``raw`` once all six ratings are there, ``weights`` once all 15 pairs are,
    ``weighted`` once both are; ``complete`` when everything asked is answered (the TLX
    when ``tlx``, its pairs too when ``weighting``, and every item). Ratings, pairs and
    Likert answers keep their values, in the order of :data:`KEYS` and ``items``.
    """
    out = copy.deepcopy(answers)
    part = out["tlx"]
    ratings = part["ratings"]
    part["ratings"] = {k: ratings[k] for k in KEYS if k in ratings}
    rated = len(part["ratings"]) == len(KEYS)
    compared = len(part["pairs"]) == PAIRS
    part["raw"] = raw_tlx(part["ratings"]) if rated else None
    part["weights"] = weights(part["pairs"]) if compared else None
    part["weighted"] = (
        weighted_tlx(part["ratings"], part["weights"]) if rated and compared else None
    )
    order = [item.id for item in items]
    likert = out["likert"]
    out["likert"] = {
        **{k: likert[k] for k in order if k in likert},
        **{k: v for k, v in likert.items() if k not in order},
    }
    out["complete"] = (
        (rated or not tlx)
        and (compared or not (tlx and weighting))
        and all(k in likert for k in order)
    )
    return out


def check_answers(
    data: Any, items: Sequence[LikertItem] | None = None, *, source: str = "questionnaire"
) -> Answers:
    """``data`` (a read ``questionnaire.json``) checked: keys, values and scores.

    Args:
        data: The parsed file.
        items: The Likert items asked: answers must be theirs and on their scale. When
            ``None``, any item id with an integer answer of 1 or more passes.
        source: What the messages call the answers (the file's path).

    Raises:
        ValueError: Saying what is wrong, where, and what is accepted.

    """
    _check_keys(data, _ANSWER_KEYS, source)
    if not isinstance(data["complete"], bool):
        raise ValueError(f"{source}: 'complete' must be true or false, got {data['complete']!r}")
    for key in ("started", "finished"):
        _check_time(data[key], f"{source}: {key!r}", optional=key == "finished")
    _check_tlx(data["tlx"], f"{source}: 'tlx'")
    _check_likert(data["likert"], items, f"{source}: 'likert'")
    return data


def _check_keys(data: Any, keys: Sequence[str], where: str) -> None:
    if not isinstance(data, dict):
        raise ValueError(f"{where} must be a JSON object with keys {', '.join(keys)}")
    missing = [k for k in keys if k not in data]
    unknown = sorted(set(data) - set(keys))
    if missing or unknown:
        raise ValueError(
            f"{where}: missing {missing or 'nothing'}, unknown {unknown or 'nothing'}; "
            f"the keys are {', '.join(keys)}"
        )


def _check_time(value: Any, where: str, *, optional: bool) -> None:
    if value is None and optional:
        return
    try:
        datetime.datetime.fromisoformat(value)
    except (TypeError, ValueError):
        raise ValueError(f"{where} must be an ISO 8601 time, got {value!r}") from None


def _check_tlx(part: Any, where: str) -> None:
    _check_keys(part, _TLX_KEYS, where)
    ratings = part["ratings"]
    if not isinstance(ratings, dict):
        raise ValueError(f"{where}.ratings must be an object of subscale: rating")
    try:
        for key, value in ratings.items():
            check_rating(key, value)
        choices = _check_choices(part["pairs"])
    except ValueError as exc:
        raise ValueError(f"{where}: {exc}") from None
    rated = len(ratings) == len(KEYS)
    counts = weights(choices) if len(choices) == PAIRS else None
    expected = {
        "weights": counts,
        "raw": raw_tlx(ratings) if rated else None,
        "weighted": weighted_tlx(ratings, counts) if rated and counts else None,
    }
    for key, value in expected.items():
        if not _same(part[key], value):
            raise ValueError(
                f"{where}.{key} is {part[key]!r} but the ratings and pairs give {value!r}"
            )


def _same(value: Any, expected: Any) -> bool:
    if isinstance(expected, float):
        return isinstance(value, int | float) and math.isclose(value, expected, abs_tol=1e-6)
    return bool(value == expected)


def _check_likert(likert: Any, items: Sequence[LikertItem] | None, where: str) -> None:
    if not isinstance(likert, dict):
        raise ValueError(f"{where} must be an object of item id: answer")
    scales = {item.id: item.points for item in items} if items is not None else None
    for key, value in likert.items():
        if scales is not None and key not in scales:
            raise ValueError(
                f"{where}: unknown item {key!r}; the items are {', '.join(scales) or 'none'}"
            )
        top = scales[key] if scales is not None else math.inf
        if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= top:
            scale = f"1 to {top}" if scales is not None else "1 or more"
            raise ValueError(f"{where}: {key!r} must be an integer {scale}, got {value!r}")
