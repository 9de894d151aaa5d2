"""Gymnasium's own conformance check on TIPSWrapper around every preset, and on every TIPS/ id."""

from __future__ import annotations

import warnings
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import tips_gym
from tips_gym import FeedbackSpace, TIPSWrapper, presets
from tips_gym.feedback import NoFeedback

#: Settings that keep the model-learning phase (run again by every re-made wrapper) short.
SMALL = {
    "n_exploration_steps": 20,
    "fdm_initial_updates": 2,
    "fdm_updates_per_episode": 2,
    "n_action_samples": 16,
    "progress": False,
}

#: Presets whose env is a MuJoCo, robosuite or Box2D simulation.
SIMULATED = {"CartPole-v1": False}


def _preset_param(name: str) -> Any:
    marks = [] if not SIMULATED.get(name, True) else [pytest.mark.simulator]
    return pytest.param(name, marks=marks, id=name)


def _check(env: gym.Env[Any, Any]) -> None:
    with warnings.catch_warnings():
        # check_env says that a wrapped env is not the raw one: that is the point here.
        warnings.filterwarnings("ignore", message=".*different from the unwrapped version")
        warnings.filterwarnings("ignore", message=".*Box (observation|action) space")
        check_env(env)


@pytest.mark.parametrize("name", [_preset_param(n) for n in presets.names()])
def test_check_env_passes_on_the_wrapper_around_every_preset(
    name: str, offscreen_gl_if_robot: None
) -> None:
    wrapper = presets.make_wrapper(name, seed=0, **SMALL)
    try:
        _check(wrapper)  # the preset's simulated teacher: a nondeterministic spec
        assert wrapper.spec is not None and wrapper.spec.nondeterministic
    finally:
        wrapper.close()
    k = len(presets.get(name).space().names)
    silent = presets.make_wrapper(name, seed=0, feedback=NoFeedback(k), **SMALL)
    try:
        _check(silent)  # no feedback: every check, step determinism included
        assert silent.spec is not None and not silent.spec.nondeterministic
    finally:
        silent.close()


@pytest.fixture
def offscreen_gl_if_robot(request: pytest.FixtureRequest) -> None:
    """The robot presets render frames in check_env: they need offscreen OpenGL."""
    name = request.node.callspec.params["name"]
    if name.startswith("TIPS/") or name.startswith("Fetch"):
        request.getfixturevalue("offscreen_gl")


@pytest.mark.simulator
@pytest.mark.parametrize("env_id", sorted(i for i in gym.registry if i.startswith("TIPS/")))
def test_check_env_passes_on_every_tips_id_headless(env_id: str, offscreen_gl: None) -> None:
    env = gym.make(env_id)
    assert env.spec is not None and env.spec.max_episode_steps is not None
    try:
        check_env(env.unwrapped)
    finally:
        env.close()


def _cartpole(feedback: Any = None) -> TIPSWrapper:
    return TIPSWrapper(
        gym.make("CartPole-v1"),
        feedback or NoFeedback(1),
        FeedbackSpace.from_indices([3]),
        seed=4,
        **{"error_constant": 0.1, **SMALL},
    )


def test_gym_make_of_the_spec_re_makes_the_wrapper_on_a_new_env() -> None:
    wrapper = _cartpole()
    again = gym.make(wrapper.spec)
    assert isinstance(again, TIPSWrapper) and again is not wrapper
    assert again.config == wrapper.config
    assert again.env.unwrapped is not wrapper.env.unwrapped
    assert again.feedback is wrapper.feedback and again.space is wrapper.space
    obs, _ = again.reset(seed=0)
    _, _, _, _, info = again.step(again.predict(obs)[0])
    assert info["tips"]["substituted"] is False


def test_no_feedback_gives_a_new_array_and_a_finite_disagreement_every_step() -> None:
    wrapper = _cartpole()
    obs, _ = wrapper.reset(seed=0)
    obs, *_, first = wrapper.step(wrapper.predict(obs)[0])
    obs, *_, second = wrapper.step(wrapper.predict(obs)[0])
    assert first["tips"]["feedback"] is not second["tips"]["feedback"]
    assert first["tips"]["disagreement"] == second["tips"]["disagreement"] == 0.0
    source = NoFeedback(2)
    assert source(None, None, {}) is not source(None, None, {})


def test_the_package_is_registered_under_its_module_prefix() -> None:
    assert tips_gym.__name__ == "tips_gym"
    env = gym.make("tips_gym:TIPS/ReacherFixedTarget-v0") if _has_mujoco() else None
    if env is not None:
        assert env.spec is not None and env.spec.max_episode_steps == 50
        env.close()
    np.testing.assert_array_equal(
        [gym.spec(i).max_episode_steps for i in ("TIPS/IiwaFishing-v0", "TIPS/IiwaReach-v0")],
        [300, 100],
    )


def _has_mujoco() -> bool:
    try:
        import mujoco  # noqa: F401
    except ImportError:
        return False
    return True
