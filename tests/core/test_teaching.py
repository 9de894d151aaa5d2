"""The teaching wrappers' base: a method made of hooks gets the whole skeleton."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest
from testing_env import ScriptedFeedback, linear_env

from tips_gym.core.config import Config, PositiveInt
from tips_gym.core.protocol import Control, TipsInfo
from tips_gym.core.teaching import TeachingWrapper, check_source


@dataclasses.dataclass(frozen=True)
class EchoConfig(Config):
    scale: PositiveInt = 2


class Echo(TeachingWrapper):
    """With feedback, executes ``scale * h`` instead of the agent's action; logs hooks."""

    def __init__(self, env: Any, source: Any, **settings: Any) -> None:
        super().__init__(env, source, ("x", "y"), EchoConfig(**settings))
        self.calls: list[str] = []
        self.model_ready = False

    def predict(self, obs: Any) -> Any:
        return np.zeros(2, np.float32)

    def learn_model(self) -> None:
        self.calls.append("learn_model")
        self.model_ready = True

    def _begin(self, obs: Any) -> None:
        self.calls.append("begin")

    def _act(self, tips: TipsInfo, h: np.ndarray | None) -> None:
        if h is not None and h.any():
            tips["action"] = (self.config["scale"] * h).astype(np.float32)
            tips["substituted"] = True

    def _observe(self, obs: Any, h: np.ndarray | None, done: bool) -> None:
        self.calls.append(f"observe(done={done})")

    def _learn_after_episode(self) -> float:
        self.calls.append("after_episode")
        return 0.5


def test_hooks_run_in_the_skeletons_order() -> None:
    wrapper = Echo(linear_env(np.eye(2), horizon=2), ScriptedFeedback([[1, 0], [0, 0]]))
    obs, _ = wrapper.reset(seed=0)
    _, _, _, _, info = wrapper.step(np.ones(2, np.float32))
    np.testing.assert_array_equal(info["tips"]["action"], [2.0, 0.0])
    assert info["tips"]["substituted"] and info["tips"]["desired"] is None
    assert info["tips"]["disagreement"] == 0.0 and info["tips"]["control"] == "none"
    _, _, _, truncated, info = wrapper.step(np.ones(2, np.float32))
    assert truncated and not info["tips"]["substituted"]
    np.testing.assert_array_equal(info["tips"]["action"], [1.0, 1.0])  # the agent's
    assert wrapper.calls == [
        "learn_model", "begin", "observe(done=False)", "observe(done=True)", "after_episode",
    ]  # fmt: skip
    summary = wrapper.last_episode
    assert summary["steps"] == 2 and summary["feedback_steps"] == 1
    assert summary["fdm_loss"] == 0.5 and summary["demonstrations"] == 2
    assert np.isnan(summary["policy_loss"]) and summary["skipped_nonfinite"] == 0


def test_nan_feedback_reports_zeros_and_is_not_acted_on() -> None:
    wrapper = Echo(linear_env(np.eye(2)), ScriptedFeedback([[np.nan, 1.0]]))
    wrapper.reset(seed=0)
    tips = wrapper.step(np.ones(2, np.float32))[4]["tips"]
    np.testing.assert_array_equal(tips["feedback"], [0, 0])
    assert tips["feedback"].dtype == np.int8 and not tips["substituted"]
    tips["feedback"][0] = 1  # each step's info owns its array: the next one is unchanged
    following = wrapper.step(np.ones(2, np.float32))[4]["tips"]["feedback"]
    np.testing.assert_array_equal(following, [0, 0])


def test_the_settings_are_the_configurations_json() -> None:
    wrapper = Echo(linear_env(np.eye(2)), ScriptedFeedback([[0, 0]]), scale=3)
    assert wrapper.config == {"scale": 3} and wrapper.settings.scale == 3  # type: ignore[attr-defined]
    assert wrapper.feedback_names == ("x", "y")


def test_a_quit_request_truncates_and_is_remembered() -> None:
    class Quitter(ScriptedFeedback):
        def control(self) -> Control:
            return Control.QUIT

    wrapper = Echo(linear_env(np.eye(2)), Quitter([[0, 0]]))
    wrapper.reset(seed=0)
    *_, truncated, info = wrapper.step(np.zeros(2, np.float32))
    assert truncated and wrapper.quit_requested and info["tips"]["control"] == "quit"
    with pytest.raises(RuntimeError, match="call reset"):
        wrapper.step(np.zeros(2, np.float32))


def test_a_source_without_the_protocol_is_refused() -> None:
    with pytest.raises(TypeError, match=r"lacks \['reset', 'close'\]"):
        check_source(lambda obs, action, info: np.zeros(1))
