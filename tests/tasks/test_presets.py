from __future__ import annotations

import dataclasses
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from tips_gym import TIPSWrapper, presets
from tips_gym.feedback import NoFeedback, StateTeacher
from tips_gym.tasks import registry

pytestmark = pytest.mark.simulator


def test_names_include_cartpole() -> None:
    names = presets.names()
    assert "CartPole-v1" in names
    assert names == sorted(names)
    for name in names:
        assert presets.get(name).env_id == name


def test_unknown_id_lists_the_presets() -> None:
    with pytest.raises(ValueError, match="NoSuchEnv-v0") as exc:
        presets.get("NoSuchEnv-v0")
    for name in presets.names():
        assert name in str(exc.value)


def test_cartpole_settings_are_table_1() -> None:
    preset = presets.get("CartPole-v1")
    assert preset.wrapper == {
        "error_constant": 0.1,
        "n_action_samples": 10,
        "n_exploration_steps": 500,
        "max_exploration_steps": 0,  # the paper's fixed model-learning phase
        "t_update": 10,
        "fdm_hidden": (16, 16),
        "policy_hidden": (16, 16),
        "learning_rate": 0.005,
        "batch_size": 16,
    }
    assert preset.return_range == (0.0, 500.0)
    assert preset.space().names == ("pole_tip_velocity",)


def cartpole_states() -> list[np.ndarray]:
    rng = np.random.default_rng(0)
    states = [np.zeros(4)]
    states += [rng.uniform([-2, -1, -0.2, -1.5], [2, 1, 0.2, 1.5]) for _ in range(6)]
    return states


def step_from(env: gym.Env[Any, Any], state: np.ndarray, action: int) -> np.ndarray:
    env.reset(seed=0)
    env.unwrapped.state = state.copy()  # type: ignore[attr-defined]
    obs, *_ = env.step(action)
    return np.asarray(obs, dtype=np.float64)


@pytest.mark.parametrize("state", cartpole_states(), ids=lambda s: np.array2string(s, 2))
def test_cartpole_feedback_coordinate_responds_within_one_step(state: np.ndarray) -> None:
    preset = presets.get("CartPole-v1")
    space = preset.space()
    env = gym.make("CartPole-v1")
    left, right = step_from(env, state, 0), step_from(env, state, 1)
    tip = space(np.stack([left, right]))
    assert tip.shape == (2, 1)
    assert abs(tip[1, 0] - tip[0, 0]) > 10 * preset.teacher_threshold
    # ... and beats the error constant, so one unit of feedback can be realised
    assert abs(tip[1, 0] - tip[0, 0]) > preset.wrapper["error_constant"]
    # Why a velocity: explicit Euler leaves the next positions equal for both actions.
    np.testing.assert_allclose(left[[0, 2]], right[[0, 2]])


def test_cartpole_tip_velocity_is_cart_plus_pole_rotation() -> None:
    space = presets.get("CartPole-v1").space()
    obs = np.array([[0.0, 0.5, 0.0, 2.0], [1.0, -0.5, np.pi / 3, 1.0]])
    np.testing.assert_allclose(space(obs)[:, 0], [2.5, -0.5 + 0.5 * 1.0], atol=1e-12)


def test_normalise_maps_the_return_range_onto_0_1() -> None:
    preset = presets.get("CartPole-v1")
    assert preset.normalise(500) == 1
    assert preset.normalise(0) == 0
    assert preset.normalise(250) == pytest.approx(0.5)


def test_make_wrapper_uses_the_preset_and_a_state_teacher() -> None:
    wrapper = presets.make_wrapper("CartPole-v1", seed=4, progress=False)
    assert isinstance(wrapper, TIPSWrapper)
    assert isinstance(wrapper.feedback, StateTeacher)
    assert wrapper.space.names == ("pole_tip_velocity",)
    assert wrapper.config["n_action_samples"] == 10
    assert wrapper.config["fdm_hidden"] == [16, 16]
    assert wrapper.config["policy_hidden"] == [16, 16]
    assert wrapper.config["batch_size"] == 16
    assert wrapper.config["seed"] == 4
    assert wrapper.error_constant.tolist() == [0.1]
    assert wrapper.unwrapped.spec is not None and wrapper.unwrapped.spec.id == "CartPole-v1"
    wrapper.close()


