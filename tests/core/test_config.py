"""The typed configurations and their one set of rules."""

from __future__ import annotations

import dataclasses
from typing import Annotated, Any

import numpy as np
import pytest
import torch

from tips_gym.core import config as cfg
from tips_gym.core.config import (
    ActionTeleopConfig,
    Config,
    DCOACHConfig,
    PositiveInt,
    StateTeleopConfig,
    TIPSConfig,
)


@pytest.mark.parametrize(
    ("rule", "good", "stored", "bad"),
    [
        (cfg.POSITIVE_INT, np.int64(3), 3, [0, -1, 1.0, "1", True, None]),
        (cfg.NON_NEGATIVE_INT, 0, 0, [-1, 0.5, False]),
        (cfg.SIZES, (16, np.int32(8)), [16, 8], [(0,), 16, "16", (1.5,), None, (True,)]),
        (cfg.RATE, 0.5, 0.5, [0, 1, -0.1, "0.1", True, float("nan")]),
        (cfg.NON_NEGATIVE_NUMBER, 0, 0.0, [-1e-9, float("inf"), "0", None]),
        (cfg.POSITIVE_NUMBER, 1e-3, 1e-3, [0.0, -1, float("nan")]),
        (cfg.DEVICE, torch.device("cpu"), "cpu", ["no-such-device", 3.5]),
        (cfg.SEED, 7, 7, [-1, 1.0, "7"]),
        (cfg.choice("a", "b"), "b", "b", ["c", 1, None]),
    ],
)
def test_each_rule_stores_plain_values_and_names_what_it_refuses(
    rule: cfg.Rule, good: Any, stored: Any, bad: list[Any]
) -> None:
    plain = rule("x", good)
    assert plain == stored and type(plain) is type(stored)
    for value in bad:
        with pytest.raises(ValueError) as caught:
            rule("x", value)
        assert str(caught.value) == f"x must be {rule.accepts}, got {value!r}"


def test_a_seed_of_none_is_drawn_once() -> None:
    first = DCOACHConfig(error_constant=[0.1])
    assert isinstance(first.seed, int) and first.seed >= 0
    assert dataclasses.replace(first, batch_size=8).seed == first.seed


def test_the_json_form_keeps_the_declaration_order_and_is_a_copy() -> None:
    config = TIPSConfig(error_constant=[0.1], candidate_bounds=None, fdm_hidden=(8, 8), seed=0)
    plain = config.to_dict()
    assert list(plain) == list(TIPSConfig.names())
    assert plain["fdm_hidden"] == [8, 8]
    plain["fdm_hidden"].append(1)
    assert config.fdm_hidden == [8, 8]
    assert list(StateTeleopConfig.names())[-2:] == ["neutral_action", "idle"]
    assert ActionTeleopConfig.names() == ("neutral_action",)


def test_the_configuration_is_frozen() -> None:
    config = DCOACHConfig(error_constant=[0.1], seed=0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        config.batch_size = 3  # type: ignore[misc]


@pytest.mark.parametrize(
    ("settings", "match"),
    [
        ({"exploration": "disagreement"}, "needs an FDM ensemble"),
        ({"cem_elites": 20, "cem_population": 10}, "must not exceed cem_population"),
    ],
)
def test_combinations_are_checked_after_the_fields(settings: dict[str, Any], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        TIPSConfig(error_constant=[0.1], candidate_bounds=None, seed=0, **settings)


def test_the_first_bad_field_in_declaration_order_is_named() -> None:
    with pytest.raises(ValueError, match=r"^batch_size"):
        DCOACHConfig(error_constant=[0.1], batch_size=0, t_update=0)


def test_a_field_without_a_rule_is_a_programming_error() -> None:
    @dataclasses.dataclass(frozen=True)
    class Broken(Config):
        fine: PositiveInt = 1
        plain: int = 2

    with pytest.raises(TypeError, match="plain must declare one Rule"):
        Broken()


def test_a_new_configuration_declares_its_rules_in_its_types() -> None:
    @dataclasses.dataclass(frozen=True)
    class Mine(Config):
        steps: PositiveInt = 3
        mode: Annotated[str, cfg.choice("fast", "slow")] = "fast"

    assert Mine(steps=np.int64(4)).to_dict() == {"steps": 4, "mode": "fast"}
    with pytest.raises(ValueError, match=r"mode must be one of \['fast', 'slow'\], got 'x'"):
        Mine(mode="x")


@pytest.mark.parametrize(
    ("value", "match"),
    [
        ("abc", "positive number or one per feedback coordinate"),
        ([0.1, 0.2, 0.3], r"one entry per feedback coordinate \('a', 'b'\) \(shape \(2,\)\)"),
        ([0.1, -0.2], "finite and positive"),
        (float("nan"), "finite and positive"),
    ],
)
def test_the_error_constant_is_one_positive_number_per_coordinate(value: Any, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        cfg.error_constant(value, ("a", "b"))


def test_the_error_constant_is_broadcast_in_the_type_asked_for() -> None:
    e = cfg.error_constant(0.1, ("a", "b"), dtype=np.float32)
    assert e.dtype == np.float32 and e.tolist() == [np.float32(0.1)] * 2
    assert cfg.error_constant([0.1, 0.2], ("a", "b")).tolist() == [0.1, 0.2]
