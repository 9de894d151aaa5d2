"""The teaching page's server keeps its rules without a browser: token, one teacher, bounds."""

from __future__ import annotations

import json
import socket
import time
import urllib.error
import urllib.request

import pytest
from fake_joystick import Stick

pytest.importorskip("starlette", reason="needs the web extra: pip install 'tips_gym[web]'")

from starlette.testclient import TestClient
from starlette.websockets import WebSocketDisconnect
from websockets.sync.client import connect

from tips_gym.feedback.keyboard import KeyboardFeedback
from tips_gym.runs.web.page import WebTeachingWindow
from tips_gym.runs.web.server import (
    BUSY,
    REFUSED,
    Limits,
    PageServer,
    TeacherLink,
    make_app,
)

KEYS = ["left", "right", "space"]


def _client(limits: Limits | None = None) -> tuple[TeacherLink, TestClient]:
    link = TeacherLink(KEYS, limits, hello={"keys": [["x", "left", "right"]]})
    return link, TestClient(make_app(link))


def _closed(websocket: object) -> int:
    """Read until the server closes the socket; its close code."""
    for _ in range(200):
        message = websocket.receive()  # type: ignore[attr-defined]
        if message["type"] == "websocket.close":
            return int(message["code"])
    raise AssertionError("the server kept the socket open")


def _key(name: str, down: bool = True) -> dict[str, object]:
    return {"type": "key", "key": name, "down": down, "t": 1000 * time.time()}


def test_the_page_needs_the_token_and_says_so() -> None:
    link, client = _client()
    for url in ("/", "/?token=", "/?token=" + link.token[:-1] + "x"):
        answer = client.get(url)
        assert answer.status_code == 403, url
        assert "token" in answer.text
    page = client.get("/?token=" + link.token)
    assert page.status_code == 200
    assert "teach.js" in page.text
    assert page.headers["referrer-policy"] == "no-referrer"  # the URL holds the token
    assert page.headers["cache-control"] == "no-store"


@pytest.mark.parametrize("query", ["", "?token=", "?token=wrong", "?other=1"])
def test_a_socket_without_the_token_is_refused_before_it_opens(query: str) -> None:
    link, client = _client()
    with pytest.raises(WebSocketDisconnect) as refused:
        with client.websocket_connect("/socket" + query) as websocket:
            websocket.receive_json()
    assert refused.value.code == REFUSED
    assert not link.connected()


def test_one_teacher_at_a_time_and_the_next_after_the_first_leaves() -> None:
    link, client = _client()
    with client.websocket_connect(f"/socket?token={link.token}") as first:
        assert first.receive_json()["type"] == "hello"
        assert link.connected()
        with pytest.raises(WebSocketDisconnect) as busy:
            with client.websocket_connect(f"/socket?token={link.token}") as second:
                second.receive_json()
                second.receive_json()
        assert busy.value.code == BUSY
        assert "another teacher" in busy.value.reason
        assert link.connected()  # the first is still the teacher
    assert not link.connected()
    with client.websocket_connect(f"/socket?token={link.token}") as third:
        assert third.receive_json()["type"] == "hello"
        assert link.connected()


def test_a_stalled_teacher_pauses_the_session_and_may_be_replaced() -> None:
    link, client = _client(Limits(ping_seconds=0.1, stall_seconds=0.5))
    with client.websocket_connect(f"/socket?token={link.token}") as first:
        first.receive_json()
        assert link.connected()
        time.sleep(0.7)  # it answers no ping
        assert not link.connected()
        with client.websocket_connect(f"/socket?token={link.token}") as second:
            assert second.receive_json()["type"] == "hello"
            second.send_json(_key("right"))
            time.sleep(0.1)
            assert link.connected()
            assert [e.key for e in link.events() if e.kind == "key"] == ["right"]


def test_keys_outside_the_key_map_never_arrive() -> None:
    link, client = _client()
    with client.websocket_connect(f"/socket?token={link.token}") as websocket:
        websocket.receive_json()
        for name in ("../../etc/passwd", "__import__('os')", "up", "RIGHT", "a"):
            websocket.send_json(_key(name))
        websocket.send_json(_key("right"))
        websocket.send_json(_key("right", down=False))
        time.sleep(0.1)
        events = link.events()
    assert [(e.kind, e.key, e.down) for e in events] == [("key", "right", True),
                                                         ("key", "right", False)]  # fmt: skip


