"""A study's screens and questionnaire in the web page, without a browser: a WebSocket
client presses the keys and clicks, the pygame code answers as in its window."""

from __future__ import annotations

import json
import math
import socket
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pygame
import pytest

pytest.importorskip("starlette", reason="needs the web extra: pip install 'tips_gym[web]'")

from websockets.sync.client import ClientConnection, connect

from tips_gym.feedback.keyboard import KeyboardFeedback, key_code
from tips_gym.runs import tlx
from tips_gym.runs.questionnaire import REPEAT, Questionnaire
from tips_gym.runs.screens import show
from tips_gym.runs.web.display import KeyRepeat, WebDisplay
from tips_gym.runs.web.page import WebTeachingWindow, pygame_events
from tips_gym.runs.web.server import PageEvent

SIZE = (960, 560)
ITEMS = (tlx.LikertItem("confidence", "I could show the robot what I wanted.", points=5),)


@pytest.fixture
def display() -> Iterator[WebDisplay]:
    shown = WebDisplay(announce=lambda url: None)
    shown.start()
    yield shown
    shown.stop()


@pytest.fixture
def page(display: WebDisplay) -> Iterator[ClientConnection]:
    """The page's WebSocket, after its hello."""
    url = display.url.replace("http://", "ws://").replace("/?token=", "/socket?token=")
    with connect(url, max_size=None) as websocket:
        assert json.loads(websocket.recv(timeout=10))["type"] == "hello"
        yield websocket


def _press(page: ClientConnection, *names: str) -> None:
    for name in names:
        for down in (True, False):
            page.send(json.dumps({"type": "key", "key": name, "down": down,
                                  "t": 1000 * time.time()}))  # fmt: skip


def _click(page: ClientConnection, pixel: tuple[float, float]) -> None:
    """A click on the frame at ``pixel``: the page sends where, as fractions of its size."""
    x, y = ((p + 0.5) / n for p, n in zip(pixel, SIZE, strict=True))
    page.send(json.dumps({"type": "click", "x": x, "y": y}))


def _bar(questionnaire: Questionnaire, fraction: float) -> tuple[int, int]:
    x, y, w, h = questionnaire.layout.bar
    return round(x + fraction * w), round(y + h / 2)


def _box(rect: tuple[int, int, int, int]) -> tuple[int, int]:
    x, y, w, h = rect
    return x + w // 2, y + h // 2


def _answers(questionnaire: Questionnaire) -> list[tuple[str, Any]]:
    """Every page's answer as presses (key names) and clicks (pixels)."""
    steps: list[tuple[str, Any]] = [
        ("keys", ["right", "right", "return"]),  # mental 55
        ("click", _bar(questionnaire, 0.3)), ("keys", ["return"]),  # physical 30
        ("keys", ["end", "return"]),  # temporal 100
        ("keys", ["home", "return"]),  # performance 0
        ("keys", ["right", "return"]),  # effort 50
        ("click", _bar(questionnaire, 0.7)), ("keys", ["return"]),  # frustration 70
    ]  # fmt: skip
    for i, pair in enumerate(p for p in questionnaire.pages if p.kind == "pair"):
        side = 0 if tlx.KEYS.index(pair.pair[0]) < tlx.KEYS.index(pair.pair[1]) else 1
        if i % 3 == 0:
            steps.append(("keys", [("left", "right")[side]]))
        elif i % 3 == 1:
            steps.append(("keys", [("1", "2")[side]]))
        else:
            steps.append(("click", _box(questionnaire.layout.boxes[side])))
    steps.append(("click", _box(questionnaire.layout.points(5)[3])))  # confidence 4
    steps.append(("keys", ["return", "return"]))  # next, then submit on the summary
    return steps


def _window_events(steps: list[tuple[str, Any]]) -> list[Any]:
    """The same answers as the pygame window gets them."""
    events = []
    for kind, what in steps:
        if kind == "click":
            events.append(pygame.event.Event(pygame.MOUSEBUTTONDOWN, pos=what, button=1))
            continue
        for name in what:
            code = key_code(name)
            events += [pygame.event.Event(t, key=code) for t in (pygame.KEYDOWN, pygame.KEYUP)]
    return events


def _without_times(answers: dict[str, Any]) -> dict[str, Any]:
    return {key: value for key, value in answers.items() if key not in ("started", "finished")}