def test_make_wrapper_overrides_and_other_feedback() -> None:
    source = NoFeedback(1)
    wrapper = presets.make_wrapper(
        "CartPole-v1", feedback=source, n_exploration_steps=50, progress=False
    )
    assert wrapper.feedback is source
    assert wrapper.config["n_exploration_steps"] == 50
    assert wrapper.config["t_update"] == 10
    wrapper.close()


def test_make_teacher_follows_the_noise_preset() -> None:
    env = gym.make("CartPole-v1")
    expert = presets.make_teacher(env, "CartPole-v1", "expert", seed=0)
    non_expert = presets.make_teacher(env, "CartPole-v1", "non_expert", seed=0)
    assert isinstance(expert, StateTeacher) and isinstance(non_expert, StateTeacher)
    assert expert.noise != non_expert.noise
    np.testing.assert_allclose(expert.threshold, [presets.get("CartPole-v1").teacher_threshold])


def test_register_resolves_an_entry_point_on_first_use(monkeypatch: pytest.MonkeyPatch) -> None:
    import sys
    import types

    calls: list[str] = []
    module = types.ModuleType("fake_preset_module")

    def preset() -> presets.Preset:
        calls.append("built")
        return dataclasses.replace(presets.get("CartPole-v1"), env_id="Fake-v0")

    module.preset = preset  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "fake_preset_module", module)
    monkeypatch.setattr(registry, "_PRESETS", dict(registry._PRESETS))
    presets.register("Fake-v0", "fake_preset_module:preset")
    assert "Fake-v0" in presets.names()
    assert calls == []  # nothing is imported or built at registration
    assert presets.get("Fake-v0").env_id == "Fake-v0"
    assert presets.get("Fake-v0") is presets.get("Fake-v0")
    assert calls == ["built"]
    with pytest.raises(ValueError, match="already has a preset"):
        presets.register("Fake-v0", "fake_preset_module:preset")
    with pytest.raises(ValueError, match="module:function"):
        presets.register("Other-v0", "no_colon")


def test_an_entry_point_that_returns_another_preset_is_refused(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import sys
    import types

    module = types.ModuleType("wrong_preset_module")
    module.preset = lambda: presets.get("CartPole-v1")  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "wrong_preset_module", module)
    monkeypatch.setattr(registry, "_PRESETS", dict(registry._PRESETS))
    presets.register("Wrong-v0", "wrong_preset_module:preset")
    with pytest.raises(TypeError, match="returned"):
        presets.get("Wrong-v0")


@pytest.mark.parametrize(
    ("env_id", "n_e", "e", "n_a", "extra", "coordinates", "dcoach_e"),
    [
        # Reacher holds 5 steps toward their change: 5 times one step's 8 mm
        ("TIPS/ReacherFixedTarget-v0", 10_000, 0.04, 500, {"candidate_bounds": 0.4, "horizon": 5},
         ["fingertip_x", "fingertip_y"], 0.15),
        ("LunarLanderContinuous-v3", 20_000, 0.15, 500, {
            # the authors' code where the paper is silent (models/tips_lunarlandercont.py)
            "zero_targets": ["vertical_velocity", "angular_velocity"],
            "fixed_actions": [[[-1, 0], [-1.0, 0.0]]],  # "down" alone: no engine
            "policy_updates": 5, "full_batches": True,
            "exploration_period": 5, "exploration_between": "hold",
            "selection_norm": "l1", "normalise": False,
         }, ["vertical_velocity", "angular_velocity"], 1.0),
    ],
)  # fmt: skip
def test_continuous_tasks_have_table_1_settings(
    env_id: str, n_e: int, e: float, n_a: int, extra: dict, coordinates: list, dcoach_e: float
) -> None:
    # Table 1, with the candidate bounds and D-COACH's e of the authors' implementation
    # (and, for LunarLander, the authors' rules where the paper is silent).
    preset = presets.get(env_id)
    assert preset.wrapper == {
        "error_constant": e,
        "n_action_samples": n_a,
        "n_exploration_steps": n_e,
        "max_exploration_steps": 0,  # the paper's fixed model-learning phase
        "t_update": 10,
        "fdm_hidden": (64, 64),
        "policy_hidden": (32, 32),
        "learning_rate": 0.005,
        "batch_size": 32,
        **extra,
    }
    assert list(preset.space().names) == coordinates
    assert preset.dcoach_error_constant == dcoach_e
    low, high = preset.return_range
    assert low < high