@pytest.mark.parametrize(
    ("message", "code"),
    [
        ("x" * 2000, 1009),  # longer than message_bytes
        ("not json", 1007),
        (json.dumps(["key", "right"]), 1007),
        (json.dumps({"type": "run", "code": "print(1)"}), 1007),
        (json.dumps({"type": "key", "key": "right", "down": "yes", "t": 1.0}), 1007),
        (json.dumps({"type": "pong", "s": "now", "b": 1.0}), 1007),
        (json.dumps({"type": "click", "x": 1.5, "y": 0.5}), 1007),  # off the frame
        (json.dumps({"type": "click", "x": "left", "y": 0.5}), 1007),
    ],
)
def test_a_page_breaking_the_message_rules_is_closed(message: str, code: int) -> None:
    link, client = _client()
    with client.websocket_connect(f"/socket?token={link.token}") as websocket:
        websocket.receive_json()
        websocket.send_text(message)
        assert _closed(websocket) == code
    assert link.events() == [] or all(e.kind == "blur" for e in link.events())


def test_a_page_sending_too_fast_is_closed() -> None:
    link, client = _client(Limits(messages_per_second=10, burst=20))
    with client.websocket_connect(f"/socket?token={link.token}") as websocket:
        websocket.receive_json()
        for _ in range(40):
            websocket.send_json({"type": "blur"})
        assert _closed(websocket) == 4429
    assert 15 <= sum(e.kind == "blur" for e in link.events()) <= 25


def test_pongs_measure_the_round_trip_and_key_times_come_onto_the_servers_clock() -> None:
    link, client = _client()
    with client.websocket_connect(f"/socket?token={link.token}") as websocket:
        websocket.receive_json()
        ping = websocket.receive_json()
        assert ping["type"] == "ping" and ping["rtt_ms"] is None
        websocket.send_json({"type": "pong", "s": ping["s"], "b": 1000 * time.time()})
        pressed = 1000 * time.time() - 30.0  # pressed 30 ms before it is sent
        websocket.send_json({"type": "key", "key": "left", "down": True, "t": pressed})
        time.sleep(0.1)
        arrived = time.perf_counter()
        (event,) = link.events()
    assert link.round_trip() is not None and 0 <= link.round_trip() < 1.0
    assert event.at < arrived - 0.02  # counted from the press, not from the arrival


def test_frames_go_to_the_teacher_newest_first_as_jpeg() -> None:
    link, client = _client()
    assert not link.wants_frame()  # nobody to send to: the window skips the copy
    with client.websocket_connect(f"/socket?token={link.token}") as websocket:
        websocket.receive_json()
        assert link.wants_frame()
        link.publish(bytes(16 * 8 * 3), (16, 8))
        assert not link.wants_frame()  # one on its way
        for _ in range(20):
            message = websocket.receive()
            if message.get("bytes"):
                break
        assert message["bytes"][:2] == b"\xff\xd8"  # JPEG
        assert not link.wants_frame()  # until the page has shown it
        websocket.send_json({"type": "shown"})
        time.sleep(0.1)
        assert link.wants_frame()
        link.end()
        kinds = [websocket.receive_json()["type"]]
        while kinds[-1] == "ping" and len(kinds) < 10:  # a ping may still be on its way
            kinds.append(websocket.receive_json()["type"])
    assert kinds[-1] == "end"


def test_the_limits_are_checked() -> None:
    with pytest.raises(ValueError, match="burst"):
        Limits(burst=0)
    with pytest.raises(ValueError, match="stall_seconds"):
        Limits(ping_seconds=1.0, stall_seconds=1.5)