def test_page_keys_and_clicks_answer_the_questionnaire_into_the_windows_answers_file(
    tmp_path: Path, display: WebDisplay, page: ClientConnection
) -> None:
    layout = Questionnaire(ITEMS, seed=3)
    steps = _answers(layout)
    _press(page, "q", "space", "f1", "tab")  # not the questionnaire's keys: dropped
    for kind, what in steps:
        if kind == "keys":
            _press(page, *what)
        else:
            _click(page, what)
    web = Questionnaire(ITEMS, seed=3, display=display).ask(tmp_path / "web.json")

    pygame.display.init()  # the window's questionnaire, under SDL's dummy driver
    try:
        events = iter([[event] for event in _window_events(steps)])
        window = Questionnaire(ITEMS, seed=3, events=lambda: next(events))
        answers = window.ask(tmp_path / "window.json")
    finally:
        pygame.display.quit()

    assert web is not None and answers is not None
    saved = json.loads((tmp_path / "web.json").read_text())
    assert saved == web
    assert saved.keys() == json.loads((tmp_path / "window.json").read_text()).keys()
    assert _without_times(saved) == _without_times(answers)
    ratings = {"mental": 55, "physical": 30, "temporal": 100, "performance": 0, "effort": 50,
               "frustration": 70}  # fmt: skip
    assert saved["tlx"]["ratings"] == ratings
    assert saved["likert"] == {"confidence": 4} and saved["complete"] and saved["finished"]
    assert tlx.check_answers(saved, ITEMS) == saved
    assert _next_frame(page)[:2] == b"\xff\xd8"  # the pages, as JPEG


def test_a_click_lands_on_the_frames_pixel_and_clicks_off_the_frame_are_refused() -> None:
    clicks = [PageEvent("click", x=0.5, y=0.25), PageEvent("click", x=1.0, y=1.0)]
    events = pygame_events(clicks, SIZE)
    assert [(e.type, e.pos) for e in events] == [
        (pygame.MOUSEBUTTONDOWN, (480, 140)), (pygame.MOUSEBUTTONUP, (480, 140)),
        (pygame.MOUSEBUTTONDOWN, (959, 559)), (pygame.MOUSEBUTTONUP, (959, 559)),
    ]  # fmt: skip


def test_a_screen_waits_for_one_of_its_keys_from_the_page(
    display: WebDisplay, page: ClientConnection
) -> None:
    trace: list[dict[str, Any]] = []
    _press(page, "return", "q", "n")  # Enter is not this screen's; q is no key of the page
    answer = show("Consent", "Do you agree?", {"y": "I agree", "n": "I do not agree"},
                  display=display, trace=trace.append, name="consent")  # fmt: skip
    assert answer == "n"
    assert trace == [{"event": "screen", "screen": "consent"}]  # no pygame window opened
    _press(page, "escape")
    assert show("Thanks", "", {"return": "close"}, display=display) is None


def test_a_teaching_window_draws_into_the_sessions_page_and_leaves_it_served(
    display: WebDisplay, page: ClientConnection
) -> None:
    source = KeyboardFeedback(["x"])
    window = WebTeachingWindow(source, fps=50, countdown=0, server=display.server)
    assert window.url == display.url
    hello = _next_text(page)
    assert hello["type"] == "hello" and hello["keys"] == [["x", "left", "right"]]
    window.pump()
    _press(page, "p")  # a window key: the page may press it now
    time.sleep(0.2)
    window.pump()
    assert window.state == "paused"  # connected, and paused by the page's P
    window.close()
    assert socket.socket().connect_ex(("127.0.0.1", display.port)) == 0  # still served
    display.surface(SIZE)
    assert _next_text(page)["keys"] == []  # the screens again: the window's keys are over


def _next_frame(page: ClientConnection) -> bytes:
    while isinstance(message := page.recv(timeout=10), str):
        pass
    return message


def _next_text(page: ClientConnection) -> dict[str, Any]:
    """The next JSON message the page gets that is not a ping or a frame."""
    while True:
        message = page.recv(timeout=10)
        if isinstance(message, str) and json.loads(message)["type"] != "ping":
            return dict(json.loads(message))


def test_the_session_page_stops_once_and_names_its_url(capsys: pytest.CaptureFixture[str]) -> None:
    display = WebDisplay()
    with display:
        assert socket.socket().connect_ex(("127.0.0.1", display.port)) == 0
    assert f"in a browser at {display.url}" in capsys.readouterr().out
    assert socket.socket().connect_ex(("127.0.0.1", display.port)) != 0
    with pytest.raises(RuntimeError, match="stopped"):
        display.start()


