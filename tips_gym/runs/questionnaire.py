"""The questionnaire screen: the NASA-TLX ratings, their pairwise comparisons, Likert items.

:meth:`Questionnaire.ask` shows one question a page in a pygame window: the six TLX
ratings (:data:`~tips_gym.runs.tlx.SUBSCALES`), then the 15 comparisons of the weighted
TLX, then the custom :class:`~tips_gym.runs.tlx.LikertItem` items, then a summary where
Enter submits. Every answer is written at once to ``questionnaire.json``
(atomically), so a questionnaire that is stopped (Esc, the window closed, a crash)
resumes where it was.

Keys: Left/Right change the rating by one step (the first press sets the middle),
Home/End set the ends, a click on the scale sets the nearest step (on a Likert item,
the keys 1 to 9 too); Enter or Down goes on once the page is answered, Up or Backspace
goes back. On a comparison Left or 1, Right or 2 (or a click on a box) chooses and goes
on. Esc or closing the window stops; what was answered is kept.

Given a :class:`~tips_gym.runs.screens.Display` (a web page), the same pages are drawn
on its surface and answered with its events: the answers file is the same.
"""

from __future__ import annotations

import datetime
import functools
import json
import math
import os
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from tips_gym.core.atomic import atomic_file, write_json
from tips_gym.runs.screens import Display
from tips_gym.runs.tlx import (
    PAIRS,
    STEP,
    SUBSCALES,
    Answers,
    LikertItem,
    check_answers,
    empty_answers,
    pairs,
    score,
)
from tips_gym.runs.window import PALETTE

if TYPE_CHECKING:
    import pygame

__all__ = ["KEYS", "REPEAT", "SCREEN", "Layout", "Page", "Questionnaire", "save_screenshot"]

#: The ``screen`` of the trace entries a questionnaire writes.
SCREEN = "questionnaire"
#: The keys a questionnaire reads (pygame's names).
KEYS = (
    "left", "right", "up", "down", "home", "end", "return", "enter", "backspace", "escape",
    *(str(n) for n in range(1, 10)), *(f"keypad {n}" for n in range(1, 10)),
)  # fmt: skip
#: How a held key repeats on the questionnaire: after 400 ms, then every 50 ms (the
#: ``delay`` and ``interval`` of ``pygame.key.set_repeat``).
REPEAT = (400, 50)
Rect = tuple[int, int, int, int]

_BACKGROUND, _TEXT, _DIM, _ACCENT, _WARN = PALETTE  # the teaching window's colours
_BAR, _BOX = (70, 74, 84), (36, 39, 46)
_MARGIN = 70
_SUBSCALES = {s.key: s for s in SUBSCALES}
_STOP = "Esc: stop (answers are kept)"


@dataclass(frozen=True)
class Page:
    """One page of a questionnaire.

    Attributes:
        kind: ``rating`` (a TLX subscale), ``pair`` (a comparison), ``likert`` or
            ``summary``.
        name: ``tlx/<subscale>``, ``pair/<0..14>``, ``likert/<item id>`` or ``summary``.
        key: The subscale key or the item id (empty otherwise).
        pair: The compared subscales, left and right (a comparison only).

    """

    kind: str
    name: str
    key: str = ""
    pair: tuple[str, str] = ("", "")


