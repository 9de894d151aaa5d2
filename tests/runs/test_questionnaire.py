"""The questionnaire screen, headless (SDL's dummy driver), with posted key and mouse events."""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pygame
import pytest

from tips_gym.runs import tlx
from tips_gym.runs.questionnaire import Questionnaire, save_screenshot
from tips_gym.runs.tlx import KEYS, LikertItem

pytestmark = pytest.mark.window

SIZE = (960, 560)
ITEMS = (LikertItem("confidence", "I could show the robot what I wanted.", points=5),)
ACCENT = (90, 200, 120)


@pytest.fixture(autouse=True)
def display() -> Iterator[None]:
    """An open display of the questionnaire's size (events can only be posted to one)."""
    pygame.display.init()
    pygame.display.set_mode(SIZE)
    pygame.event.clear()
    yield
    pygame.display.quit()


def key(code: int) -> pygame.event.Event:
    return pygame.event.Event(pygame.KEYDOWN, key=code)


def click(x: float, y: float) -> pygame.event.Event:
    return pygame.event.Event(pygame.MOUSEBUTTONDOWN, pos=(round(x), round(y)), button=1)


def held(code: int) -> pygame.event.Event:
    """A key-down that :func:`posted` does not follow with a key-up: the key is held."""
    return pygame.event.Event(pygame.KEYDOWN, key=code, held=True)


def released(code: int) -> pygame.event.Event:
    return pygame.event.Event(pygame.KEYUP, key=code)


def posted(*events: pygame.event.Event) -> Callable[[], list[Any]]:
    """Post ``events`` now, each key-down a tap (a key-up follows it) unless :func:`held`;
    the hook hands them to ``ask`` and fails once they run out."""
    for event in events:
        pygame.event.post(event)
        if event.type == pygame.KEYDOWN and not getattr(event, "held", False):
            pygame.event.post(released(event.key))

    def next_events() -> list[Any]:
        found = pygame.event.get()
        if not any(e.type in (pygame.KEYDOWN, pygame.MOUSEBUTTONDOWN, pygame.QUIT) for e in found):
            raise AssertionError("ask() wanted more events than the test posted")
        return found

    return next_events


def make(
    events: Callable[[], list[Any]], trace: list[dict[str, Any]] | None = None
) -> Questionnaire:
    return Questionnaire(
        ITEMS, seed=3, events=events, trace=None if trace is None else trace.append
    )


def screens(trace: list[dict[str, Any]]) -> list[str]:
    return [e["page"] for e in trace if e["event"] == "screen"]


def bar_point(questionnaire: Questionnaire, fraction: float) -> tuple[float, float]:
    x, y, w, h = questionnaire.layout.bar
    return x + fraction * w, y + h / 2


def earlier_wins(questionnaire: Questionnaire) -> list[pygame.event.Event]:
    """Choose the subscale earlier in KEYS on every comparison, by Left/Right, 1/2 or a click."""
    events = []
    for i, page in enumerate(p for p in questionnaire.pages if p.kind == "pair"):
        side = 0 if KEYS.index(page.pair[0]) < KEYS.index(page.pair[1]) else 1
        if i % 3 == 0:
            events.append(key((pygame.K_LEFT, pygame.K_RIGHT)[side]))
        elif i % 3 == 1:
            events.append(key((pygame.K_1, pygame.K_2)[side]))
        else:
            x, y, w, h = questionnaire.layout.boxes[side]
            events.append(click(x + w / 2, y + h / 2))
    return events


def test_a_full_run_saves_the_ratings_weights_scores_and_item(tmp_path: Path) -> None:
    path, trace = tmp_path / "questionnaire.json", list[dict[str, Any]]()
    layout = Questionnaire(ITEMS, seed=3)
    ratings = [
        key(pygame.K_RETURN),  # unanswered: Enter stays on the page
        key(pygame.K_RIGHT), key(pygame.K_RIGHT), key(pygame.K_RETURN),  # mental 50, 55
        key(pygame.K_HOME), key(pygame.K_RIGHT), key(pygame.K_RIGHT), key(pygame.K_DOWN),  # 10
        key(pygame.K_LEFT), key(pygame.K_LEFT), key(pygame.K_LEFT), key(pygame.K_RETURN),  # 40
        click(*bar_point(layout, 0.3)), key(pygame.K_RETURN),  # performance 30
        key(pygame.K_END), key(pygame.K_HOME), key(pygame.K_RIGHT), key(pygame.K_RIGHT),
        key(pygame.K_LEFT), key(pygame.K_RETURN),  # effort 100, 0, 5, 10, 5
        key(pygame.K_HOME), *[key(pygame.K_RIGHT)] * 4, key(pygame.K_RETURN),  # frustration 20
    ]  # fmt: skip
    likert = [key(pygame.K_4), key(pygame.K_9), key(pygame.K_RETURN), key(pygame.K_RETURN)]
    questionnaire = make(posted(*ratings, *earlier_wins(layout), *likert), trace)

    answers = questionnaire.ask(path)

    assert answers is not None
    assert json.loads(path.read_text()) == answers
    assert answers["tlx"]["ratings"] == {
        "mental": 55,
        "physical": 10,
        "temporal": 40,
        "performance": 30,
        "effort": 5,
        "frustration": 20,
    }
    assert answers["tlx"]["weights"] == dict(zip(KEYS, (5, 4, 3, 2, 1, 0), strict=True))
    assert answers["tlx"]["raw"] == pytest.approx(160 / 6)
    # (55*5 + 10*4 + 40*3 + 30*2 + 5*1 + 20*0) / 15
    assert answers["tlx"]["weighted"] == pytest.approx(500 / 15)
    assert [tuple(c[:2]) for c in answers["tlx"]["pairs"]] == tlx.pairs(3)  # in the order shown
    assert answers["likert"] == {"confidence": 4}  # 9 is off the 5-point scale
    assert answers["complete"] is True and answers["finished"] is not None
    assert trace[0]["event"] == "window" and trace[0]["size"] == list(SIZE)
    assert screens(trace) == [p.name for p in questionnaire.pages]  # each once, none skipped
    assert all(e["screen"] == "questionnaire" for e in trace[1:])