def test_the_server_binds_a_free_port_on_localhost_and_names_a_taken_one() -> None:
    link = TeacherLink(KEYS)
    server = PageServer(link)
    assert server.url.startswith("http://127.0.0.1:") and link.token in server.url
    server.start()
    try:
        with pytest.raises(urllib.error.HTTPError) as refused:
            urllib.request.urlopen(f"http://127.0.0.1:{server.port}/", timeout=10)
        assert refused.value.code == 403
        with urllib.request.urlopen(server.url, timeout=10) as page:
            assert b"teach.js" in page.read()
        with pytest.raises(OSError, match=f"127.0.0.1:{server.port}"):
            PageServer(TeacherLink(KEYS), port=server.port)
    finally:
        server.stop()
    with pytest.raises(ValueError, match="port"):
        PageServer(link, port=70000)


def test_the_web_window_pauses_without_a_page_and_takes_its_keys() -> None:
    source = KeyboardFeedback(["x"])
    window = WebTeachingWindow(source, fps=50, countdown=0, announce=lambda url: None)
    url = window.url.replace("http://", "ws://").replace("/?token=", "/socket?token=")
    try:
        window.pump()  # opens: the server starts
        assert window.paused and window.state == "waiting for the browser"
        with connect(url) as page:
            assert json.loads(page.recv(timeout=10))["type"] == "hello"
            page.send(json.dumps(_key("right")))
            time.sleep(0.2)
            window.pump()
            assert not window.paused and window.state == "teaching"
            assert source(None, 0, {}).tolist() == [1]  # held
            assert source(None, 0, {}).tolist() == [1]
        time.sleep(0.2)
        window.pump()
        assert window.paused  # the page left: the session waits, the key is let go
        assert source(None, 0, {}).tolist() == [0]
    finally:
        window.close()
    assert socket.socket().connect_ex(("127.0.0.1", window.port)) != 0  # the server stopped


def test_the_web_window_refuses_a_source_without_keys() -> None:
    from tips_gym.feedback.gamepad import GamepadFeedback

    with pytest.raises(ValueError, match="--feedback keyboard"):
        WebTeachingWindow(GamepadFeedback(["x", "z"], joystick=Stick([0.0, 0.0])), announce=print)


@pytest.mark.parametrize(
    ("argv", "says"),
    [
        (["--ui", "web", "--teacher", "expert"], "drop --teacher"),
        (["--ui", "web", "--feedback", "gamepad"], "use --feedback keyboard"),
        (["--host", "0.0.0.0"], "--host and --port are for --ui web"),
        (["--feedback", "teacher", "--port", "8765"], "--host and --port are for --ui web"),
    ],
)
def test_web_flags_that_do_not_fit_are_usage_errors(
    argv: list[str], says: str, capsys: pytest.CaptureFixture[str]
) -> None:
    from tips_gym.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["teach", "CartPole-v1", *argv, "--quiet"])
    assert exc.value.code == 2
    assert says in capsys.readouterr().err


def test_a_key_that_carries_when_it_was_pressed_is_timed_from_then() -> None:
    import pygame

    keyboard = KeyboardFeedback(["x"])
    pressed = time.perf_counter() - 0.05
    keyboard.handle(pygame.event.Event(pygame.KEYDOWN, key=pygame.K_RIGHT, pressed_at=pressed))
    assert keyboard(None, 0, {}).tolist() == [1]
    assert keyboard.latencies[0] >= 0.05
    later = KeyboardFeedback(["x"])  # a time in the future (a clock off) counts from now
    later.handle(pygame.event.Event(pygame.KEYDOWN, key=pygame.K_LEFT, pressed_at=1e12))
    assert later(None, 0, {}).tolist() == [-1]
    assert 0 <= later.latencies[0] < 0.05


def test_the_pages_policy_allows_no_inline_style_or_script_and_its_style_is_a_file() -> None:
    link, client = _client()
    page = client.get("/?token=" + link.token)
    policy = page.headers["content-security-policy"]
    assert "'unsafe-inline'" not in policy and "style-src 'self';" in policy
    assert "<style" not in page.text and " style=" not in page.text
    assert '<link rel="stylesheet" href="teach.css">' in page.text
    style = client.get("/teach.css")
    assert style.headers["content-type"].startswith("text/css")
    assert "#status" in style.text and style.headers["content-security-policy"] == policy
