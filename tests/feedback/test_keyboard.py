"""Keyboard, gamepad and tele-operation inputs, driven by posted pygame events."""

from __future__ import annotations

import numpy as np
import pygame
import pytest
from fake_joystick import Stick
from gymnasium import spaces

from tips_gym.core.protocol import Control
from tips_gym.feedback.gamepad import GamepadFeedback
from tips_gym.feedback.keyboard import KeyBindings, KeyboardFeedback
from tips_gym.feedback.teleop import (
    GamepadTeleop,
    KeyboardTeleop,
    action_feedback,
    action_names,
)


def down(key: int) -> pygame.event.Event:
    return pygame.event.Event(pygame.KEYDOWN, key=key)


def up(key: int) -> pygame.event.Event:
    return pygame.event.Event(pygame.KEYUP, key=key)


# ---------------------------------------------------------------------- bindings
def test_default_bindings_follow_the_paper_arrows_then_letters() -> None:
    bindings = KeyBindings.default(["x", "z", "y"])
    assert bindings.keys == (("left", "right"), ("down", "up"), ("a", "d"))
    assert bindings.legend()[1] == ("z", "down", "up")


@pytest.mark.parametrize(
    ("remap", "message"),
    [
        ("x=space,d", "reserved"),
        ("x=a,a", "bound to both"),
        ("y=a,d", "coordinates are"),
        ("x=a", "must look like"),
        ("x=nokey,d", "unknown key"),
        ("x=down,right", "bound to both"),
    ],
)
def test_bad_remaps_are_refused_with_a_reason(remap: str, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        KeyBindings.default(["x", "z"], remap=remap)


def test_remap_by_mapping_and_by_string_agree() -> None:
    a = KeyBindings.default(["x", "z"], remap={"x": ("a", "d")})
    b = KeyBindings.default(["x", "z"], remap="x=a,d")
    assert a == b
    assert a.keys[0] == ("a", "d")


def test_more_coordinates_than_default_pairs_need_a_remap() -> None:
    with pytest.raises(ValueError, match="default key pairs"):
        KeyBindings.default([f"c{i}" for i in range(9)])


# ---------------------------------------------------------------------- keyboard
def test_a_held_key_gives_feedback_on_every_step_until_released() -> None:
    keyboard = KeyboardFeedback(["x", "z"])
    assert keyboard(None, 0, {}).tolist() == [0, 0]
    keyboard.handle(down(pygame.K_RIGHT))
    keyboard.handle(down(pygame.K_DOWN))
    for _ in range(3):
        assert keyboard(None, 0, {}).tolist() == [1, -1]
    assert sorted(keyboard.active()) == ["x+", "z-"]
    keyboard.handle(up(pygame.K_RIGHT))
    assert keyboard(None, 0, {}).tolist() == [0, -1]
    keyboard.handle(up(pygame.K_DOWN))
    assert keyboard(None, 0, {}).tolist() == [0, 0]
    assert keyboard.active() == []


def test_a_tap_between_two_steps_counts_once_and_the_latest_tap_wins() -> None:
    keyboard = KeyboardFeedback(["x"])
    keyboard.handle(down(pygame.K_RIGHT))
    keyboard.handle(up(pygame.K_RIGHT))
    keyboard.handle(down(pygame.K_LEFT))
    keyboard.handle(up(pygame.K_LEFT))
    assert keyboard(None, 0, {}).tolist() == [-1]
    assert keyboard(None, 0, {}).tolist() == [0]


def test_both_keys_of_a_coordinate_held_cancel_out() -> None:
    keyboard = KeyboardFeedback(["x"])
    keyboard.handle(down(pygame.K_RIGHT))
    keyboard.handle(down(pygame.K_LEFT))
    assert keyboard(None, 0, {}).tolist() == [0]


def test_other_keys_are_not_taken_and_focus_loss_releases_everything() -> None:
    keyboard = KeyboardFeedback(["x"])
    assert not keyboard.handle(down(pygame.K_q))
    keyboard.handle(down(pygame.K_RIGHT))
    keyboard(None, 0, {})
    keyboard.handle(pygame.event.Event(pygame.WINDOWFOCUSLOST))
    assert keyboard(None, 0, {}).tolist() == [0]


def test_control_requests_are_given_once() -> None:
    keyboard = KeyboardFeedback(["x"])
    assert keyboard.control() is Control.NONE
    keyboard.request(Control.END_EPISODE)
    assert keyboard.control() is Control.END_EPISODE
    assert keyboard.control() is Control.NONE


def test_latency_is_recorded_from_the_press_to_the_step_that_used_it() -> None:
    keyboard = KeyboardFeedback(["x"])
    keyboard.handle(down(pygame.K_RIGHT))
    keyboard(None, 0, {})
    keyboard(None, 0, {})
    assert len(keyboard.latencies) == 1
    assert 0 <= keyboard.latencies[0] < 1.0


def test_bindings_for_other_names_are_refused() -> None:
    with pytest.raises(ValueError, match="bindings are for"):
        KeyboardFeedback(["x"], KeyBindings.default(["y"]))


# ---------------------------------------------------------------------- gamepad
def test_gamepad_axes_past_the_dead_zone_give_the_sign() -> None:
    stick = Stick([0.3, -0.9])
    gamepad = GamepadFeedback(["x", "z"], joystick=stick, dead_zone=0.5)
    assert gamepad(None, None, {}).tolist() == [0, 1]  # stick up (negative y) means +
    stick.axes = [-0.8, 0.6]
    assert gamepad(None, None, {}).tolist() == [-1, -1]
    assert gamepad.active() == ["x-", "z-"]


def test_the_dpad_presses_too() -> None:
    gamepad = GamepadFeedback(["x", "z"], joystick=Stick([0.0, 0.0], hat=(1, -1)))
    assert gamepad(None, None, {}).tolist() == [1, -1]


def test_gamepad_refuses_missing_axes_and_bad_dead_zones() -> None:
    with pytest.raises(ValueError, match="axis"):
        GamepadFeedback(["x", "z"], joystick=Stick([0.0]))
    with pytest.raises(ValueError, match="dead_zone"):
        GamepadFeedback(["x"], joystick=Stick([0.0]), dead_zone=1.5)


def test_no_gamepad_connected_says_so() -> None:
    pygame.joystick.init()
    if pygame.joystick.get_count():
        pytest.skip("a joystick is connected")
    with pytest.raises(ValueError, match="no gamepad"):
        GamepadFeedback(["x"])


# ---------------------------------------------------------------------- tele-operation
def test_action_feedback_has_one_coordinate_per_action_dimension() -> None:
    box = spaces.Box(-1.0, 1.0, (2,), np.float32)
    assert action_names(box) == ["action_0", "action_1"]
    assert action_names(spaces.Discrete(2)) == ["action"]
    source = action_feedback(box)
    source.handle(down(pygame.K_UP))
    assert source(None, None, {}).tolist() == [0, 1]
    with pytest.raises(TypeError, match="Discrete or 1-D Box"):
        action_names(spaces.Box(-1.0, 1.0, (2, 2)))


def test_discrete_teleop_commands_left_and_right_and_nothing_when_released() -> None:
    teleop = KeyboardTeleop(spaces.Discrete(2))
    assert teleop(None) is None
    teleop.handle(down(pygame.K_LEFT))
    assert teleop(None) == 0
    teleop.handle(down(pygame.K_RIGHT))
    assert teleop(None) == 1  # the latest key wins
    teleop.handle(up(pygame.K_RIGHT))
    assert teleop(None) == 0
    teleop.handle(up(pygame.K_LEFT))
    assert teleop(None) is None


def test_discrete_teleop_with_more_actions_uses_number_keys() -> None:
    teleop = KeyboardTeleop(spaces.Discrete(3, start=1))
    teleop.handle(down(pygame.K_3))
    assert teleop(None) == 3


def test_continuous_teleop_commands_the_bound_per_held_key() -> None:
    box = spaces.Box(np.float32([-2.0, 0.0]), np.float32([2.0, 1.0]), dtype=np.float32)
    teleop = KeyboardTeleop(box)
    np.testing.assert_array_equal(teleop(None), [0.0, 0.0])
    teleop.handle(down(pygame.K_LEFT))
    teleop.handle(down(pygame.K_UP))
    np.testing.assert_array_equal(teleop(None), [-2.0, 1.0])
    half = KeyboardTeleop(box, magnitude=0.5)
    half.handle(down(pygame.K_RIGHT))
    np.testing.assert_array_equal(half(None), [0.5, 0.0])


def test_gamepad_teleop_is_proportional_past_the_dead_zone() -> None:
    box = spaces.Box(-1.0, 1.0, (2,), np.float32)
    teleop = GamepadTeleop(box, joystick=Stick([0.6, -1.0]), dead_zone=0.2)
    np.testing.assert_allclose(teleop(None), [0.5, 1.0], atol=1e-6)
    discrete = GamepadTeleop(spaces.Discrete(2), joystick=Stick([-0.9]))
    assert discrete(None) == 0
    assert GamepadTeleop(spaces.Discrete(2), joystick=Stick([0.1]))(None) is None


def test_the_hold_key_asks_for_hold_when_no_direction_key_gives_feedback() -> None:
    keyboard = KeyboardFeedback(["x", "z"], hold_key="return")
    assert keyboard(None, 0, {}).tolist() == [0, 0] and keyboard.control() is Control.NONE
    keyboard.handle(down(pygame.K_RETURN))
    for _ in range(2):  # held: every step
        assert keyboard(None, 0, {}).tolist() == [0, 0]
        assert keyboard.control() is Control.HOLD
    keyboard.handle(down(pygame.K_RIGHT))  # a direction key wins over HOLD
    assert keyboard(None, 0, {}).tolist() == [1, 0] and keyboard.control() is Control.NONE
    keyboard.handle(up(pygame.K_RIGHT))
    keyboard.handle(up(pygame.K_RETURN))
    assert keyboard(None, 0, {}).tolist() == [0, 0]
    assert keyboard.control() is Control.HOLD  # it was held since the last step
    assert keyboard(None, 0, {}).tolist() == [0, 0] and keyboard.control() is Control.NONE


def test_a_tap_of_the_hold_key_holds_one_step() -> None:
    keyboard = KeyboardFeedback(["x"], hold_key="return")
    keyboard.handle(down(pygame.K_RETURN))
    keyboard.handle(up(pygame.K_RETURN))
    keyboard(None, 0, {})
    assert keyboard.control() is Control.HOLD
    keyboard(None, 0, {})
    assert keyboard.control() is Control.NONE


def test_without_a_hold_key_the_return_key_is_not_the_sources() -> None:
    keyboard = KeyboardFeedback(["x"])
    assert not keyboard.handle(down(pygame.K_RETURN))
    keyboard(None, 0, {})
    assert keyboard.control() is Control.NONE


@pytest.mark.parametrize(
    ("key", "message"), [("space", "end the episode"), ("left", "already bound to x")]
)
def test_a_hold_key_the_window_or_a_coordinate_uses_is_refused(key: str, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        KeyboardFeedback(["x"], hold_key=key)