@dataclass(frozen=True)
class Layout:
    """Where the controls of a page lie in a window of ``size``: ``(x, y, width, height)``."""

    size: tuple[int, int]

    @property
    def bar(self) -> Rect:
        """The 0 to 100 scale of a TLX rating."""
        width, height = self.size
        return (_MARGIN + 30, int(height * 0.56), width - 2 * (_MARGIN + 30), 14)

    @property
    def boxes(self) -> tuple[Rect, Rect]:
        """The left and the right box of a comparison."""
        width, height = self.size
        box, tall = (width - 2 * _MARGIN - 40) // 2, min(220, height - 270)
        top = 160
        return (_MARGIN, top, box, tall), (width - _MARGIN - box, top, box, tall)

    def points(self, n: int) -> list[Rect]:
        """The boxes of a Likert scale of ``n`` points, left to right."""
        width, height = self.size
        gap = 12
        side = min(64, (width - 2 * _MARGIN) // n - gap)
        left = (width - n * side - (n - 1) * gap) // 2
        return [(left + i * (side + gap), int(height * 0.5), side, side) for i in range(n)]

    def rating_at(self, pos: Sequence[int]) -> int | None:
        """The step of the scale nearest a click at ``pos``; None off the scale."""
        x, y, w, h = self.bar
        if not (x - 20 <= pos[0] <= x + w + 20 and y - 30 <= pos[1] <= y + h + 30):
            return None
        steps = 100 // STEP
        nearest = math.floor((pos[0] - x) / w * steps + 0.5)
        return min(max(nearest, 0), steps) * STEP

    def box_at(self, pos: Sequence[int]) -> int | None:
        """0 for a click in the left box of a comparison, 1 in the right one, else None."""
        return next((i for i, box in enumerate(self.boxes) if _inside(box, pos)), None)

    def point_at(self, pos: Sequence[int], n: int) -> int | None:
        """The point (1 to ``n``) of a Likert scale clicked at ``pos``, else None."""
        boxes = self.points(n)
        return next((i + 1 for i, box in enumerate(boxes) if _inside(box, pos, 6)), None)


def _inside(rect: Rect, pos: Sequence[int], pad: int = 0) -> bool:
    x, y, w, h = rect
    return x - pad <= pos[0] < x + w + pad and y - pad <= pos[1] < y + h + pad


def _wait_for_events() -> list[Any]:
    """The next events of pygame: waits up to a quarter second for the first."""
    import pygame

    return [pygame.event.wait(250), *pygame.event.get()]


def _now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")


class Questionnaire:
    """A pygame screen that asks the NASA-TLX and Likert items, saving every answer.

    Args:
        items: The custom Likert items, asked after the TLX (dicts as for
            :meth:`LikertItem.from_dict` too).
        tlx: Ask the six TLX ratings.
        weighting: Ask the 15 pairwise comparisons too (the weighted TLX).
        seed: Seeds the order and sides of the comparisons.
        size: Window size in pixels (at least 640x420).
        title: Window title and the heading of every page.
        trace: Gets a dict for each page shown (``{"event": "screen", "screen":
            "questionnaire", "page": name, "index": i}``) and one when the window
            opens (``{"event": "window", "id": ..., "size": [w, h]}``).
        events: Returns pygame's next events (tests script them); waits for them by
            default.
        display: Where the pages are shown (``None``: pygame's window); its events are
            the questionnaire's unless ``events`` is given.

    Example:
        >>> items = [LikertItem("confidence", "I could show the robot what I wanted.")]
        >>> questionnaire = Questionnaire(items)
        >>> [p.name for p in questionnaire.pages[:2]], questionnaire.pages[-2].name
        (['tlx/mental', 'tlx/physical'], 'likert/confidence')
        >>> len(questionnaire.pages)  # 6 ratings, 15 comparisons, 1 item, the summary
        23

    """

    def __init__(
        self,
        items: Sequence[LikertItem | Mapping[str, Any]] = (),
        *,
        tlx: bool = True,
        weighting: bool = True,
        seed: int = 0,
        size: tuple[int, int] = (960, 560),
        title: str = "Questionnaire",
        trace: Callable[[dict[str, Any]], None] | None = None,
        events: Callable[[], Iterable[Any]] | None = None,
        display: Display | None = None,
    ) -> None:
        self.items = tuple(_item(i) for i in items)
        ids = [item.id for item in self.items]
        if len(set(ids)) != len(ids):
            raise ValueError(f"Likert item ids must differ, got {ids}")
        if not tlx and not self.items:
            raise ValueError("nothing to ask: tlx=False and no Likert items")
        width, height = size
        if width < 640 or height < 420:
            raise ValueError(f"the questionnaire's size must be at least 640x420, got {size}")
        self.tlx, self.weighting = bool(tlx), bool(tlx and weighting)
        self.size = (int(width), int(height))
        self.title = title
        self.layout = Layout(self.size)
        self.pages = self._make_pages(seed)
        self._order = {frozenset(p.pair): i for i, p in enumerate(self.pages) if p.kind == "pair"}
        self._trace = trace
        self._display = display
        shown = _wait_for_events if display is None else functools.partial(display.events, 0.25)
        self._events = events or shown
        self._fonts: dict[int, Any] = {}
        self._answers: Answers = empty_answers()
        self._index = 0
        self._path = Path()
        self._surface: Any = None
        self._held: set[int] = set()  # keys pressed and not yet released

    def _make_pages(self, seed: int) -> list[Page]:
        pages = [Page("rating", f"tlx/{s.key}", s.key) for s in SUBSCALES if self.tlx]
        if self.weighting:
            pages += [Page("pair", f"pair/{i}", pair=p) for i, p in enumerate(pairs(seed))]
        pages += [Page("likert", f"likert/{item.id}", item.id) for item in self.items]
        return [*pages, Page("summary", "summary")]

    # ------------------------------------------------------------------ asking
    def ask(self, path: str | os.PathLike[str]) -> Answers | None:
        """Ask in a window, saving each answer to ``path``; the answers when submitted.

        An existing file at ``path`` is resumed: its answers are filled in and the first
        unanswered page is shown (a submitted one is returned as it is, no window shown).

        Returns:
            The answers (as in ``questionnaire.json``), or None when stopped (Esc, the
            window closed) before submitting; the answers so far are in the file.

        Raises:
            ValueError: When the file at ``path`` is not a questionnaire of these items.

        """
        path = Path(path)
        answers = self._load(path)
        if answers["complete"] and answers["finished"] is not None:
            return answers
        self._path, self._answers = path, answers
        self._save()
        owner = self._open()
        try:
            self._index, self._held = -1, set()
            self._go(self._first_unanswered())
            submitted = self._loop()
        finally:
            self._close(owner)
        return self._answers if submitted else None

    def _load(self, path: Path) -> Answers:
        if not path.exists():
            return empty_answers()
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except json.JSONDecodeError as exc:
            raise ValueError(
                f"{path} is not JSON ({exc}); move it away to ask the questionnaire afresh"
            ) from None
        answers = self._score(check_answers(data, self.items, source=str(path)))
        if not answers["complete"]:
            answers["finished"] = None
        return answers

    def _score(self, answers: Answers) -> Answers:
        return score(answers, self.items, tlx=self.tlx, weighting=self.weighting)

    def _save(self) -> None:
        self._answers = self._score(self._answers)
        write_json(self._path, self._answers)

    def _open(self) -> bool:
        """Open the window, or take over the one open at this size; True when opened."""
        if self._display is not None:
            self._surface = self._display.surface(self.size)
            self._repeat = self._display.set_repeat(*REPEAT)
            return False
        os.environ.setdefault("SDL_FRAMEBUFFER_ACCELERATION", "0")  # see runs/window.py
        import pygame

        pygame.display.init()
        pygame.font.init()
        surface = pygame.display.get_surface()
        owner = surface is None
        if surface is None or surface.get_size() != self.size:
            surface = pygame.display.set_mode(self.size)
            pygame.display.set_caption(self.title)
        self._surface = surface
        self._repeat = pygame.key.get_repeat()
        pygame.key.set_repeat(*REPEAT)
        window = pygame.display.get_wm_info().get("window")
        self._emit({"event": "window", "id": window, "size": list(self.size)})
        return owner

    def _close(self, owner: bool) -> None:
        import pygame

        if self._display is not None:
            self._display.set_repeat(*self._repeat)
        else:
            pygame.key.set_repeat(*self._repeat)
        self._surface = None
        if owner:
            pygame.display.quit()

    def _emit(self, entry: dict[str, Any]) -> None:
        if self._trace is not None:
            self._trace(entry)

    def _loop(self) -> bool:
        """Draw and handle events until submitted (True) or stopped (False)."""
        import pygame

        while True:
            self._draw(self._surface, self._index, self._answers)
            if self._display is None:
                pygame.display.flip()
            else:
                self._display.present(self._surface)
            for event in self._events():
                outcome = self._handle(event)
                if outcome is not None:
                    return outcome

    def _go(self, index: int) -> None:
        index = min(max(index, 0), len(self.pages) - 1)
        if index != self._index:
            self._index = index
            page = self.pages[index].name
            self._emit({"event": "screen", "screen": SCREEN, "page": page, "index": index})

    def _first_unanswered(self) -> int:
        return next(
            (i for i, p in enumerate(self.pages) if self._value(p, self._answers) is None),
            len(self.pages) - 1,
        )

    # ------------------------------------------------------------------ input
    def _handle(self, event: Any) -> bool | None:
        """One event; True: submitted, False: stopped, None: go on."""
        import pygame

        if event.type == pygame.QUIT:
            return False
        if event.type == pygame.KEYUP:
            self._held.discard(event.key)
        elif event.type == pygame.WINDOWFOCUSLOST:
            self._held.clear()
        if event.type == pygame.KEYDOWN:
            repeat = event.key in self._held
            self._held.add(event.key)
            if repeat and not self._slides(event.key):
                return None
            return self._key(event.key)
        if event.type == pygame.MOUSEBUTTONDOWN and getattr(event, "button", 1) == 1:
            self._click(event.pos)
        return None

    def _key(self, key: int) -> bool | None:
        import pygame

        page = self.pages[self._index]
        if key == pygame.K_ESCAPE:
            return False
        if key in (pygame.K_UP, pygame.K_BACKSPACE):
            self._go(self._index - 1)
        elif key in (pygame.K_RETURN, pygame.K_KP_ENTER, pygame.K_DOWN):
            return self._next(page, submit=key != pygame.K_DOWN)
        elif page.kind == "pair":
            side = {pygame.K_LEFT: 0, pygame.K_1: 0, pygame.K_KP1: 0,
                    pygame.K_RIGHT: 1, pygame.K_2: 1, pygame.K_KP2: 1}.get(key)  # fmt: skip
            if side is not None:
                self._choose(page, side)
        elif page.kind != "summary" and (value := self._keyed(page, key)) is not None:
            self._set(page, value)
        return None

    def _slides(self, key: int) -> bool:
        """Whether a held ``key`` repeats on this page: Left and Right on a scale.

        No other key acts twice per press (a comparison answered, a page turned). A
        repeat is a key-down with no key-up since the last one; it also comes when the
        window stalls between reading the two (a busy machine, a slow disk).
        """
        import pygame

        kind = self.pages[self._index].kind
        return kind in ("rating", "likert") and key in (pygame.K_LEFT, pygame.K_RIGHT)

    def _next(self, page: Page, *, submit: bool) -> bool | None:
        if page.kind != "summary":
            if self._value(page, self._answers) is not None:
                self._go(self._index + 1)
        elif not self._answers["complete"]:
            self._go(self._first_unanswered())
        elif submit:
            self._answers["finished"] = _now()
            self._save()
            return True
        return None

    def _keyed(self, page: Page, key: int) -> int | None:
        """The value a key sets on a rating or Likert page (None: not one of its keys)."""
        import pygame

        low, high, step = self._scale(page)
        value = self._value(page, self._answers)
        middle = low + (high - low) // (2 * step) * step
        if key in (pygame.K_LEFT, pygame.K_RIGHT):
            if value is None:
                return middle
            return max(low, value - step) if key == pygame.K_LEFT else min(high, value + step)
        if key in (pygame.K_HOME, pygame.K_END):
            return low if key == pygame.K_HOME else high
        digits = {getattr(pygame, f"K_{n}"): n for n in range(1, 10)}
        digits.update({getattr(pygame, f"K_KP{n}"): n for n in range(1, 10)})
        if page.kind == "likert" and digits.get(key, high + 1) <= high:
            return digits[key]
        return None

    def _click(self, pos: Sequence[int]) -> None:
        page = self.pages[self._index]
        if page.kind == "pair":
            side = self.layout.box_at(pos)
            if side is not None:
                self._choose(page, side)
            return
        value = None
        if page.kind == "rating":
            value = self.layout.rating_at(pos)
        elif page.kind == "likert":
            value = self.layout.point_at(pos, self._scale(page)[1])
        if value is not None:
            self._set(page, value)

    def _scale(self, page: Page) -> tuple[int, int, int]:
        """Lowest value, highest value and step of a page's scale."""
        if page.kind == "rating":
            return 0, 100, STEP
        return 1, self._item(page.key).points, 1

    def _item(self, key: str) -> LikertItem:
        return next(item for item in self.items if item.id == key)

    def _set(self, page: Page, value: int) -> None:
        part = self._answers["tlx"]["ratings"] if page.kind == "rating" else self._answers["likert"]
        part[page.key] = value
        self._save()

    def _choose(self, page: Page, side: int) -> None:
        a, b = page.pair
        part = self._answers["tlx"]
        kept = [c for c in part["pairs"] if {c[0], c[1]} != {a, b}]
        chosen = [*kept, [a, b, page.pair[side]]]
        part["pairs"] = sorted(chosen, key=lambda c: self._order.get(frozenset(c[:2]), PAIRS))
        self._save()
        self._go(self._index + 1)

    @staticmethod
    def _value(page: Page, answers: Answers) -> Any:
        """A page's answer in ``answers`` (the chosen subscale of a comparison), or None."""
        if page.kind == "rating":
            return answers["tlx"]["ratings"].get(page.key)
        if page.kind == "likert":
            return answers["likert"].get(page.key)
        if page.kind == "pair":
            found = (c[2] for c in answers["tlx"]["pairs"] if {c[0], c[1]} == set(page.pair))
            return next(found, None)
        return True if answers["complete"] else None

    # ------------------------------------------------------------------ drawing
    def render_page(self, page: int | str, answers: Answers | None = None) -> pygame.Surface:
        """Draw one page (by index or name) with ``answers`` filled in, off screen.

        Needs no window (nor a video driver): for screenshots in the documentation.
        """
        import pygame

        names = [p.name for p in self.pages]
        index = names.index(page) if page in names else page
        if not isinstance(index, int) or not 0 <= index < len(self.pages):
            raise ValueError(
                f"page must be 0 to {len(self.pages) - 1} or one of {', '.join(names)}; "
                f"got {page!r}"
            )
        answers = self._score(answers if answers is not None else empty_answers())
        pygame.font.init()
        surface = pygame.Surface(self.size)
        self._draw(surface, index, check_answers(answers, self.items))
        return surface

    def _draw(self, surface: pygame.Surface, index: int, answers: Answers) -> None:
        page = self.pages[index]
        surface.fill(_BACKGROUND)
        self._blit(surface, self.title, 22, _DIM, (_MARGIN, 24))
        progress = f"page {index + 1} of {len(self.pages)}"
        self._blit(surface, progress, 22, _DIM, (self.size[0] - _MARGIN, 24), "topright")
        draw = {
            "rating": self._draw_rating,
            "pair": self._draw_pair,
            "likert": self._draw_likert,
            "summary": self._draw_summary,
        }[page.kind]
        draw(surface, page, answers)
        self._paragraph(surface, self._hints(page), 20, _DIM, self.size[1] - 44)

    def _hints(self, page: Page) -> str:
        if page.kind == "rating":
            keys = ["Left/Right: -5/+5", "Home/End: 0/100", "click the scale", "Enter: next"]
        elif page.kind == "pair":
            keys = ["Left or 1, Right or 2: choose", "click a box"]
        elif page.kind == "likert":
            top = min(self._item(page.key).points, 9)
            keys = ["Left/Right: -1/+1", f"1 to {top}: choose", "click a box", "Enter: next"]
        else:
            keys = ["Enter: submit"]
        return " · ".join([*keys, "Up: back", _STOP])

    def _draw_rating(self, surface: pygame.Surface, page: Page, answers: Answers) -> None:
        subscale = _SUBSCALES[page.key]
        bottom = self._blit(surface, subscale.title, 44, _TEXT, (_MARGIN, 70)).bottom
        self._paragraph(surface, subscale.question, 28, _TEXT, bottom + 16)
        value = answers["tlx"]["ratings"].get(page.key)
        self._draw_bar(surface, value)
        x, y, w, h = self.layout.bar
        self._blit(surface, subscale.low, 26, _TEXT, (x, y + h + 14))
        self._blit(surface, subscale.high, 26, _TEXT, (x + w, y + h + 14), "topright")
        self._draw_value(surface, value, y + h + 80)

    def _draw_bar(self, surface: pygame.Surface, value: int | None) -> None:
        import pygame

        x, y, w, h = self.layout.bar
        pygame.draw.rect(surface, _BAR, (x, y, w, h), border_radius=4)
        steps = 100 // STEP
        for i in range(steps + 1):
            tick_x, tall = x + round(i * w / steps), 24 if i in (0, steps // 2, steps) else 12
            pygame.draw.line(surface, _DIM, (tick_x, y - tall), (tick_x, y - 2), 2)
        if value is not None:
            at = x + round(value / 100 * w)
            pygame.draw.rect(surface, _ACCENT, (x, y, max(at - x, h), h), border_radius=4)
            pygame.draw.circle(surface, _ACCENT, (at, y + h // 2), 13)

    def _draw_value(self, surface: pygame.Surface, value: int | None, y: int) -> None:
        text, colour = (str(value), _ACCENT) if value is not None else ("not answered", _WARN)
        self._blit(surface, text, 44, colour, (self.size[0] // 2, y), "center")

    def _draw_pair(self, surface: pygame.Surface, page: Page, answers: Answers) -> None:
        import pygame

        question = "Which contributed more to your workload?"
        self._blit(surface, question, 40, _TEXT, (_MARGIN, 70))
        number = int(page.name.split("/")[1]) + 1
        self._blit(surface, f"comparison {number} of {PAIRS}", 24, _DIM, (_MARGIN, 112))
        chosen = self._value(page, answers)
        for side, (box, key) in enumerate(zip(self.layout.boxes, page.pair, strict=True)):
            subscale, picked = _SUBSCALES[key], chosen == key
            pygame.draw.rect(surface, _BOX, box, border_radius=10)
            edge, width = (_ACCENT, 4) if picked else (_DIM, 2)
            pygame.draw.rect(surface, edge, box, width=width, border_radius=10)
            x, y, w, _ = box
            title = f"{side + 1}   {subscale.title}"
            bottom = self._blit(surface, title, 36, _ACCENT if picked else _TEXT, (x + 20, y + 20))
            self._paragraph(
                surface, subscale.question, 24, _DIM, bottom.bottom + 14, x + 20, w - 40
            )

    def _draw_likert(self, surface: pygame.Surface, page: Page, answers: Answers) -> None:
        import pygame

        item = self._item(page.key)
        self._paragraph(surface, item.text, 34, _TEXT, 70)
        value = answers["likert"].get(page.key)
        boxes = self.layout.points(item.points)
        for point, box in enumerate(boxes, start=1):
            picked = point == value
            pygame.draw.rect(surface, _ACCENT if picked else _BOX, box, border_radius=8)
            pygame.draw.rect(surface, _DIM, box, width=2, border_radius=8)
            centre = (box[0] + box[2] // 2, box[1] + box[3] // 2)
            self._blit(surface, str(point), 30, _BACKGROUND if picked else _TEXT, centre, "center")
        first, last = boxes[0], boxes[-1]
        low, high = item.anchors
        self._blit(surface, low, 24, _TEXT, (first[0], first[1] + first[3] + 12))
        corner = (last[0] + last[2], last[1] + last[3] + 12)
        self._blit(surface, high, 24, _TEXT, corner, "topright")
        self._draw_value(surface, value, first[1] + first[3] + 80)

    def _draw_summary(self, surface: pygame.Surface, page: Page, answers: Answers) -> None:
        done = answers["complete"]
        heading = "That was the last question" if done else "Some questions are not answered"
        self._blit(surface, heading, 44, _TEXT, (_MARGIN, 70))
        ask = "Enter to submit, Up to go back and change an answer." if done else "Up: go back."
        self._paragraph(surface, ask, 28, _ACCENT if done else _WARN, 124)
        lines = [f"{s.title}: {answers['tlx']['ratings'].get(s.key, '-')}" for s in SUBSCALES]
        lines = lines if self.tlx else []
        if self.weighting:
            lines.append(f"comparisons: {len(answers['tlx']['pairs'])} of {PAIRS}")
        lines += [f"{item.id}: {answers['likert'].get(item.id, '-')}" for item in self.items]
        rows = max((self.size[1] - 260) // 28, 1)
        for i, line in enumerate(lines[: 2 * rows]):
            x = _MARGIN + (i // rows) * (self.size[0] - 2 * _MARGIN) // 2
            self._blit(surface, line, 24, _DIM, (x, 180 + (i % rows) * 28))

    def _blit(
        self,
        surface: pygame.Surface,
        text: str,
        size: int,
        colour: tuple[int, int, int],
        at: tuple[int, int],
        anchor: str = "topleft",
    ) -> pygame.Rect:
        image = self._font(size).render(text, True, colour)
        rect = image.get_rect(**{anchor: at})
        surface.blit(image, rect)
        return rect

    def _paragraph(
        self,
        surface: pygame.Surface,
        text: str,
        size: int,
        colour: tuple[int, int, int],
        y: int,
        x: int = _MARGIN,
        width: int | None = None,
    ) -> int:
        """Draw ``text`` wrapped at ``width`` (the page's width); the y below it."""
        font = self._font(size)
        for line in _wrap(font, text, width or self.size[0] - 2 * _MARGIN):
            surface.blit(font.render(line, True, colour), (x, y))
            y += font.get_linesize()
        return y

    def _font(self, size: int) -> Any:
        if size not in self._fonts:
            import pygame

            self._fonts[size] = pygame.font.Font(None, size)
        return self._fonts[size]


def _wrap(font: Any, text: str, width: int) -> list[str]:
    """``text`` in lines no wider than ``width`` pixels (a longer word keeps its line)."""
    lines: list[str] = []
    for word in text.split():
        if lines and font.size(f"{lines[-1]} {word}")[0] <= width:
            lines[-1] = f"{lines[-1]} {word}"
        else:
            lines.append(word)
    return lines


def _item(item: LikertItem | Mapping[str, Any]) -> LikertItem:
    if isinstance(item, LikertItem):
        return item
    if isinstance(item, Mapping):
        return LikertItem.from_dict(item)
    raise TypeError(f"a Likert item must be a LikertItem or a dict, got {item!r}")


def save_screenshot(
    path: str | os.PathLike[str],
    page: int | str = 0,
    answers: Answers | None = None,
    **options: Any,
) -> Path:
    """Draw one page of a questionnaire and save it as PNG (no window needed).

    Args:
        path: The image file.
        page: The page's index or name (``"tlx/mental"``, ``"pair/0"``, ``"summary"``).
        answers: Answers to show filled in (as in ``questionnaire.json``).
        **options: Passed on to :class:`Questionnaire` (``items``, ``size``, ...).

    Returns:
        ``path``.

    """
    import pygame

    surface = Questionnaire(**options).render_page(page, answers)
    path = Path(path)
    with atomic_file(path) as handle:
        pygame.image.save(surface, handle, path.name)
    return path
