"""One set of rules: the same bad setting gets the same error from every wrapper."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from testing_env import linear_env

from tips_gym import FeedbackSpace, TIPSWrapper
from tips_gym.feedback import NoFeedback
from tips_gym.methods.dcoach import DCOACHWrapper
from tips_gym.methods.teleoperation import StateTeleopWrapper

B = np.eye(2)


def tips(**settings: Any) -> TIPSWrapper:
    space = FeedbackSpace.from_indices([0, 1])
    return TIPSWrapper(
        linear_env(B), NoFeedback(2), space, progress=False, **{"error_constant": 0.1, **settings}
    )


def state_teleop(**settings: Any) -> StateTeleopWrapper:
    space = FeedbackSpace.from_indices([0, 1])
    return StateTeleopWrapper(linear_env(B), NoFeedback(2), space, progress=False, **settings)


def dcoach(**settings: Any) -> DCOACHWrapper:
    return DCOACHWrapper(linear_env(B), NoFeedback(2), **settings)


def refusal(make: Any, **settings: Any) -> tuple[type[BaseException], str]:
    with pytest.raises((TypeError, ValueError)) as caught:
        make(**settings)
    return caught.type, str(caught.value)


#: Settings D-COACH shares with TIPS, with bad values of every kind.
SHARED = [
    ("policy_hidden", (0,)),
    ("policy_hidden", (16, -2)),
    ("policy_hidden", 32),
    ("policy_hidden", "32"),
    ("policy_hidden", (16.0,)),
    ("learning_rate", "0.1"),
    ("learning_rate", 2.0),
    ("learning_rate", 0),
    ("learning_rate", True),
    ("learning_rate", None),
    ("batch_size", 0),
    ("batch_size", 1.5),
    ("batch_size", "16"),
    ("batch_size", True),
    ("t_update", -1),
    ("t_update", None),
    ("seed", -1),
    ("seed", 1.0),
    ("seed", "0"),
]


@pytest.mark.parametrize(("name", "value"), SHARED)
def test_dcoach_refuses_a_bad_setting_exactly_as_tips_does(name: str, value: Any) -> None:
    expected = refusal(tips, **{name: value})
    assert expected[0] is ValueError
    assert expected[1].startswith(f"{name} must be ") and repr(value) in expected[1]
    assert refusal(dcoach, **{name: value}) == expected


@pytest.mark.parametrize(
    ("name", "value"),
    [*SHARED, ("fdm_hidden", (8, "x")), ("fdm_hidden", [8, 0]), ("n_exploration_steps", -1),
     ("selector", "random"), ("selector", 3), ("exploration", "curious"), ("horizon", 0),
     ("uncertainty_weight", -0.5), ("uncertainty_weight", float("nan")),
     ("proximity_weight", "1"), ("gradient_step_size", 0.0), ("device", "no-such-device"),
     ("fdm_learning_rate", 1.0), ("cem_population", 0)],
)  # fmt: skip
def test_state_teleoperation_refuses_a_bad_setting_exactly_as_tips_does(
    name: str, value: Any
) -> None:
    expected = refusal(tips, **{name: value})
    assert expected[0] is ValueError and expected[1].startswith(f"{name} must be ")
    assert refusal(state_teleop, **{name: value}) == expected


@pytest.mark.parametrize(
    ("name", "value", "message"),
    [
        ("buffer_capacity", 0, "buffer_capacity must be an int >= 1, got 0"),
        ("n_normalisation_steps", -1, "n_normalisation_steps must be an int >= 0, got -1"),
        ("error_constant", "abc", "error_constant must be a positive number"),
        ("error_constant", [0.1, 0.1, 0.1], "one entry per feedback coordinate"),
        ("error_constant", -1.0, "finite and positive"),
    ],
)
def test_dcoach_only_settings_name_the_setting_and_the_value(
    name: str, value: Any, message: str
) -> None:
    kind, text = refusal(dcoach, **{name: value})
    assert kind is ValueError and message in text


def test_idle_is_one_of_three() -> None:
    kind, text = refusal(state_teleop, idle="sleep")
    assert kind is ValueError
    assert text == "idle must be one of ['state', 'hold', 'neutral'], got 'sleep'"


def test_good_values_are_stored_as_plain_json() -> None:
    wrapper = dcoach(policy_hidden=(np.int64(8), 4), learning_rate=np.float32(0.01), seed=3)
    assert wrapper.config["policy_hidden"] == [8, 4]
    assert type(wrapper.config["learning_rate"]) is float
    assert wrapper.config["seed"] == 3
    assert isinstance(dcoach().config["seed"], int)  # None: one is drawn and kept