def test_esc_midway_returns_none_and_keeps_the_answers_so_far(tmp_path: Path) -> None:
    path = tmp_path / "questionnaire.json"
    events = posted(
        key(pygame.K_RIGHT), key(pygame.K_RETURN), key(pygame.K_HOME), key(pygame.K_ESCAPE)
    )
    assert make(events).ask(path) is None
    saved = json.loads(path.read_text())
    assert saved["tlx"]["ratings"] == {"mental": 50, "physical": 0}
    assert saved["complete"] is False and saved["finished"] is None
    assert saved["tlx"]["raw"] is None and saved["tlx"]["weights"] is None
    tlx.check_answers(saved, ITEMS)


def test_closing_the_window_stops_too(tmp_path: Path) -> None:
    path = tmp_path / "questionnaire.json"
    events = posted(key(pygame.K_END), pygame.event.Event(pygame.QUIT))
    assert make(events).ask(path) is None
    assert json.loads(path.read_text())["tlx"]["ratings"] == {"mental": 100}


def test_a_second_ask_resumes_at_the_first_unanswered_page_and_completes(tmp_path: Path) -> None:
    path = tmp_path / "questionnaire.json"
    first = posted(
        key(pygame.K_RIGHT), key(pygame.K_RETURN), key(pygame.K_HOME), key(pygame.K_ESCAPE)
    )
    assert make(first).ask(path) is None
    started = json.loads(path.read_text())["started"]

    trace: list[dict[str, Any]] = []
    rest = [key(pygame.K_RIGHT), key(pygame.K_RETURN)] * 4  # temporal to frustration: 50
    rest += [key(pygame.K_RIGHT)] * 15  # every comparison: the right one
    rest += [key(pygame.K_LEFT), key(pygame.K_RETURN), key(pygame.K_RETURN)]  # confidence 3
    questionnaire = make(posted(*rest), trace)
    answers = questionnaire.ask(path)

    assert answers is not None and answers["complete"] is True
    assert screens(trace)[0] == "tlx/temporal"
    assert answers["tlx"]["ratings"] == dict(zip(KEYS, (50, 0, 50, 50, 50, 50), strict=True))
    right = [[a, b, b] for a, b in tlx.pairs(3)]
    assert answers["tlx"]["pairs"] == right
    assert answers["tlx"]["weights"] == tlx.weights(right)
    assert answers["likert"] == {"confidence": 3}
    assert answers["started"] == started
    assert json.loads(path.read_text()) == answers

    # Submitted: a third ask returns the answers without showing anything.
    assert make(posted()).ask(path) == answers


def test_up_goes_back_and_a_changed_answer_is_saved(tmp_path: Path) -> None:
    path, trace = tmp_path / "questionnaire.json", list[dict[str, Any]]()
    events = posted(
        key(pygame.K_RIGHT), key(pygame.K_RETURN),  # mental 50
        key(pygame.K_END), key(pygame.K_UP),  # physical 100, back
        key(pygame.K_LEFT), key(pygame.K_DOWN), key(pygame.K_BACKSPACE),  # mental 45, on, back
        key(pygame.K_ESCAPE),
    )  # fmt: skip
    assert make(events, trace).ask(path) is None
    assert json.loads(path.read_text())["tlx"]["ratings"] == {"mental": 45, "physical": 100}
    assert screens(trace) == [
        "tlx/mental",
        "tlx/physical",
        "tlx/mental",
        "tlx/physical",
        "tlx/mental",
    ]