def test_lunar_lander_feedback_is_on_the_vertical_and_angular_velocity() -> None:
    env = gym.make("LunarLanderContinuous-v3")
    obs, _ = env.reset(seed=0)
    space = presets.get("LunarLanderContinuous-v3").space()
    np.testing.assert_array_equal(space(obs[None])[0], obs[[3, 5]])


def test_reacher_target_is_fixed_and_its_fingertip_coordinates_are_the_tips() -> None:
    from tips_gym.tasks.reacher import TARGET

    env = gym.make("TIPS/ReacherFixedTarget-v0")
    space = presets.get("TIPS/ReacherFixedTarget-v0").space()
    starts = []
    for seed in range(3):
        obs, _ = env.reset(seed=seed)
        np.testing.assert_allclose(obs[4:6], TARGET)
        tip = env.unwrapped.get_body_com("fingertip")[:2]  # type: ignore[attr-defined]
        np.testing.assert_allclose(space(obs[None])[0], tip, atol=1e-9)
        starts.append(obs[:4])
    assert not np.allclose(starts[0], starts[1])  # the arm's start is still random
    again, _ = env.reset(seed=0)
    np.testing.assert_array_equal(again[:4], starts[0])


def test_reacher_torques_move_the_fingertip_within_one_step() -> None:
    """Opposite torques move the tip apart by more than the teacher's threshold at once.

    From the stretched start pose the tip moves tangentially (mostly in y); which
    coordinate responds depends on the pose.
    """
    from tips_gym.feedback.lookahead import SimulatorLookahead

    preset = presets.get("TIPS/ReacherFixedTarget-v0")
    env = gym.make("TIPS/ReacherFixedTarget-v0")
    space = preset.space()
    for seed in range(3):
        env.reset(seed=seed)
        look = SimulatorLookahead(env)
        for torque in ([1, 0], [0, 1]):
            a = np.array(torque, np.float32)
            apart = space(look(a)[None])[0] - space(look(-a)[None])[0]
            assert np.linalg.norm(apart) > 10 * preset.teacher_threshold


def test_reacher_holds_five_steps_and_its_velocity_variant_one() -> None:
    from tips_gym.tasks.reacher import HELD_STEPS, ONE_STEP, STEP_ERROR, VELOCITY_ID

    position, velocity = presets.get("TIPS/ReacherFixedTarget-v0"), presets.get(VELOCITY_ID)
    assert position.wrapper["horizon"] == HELD_STEPS == 5
    assert position.wrapper["error_constant"] == pytest.approx(HELD_STEPS * STEP_ERROR)
    assert ONE_STEP == {"error_constant": 0.008, "horizon": 1}
    assert position.step_error == STEP_ERROR  # what the teachers and the checks look at
    assert position.teacher_threshold == pytest.approx(STEP_ERROR / 10)  # a tenth of one step's
    cartpole = presets.get("CartPole-v1")
    assert cartpole.step_error == cartpole.wrapper["error_constant"]  # one step: as it is
    assert (velocity.wrapper["horizon"], velocity.wrapper["error_constant"]) == (1, 0.1)