@pytest.mark.parametrize(
    ("argv", "says"),
    [
        (["--simulate", "2", "--ui", "web"], "simulated participants have none"),
        (["--participant", "P01", "--host", "0.0.0.0"], "--host and --port are for --ui web"),
        (["--participant", "P01", "--port", "8765"], "--host and --port are for --ui web"),
    ],
)
def test_study_web_flags_that_do_not_fit_are_refused(
    argv: list[str], says: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from tips_gym.cli import main

    code = main(["study", "run", str(tmp_path / "p.toml"), "--root", str(tmp_path), *argv])
    assert code == 2
    assert says in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_the_questionnaire_waits_for_a_page_that_connects_late(
    tmp_path: Path, display: WebDisplay
) -> None:
    items = (tlx.LikertItem("ok", "Fine?", points=3),)
    result: list[Any] = []
    asking = threading.Thread(target=lambda: result.append(
        Questionnaire(items, tlx=False, display=display).ask(tmp_path / "q.json")))  # fmt: skip
    asking.start()
    time.sleep(0.5)  # nobody at the page yet: it waits
    assert asking.is_alive()
    url = display.url.replace("http://", "ws://").replace("/?token=", "/socket?token=")
    with connect(url, max_size=None) as late:
        assert json.loads(late.recv(timeout=10))["type"] == "hello"
        assert _next_frame(late)[:2] == b"\xff\xd8"  # the page it waits on
        _press(late, "3", "return", "return")
        asking.join(timeout=10)
    assert result and result[0]["likert"] == {"ok": 3}


def test_a_gamepad_protocol_is_refused_before_the_page_is_served(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from tips_gym.cli import main

    protocol = tmp_path / "pad.toml"
    protocol.write_text(
        'name = "pad"\ntasks = ["CartPole-v1"]\n[window]\ninput = "gamepad"\n'
        '[[conditions]]\nname = "tips"\nmethod = "tips"\nepisodes = 1\n'
    )
    root = tmp_path / "studies"
    code = main(["study", "run", str(protocol), "--participant", "P01", "--root", str(root),
                 "--ui", "web"])  # fmt: skip
    assert code == 2
    out, err = capsys.readouterr()
    assert "[window] input must be keyboard" in err and "in a browser at" not in out
    assert not root.exists()


def test_a_simulated_participant_takes_no_display(tmp_path: Path) -> None:
    from tips_gym.study.session import run_participant

    with pytest.raises(ValueError, match="simulated participant has no screens"):
        run_participant(tmp_path / "p.toml", "S01", simulated=True, window_options={"a": 1})


def test_a_questionnaire_stopped_in_the_page_resumes_at_its_first_unanswered_page(
    tmp_path: Path, display: WebDisplay, page: ClientConnection
) -> None:
    path, trace = tmp_path / "q.json", list[dict[str, Any]]()
    _press(page, "right", "return", "end", "escape")  # mental 50, physical 100, then Esc
    assert Questionnaire(ITEMS, display=display).ask(path) is None
    assert json.loads(path.read_text())["tlx"]["ratings"] == {"mental": 50, "physical": 100}
    _press(page, "escape")
    asking = Questionnaire(ITEMS, display=display, trace=trace.append)
    assert asking.ask(path) is None
    assert [e["page"] for e in trace if e["event"] == "screen"] == ["tlx/temporal"]


def _pygame_repeats(held: float) -> int:
    """How many repeats ``pygame.key.set_repeat(*REPEAT)`` makes for a key held ``held`` s."""
    delay, interval = (ms / 1000 for ms in REPEAT)
    return 0 if held < delay else 1 + math.floor((held - delay) / interval + 1e-9)


def test_a_key_held_for_a_second_repeats_as_pygames_repeat_and_a_pressed_one_does_not() -> None:
    repeat = KeyRepeat()
    repeat.set(*REPEAT)
    held = [PageEvent("key", "right", True, 5.0), PageEvent("key", "right", False, 6.0)]
    downs = [e for e in repeat.feed(held, now=7.0) if e.kind == "key" and e.down]
    assert len(downs) == 1 + _pygame_repeats(1.0) == 14
    assert [round(e.at - 5, 3) for e in downs[:3]] == [0, 0.4, 0.45]
    tapped = [PageEvent("key", "left", True, 7.0), PageEvent("key", "left", False, 7.1)]
    assert len(repeat.feed(tapped, now=9.0)) == 2  # the press and its release, no repeat
    repeat.feed([PageEvent("key", "up", True, 9.0), PageEvent("blur")], now=9.0)
    assert repeat.feed([], now=11.0) == []  # a lost focus lets go of the held keys
    repeat.feed([PageEvent("key", "down", True, 11.0)], now=11.0)
    assert repeat.set() == REPEAT and repeat.feed([], now=13.0) == []  # held before: none


def _answer_a_ping(page: ClientConnection) -> None:
    """Answer the server's next ping, so that it knows the page's clock."""
    while True:
        message = page.recv(timeout=10)
        if isinstance(message, str) and (ping := json.loads(message))["type"] == "ping":
            page.send(json.dumps({"type": "pong", "s": ping["s"], "b": 1000 * time.time()}))
            return


def test_a_key_held_in_the_page_moves_a_questionnaire_scale_on_as_in_the_window(
    tmp_path: Path, display: WebDisplay, page: ClientConnection
) -> None:
    _answer_a_ping(page)
    time.sleep(0.2)  # the pong is in before the keys
    pressed = 1000 * time.time()
    page.send(json.dumps({"type": "key", "key": "right", "down": True, "t": pressed}))
    time.sleep(0.7)  # the release's time (the page's clock) is past when it arrives
    page.send(json.dumps({"type": "key", "key": "right", "down": False, "t": pressed + 620}))
    _press(page, "return", "right", "right", "escape")  # then one step a press
    assert Questionnaire(ITEMS, display=display).ask(tmp_path / "q.json") is None
    ratings = json.loads((tmp_path / "q.json").read_text())["tlx"]["ratings"]
    assert ratings == {"mental": 50 + tlx.STEP * _pygame_repeats(0.62), "physical": 55}
    assert display.set_repeat() == (0, 0)  # the questionnaire put the setting back


def _socket_url(display: WebDisplay) -> str:
    return display.url.replace("http://", "ws://").replace("/?token=", "/socket?token=")


def _traced_until(display: WebDisplay, trace: list[dict[str, Any]], entry: dict[str, Any]) -> None:
    """Read the page's events (as a waiting screen does) until ``trace`` ends with ``entry``."""
    end = time.monotonic() + 10
    while not (trace and entry.items() <= trace[-1].items()):
        assert time.monotonic() < end, f"no {entry} in {trace}"
        display.events(0.05)


def test_the_participants_trace_gets_the_page_its_connection_and_the_screens_shown(
    display: WebDisplay,
) -> None:
    trace: list[dict[str, Any]] = []
    display.record(trace.append)
    keys = {"y": "I agree"}
    with connect(_socket_url(display), max_size=None) as page:
        _answer_a_ping(page)
        _answer_a_ping(page)  # the second ping carries the round trip measured on the first
        _press(page, "y")
        assert show("Consent", "", keys, display=display, trace=trace.append, name="consent")
    _traced_until(display, trace, {"event": "connection", "connected": False})
    with connect(_socket_url(display), max_size=None) as page:
        _press(page, "y")
        assert show("Again", "", keys, display=display, trace=trace.append, name="again")
    window = {"event": "window", "ui": "web", "host": "127.0.0.1", "port": display.port,
              "size": list(SIZE)}  # fmt: skip
    assert [e for e in trace if e["event"] != "connection"] == [
        window,
        {"event": "screen", "screen": "consent"},
        {"event": "screen", "screen": "again"},
    ]  # one window: the second screen has the first's size
    connections = [e for e in trace if e["event"] == "connection"]
    assert [e["connected"] for e in connections] == [True, False, True]  # connected, lost, back
    assert connections[1]["round_trip_ms"] > 0
    display.record(None)
    show("After", "", {"return": "go on"}, display=display, timeout=0.1)
    assert len(trace) == 6  # no longer recorded
    display.record(trace.append)  # a session resumed with the page away
    show("Later", "", {"return": "go on"}, display=display, timeout=0.1)
    assert [(e["event"], e.get("connected")) for e in trace[6:]] == [
        ("window", None), ("connection", False)
    ]  # fmt: skip