def test_a_held_key_moves_a_scale_but_answers_one_comparison_and_turns_one_page(
    tmp_path: Path,
) -> None:
    """A held key repeats (so does a tap whose key-up the window reads late, after a slow
    write): on a scale it moves on, a comparison or a page it acts once per press."""
    path, trace = tmp_path / "questionnaire.json", list[dict[str, Any]]()
    ratings = [key(pygame.K_HOME), key(pygame.K_RETURN)]  # mental 0
    ratings += [*[held(pygame.K_RIGHT)] * 3, released(pygame.K_RIGHT)]  # physical 50, 55, 60
    ratings += [key(pygame.K_RETURN), key(pygame.K_UP)]  # on, back: physical again
    ratings += [*[held(pygame.K_RETURN)] * 3, released(pygame.K_RETURN)]  # on to temporal only
    ratings += [key(pygame.K_END), key(pygame.K_RETURN)] * 4  # temporal .. frustration: 100
    pairs = [held(pygame.K_LEFT), held(pygame.K_LEFT), key(pygame.K_ESCAPE)]  # one answered
    assert make(posted(*ratings, *pairs), trace).ask(path) is None

    saved = json.loads(path.read_text())
    assert saved["tlx"]["ratings"] == dict(zip(KEYS, (0, 60, 100, 100, 100, 100), strict=True))
    assert len(saved["tlx"]["pairs"]) == 1
    assert screens(trace)[-4:] == ["tlx/effort", "tlx/frustration", "pair/0", "pair/1"]
    assert screens(trace)[:5] == [
        "tlx/mental", "tlx/physical", "tlx/temporal", "tlx/physical", "tlx/temporal"
    ]  # fmt: skip


@pytest.mark.parametrize(
    ("fraction", "expected"),
    [(0.0, 0), (0.36, 35), (0.38, 40), (0.5, 50), (0.99, 100), (-0.01, 0)],
)
def test_a_click_on_the_scale_sets_the_nearest_step(
    tmp_path: Path, fraction: float, expected: int
) -> None:
    path = tmp_path / "questionnaire.json"
    questionnaire = Questionnaire(ITEMS)
    x, y = bar_point(questionnaire, fraction)
    off_the_scale = click(x, questionnaire.layout.bar[1] - 120)  # above the scale: ignored
    assert make(posted(click(x, y), off_the_scale, key(pygame.K_ESCAPE))).ask(path) is None
    assert json.loads(path.read_text())["tlx"]["ratings"] == {"mental": expected}


def test_a_click_on_a_likert_box_sets_its_point(tmp_path: Path) -> None:
    path = tmp_path / "questionnaire.json"
    box = Questionnaire(ITEMS, tlx=False).layout.points(5)[1]
    questionnaire = Questionnaire(
        ITEMS,
        tlx=False,
        events=posted(click(box[0] + 3, box[1] + 3), key(pygame.K_RETURN), key(pygame.K_RETURN)),
    )
    answers = questionnaire.ask(path)
    assert answers is not None and answers["likert"] == {"confidence": 2}
    assert answers["tlx"]["ratings"] == {} and answers["tlx"]["raw"] is None


def test_a_file_that_is_not_a_questionnaire_of_these_items_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "questionnaire.json"
    path.write_text("{")
    with pytest.raises(ValueError, match="is not JSON"):
        make(posted()).ask(path)
    answers = tlx.empty_answers()
    answers["likert"] = {"ease": 2}
    path.write_text(json.dumps(answers))
    with pytest.raises(ValueError, match=r"questionnaire.json: 'likert': unknown item 'ease'"):
        make(posted()).ask(path)


def test_bad_settings_are_refused() -> None:
    with pytest.raises(ValueError, match="nothing to ask"):
        Questionnaire(tlx=False)
    with pytest.raises(ValueError, match="ids must differ"):
        Questionnaire([*ITEMS, *ITEMS])
    with pytest.raises(ValueError, match="at least 640x420"):
        Questionnaire(size=(320, 240))
    with pytest.raises(ValueError, match="unknown key"):
        Questionnaire([{"id": "a", "text": "t", "scale": 3}])
    assert len(Questionnaire(weighting=False).pages) == 7  # six ratings and the summary


def test_screenshots_draw_a_page_with_its_answers(tmp_path: Path) -> None:
    answers = tlx.empty_answers()
    answers["tlx"]["ratings"] = {"mental": 55}
    marker = tuple(round(v) for v in bar_point(Questionnaire(), 0.55))
    shown = pygame.image.load(save_screenshot(tmp_path / "rated.png", "tlx/mental", answers))
    empty = pygame.image.load(save_screenshot(tmp_path / "empty.png", 0))
    assert shown.get_size() == SIZE
    assert tuple(shown.get_at(marker))[:3] == ACCENT
    assert tuple(empty.get_at(marker))[:3] != ACCENT
    with pytest.raises(ValueError, match="page must be 0 to 21 or one of tlx/mental"):
        save_screenshot(tmp_path / "x.png", "pair/15")
