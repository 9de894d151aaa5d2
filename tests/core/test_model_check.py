"""The model-learning report: held-out error, a phase that sizes itself, ``e="auto"``."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pytest
import torch
from testing_env import ScriptedFeedback, linear_env

from tips_gym import FeedbackSpace, TIPSWrapper, presets, runs
from tips_gym.core.actions import make_codec
from tips_gym.core.buffers import ExperienceBuffer
from tips_gym.core.change import calibrate_error_constant, one_step_change
from tips_gym.core.model_check import (
    AUTO_ERROR_SCALE,
    ModelReport,
    coordinate_change,
    coordinate_error,
)
from tips_gym.core.models import ForwardDynamicsModel

B = np.array([[1.0, 0.5], [0.0, 1.0]])
SPACE = FeedbackSpace.from_indices([0, 1], names=["x", "v"])


def linear_fdm(bias: float = 0.0) -> ForwardDynamicsModel:
    """``s' = s + B a (+ bias)``: exact for the linear env (actions encoded in [-1, 1])."""
    fdm = ForwardDynamicsModel(2, 2, hidden=())
    with torch.no_grad():
        fdm.net[0].weight.copy_(torch.as_tensor(np.concatenate([np.zeros((2, 2)), B], axis=1)))
        fdm.net[0].bias.fill_(bias)
    return fdm


def transitions(n: int, seed: int = 0) -> ExperienceBuffer:
    rng = np.random.default_rng(seed)
    buffer = ExperienceBuffer(n, 2, 2)
    for _ in range(n):
        s, a = rng.uniform(-1, 1, 2), rng.uniform(-1, 1, 2)
        buffer.add(s, a, s + B @ a)
    return buffer


def columns(flat: np.ndarray) -> np.ndarray:
    return flat[:, [0, 1]].astype(np.float64)


def test_the_error_is_a_percentile_of_the_miss_per_coordinate() -> None:
    codec = make_codec(linear_env(B).action_space, None)
    batch = transitions(200).all()
    exact = coordinate_error(linear_fdm(), codec, columns, batch, torch.device("cpu"))
    shifted = coordinate_error(linear_fdm(0.25), codec, columns, batch, torch.device("cpu"))
    np.testing.assert_allclose(exact, 0.0, atol=1e-5)
    np.testing.assert_allclose(shifted, 0.25, rtol=1e-4)
    change = coordinate_change(columns, batch)
    expected = np.sqrt(np.mean((batch.next_observations - batch.observations) ** 2, axis=0))
    np.testing.assert_allclose(change, expected, rtol=1e-6)


def test_a_rare_step_no_model_foresees_does_not_hide_the_ordinary_ones() -> None:
    codec = make_codec(linear_env(B).action_space, None)
    buffer = transitions(100)
    buffer._data["next_observations"][0] += 50.0  # one wall hit in a hundred steps
    error = coordinate_error(linear_fdm(), codec, columns, buffer.all(), torch.device("cpu"))
    assert np.all(error < 1e-4)


def test_rounds_stop_when_the_error_falls_by_less_than_a_tenth() -> None:
    report = ModelReport(["x"])
    assert report.improving()
    report.add_round(100, np.array([1.0]), np.array([1.0]))
    assert report.improving()  # one measurement: nothing to compare yet
    report.add_round(200, np.array([0.8]), np.array([1.0]))
    assert report.improving()
    report.add_round(300, np.array([0.75]), np.array([1.0]))
    assert not report.improving()  # 0.75 is not 10 % below 0.8
    scaled = ModelReport(["x"])  # relative to each round's own change
    scaled.add_round(100, np.array([1.0]), np.array([1.0]))
    scaled.add_round(200, np.array([1.0]), np.array([2.0]))
    assert scaled.improving()


def test_too_large_needs_the_last_measurements_all_above_half_of_e() -> None:
    report = ModelReport(["x", "v"])
    e = np.array([1.0, 1.0])
    report.add_episode(0, np.array([0.6, 0.1]))
    assert report.too_large(e) == ("x",)
    assert report.too_large(e, last=2) == ()  # one episode: not yet
    report.add_episode(1, np.array([0.4, 0.7]))
    assert report.too_large(e, last=2) == ()
    report.add_episode(2, np.array([0.9, 0.8]))
    assert report.too_large(e, last=2) == ("v",)


def _teach(wrapper: TIPSWrapper, episodes: int) -> list[dict]:
    out = []
    for episode in range(episodes):
        obs, _ = wrapper.reset(seed=episode)
        done = False
        while not done:
            obs, _, terminated, truncated, _ = wrapper.step(wrapper.predict(obs)[0])
            done = terminated or truncated
        out.append(wrapper.last_episode)
    return out


def _wrapper(**options) -> TIPSWrapper:
    settings = {"progress": False, "seed": 0, "fdm_initial_updates": 100, **options}
    return TIPSWrapper(
        linear_env(B),
        ScriptedFeedback([[1, 0]] * 1000),
        SPACE,
        **{"error_constant": 0.1, **settings},
    )


def test_a_fixed_phase_explores_exactly_n_steps_and_measures_no_round() -> None:
    wrapper = _wrapper(n_exploration_steps=60, max_exploration_steps=0)
    wrapper.learn_model()
    assert wrapper.model_report.explored == 60 and wrapper.model_report.rounds == []
    assert len(wrapper.experience) == 60


def test_a_phase_that_sizes_itself_explores_in_rounds_within_the_cap() -> None:
    never = _wrapper(n_exploration_steps=50, max_exploration_steps=120, fdm_initial_updates=0)
    never.learn_model()  # an untrained model does not improve: two rounds, then stop
    report = never.model_report
    assert [r["steps"] for r in report.rounds] == [100, 120][: len(report.rounds)]
    assert report.explored == len(never.experience) <= 120
    learning = _wrapper(n_exploration_steps=50, max_exploration_steps=130)
    learning.learn_model()
    steps = [r["steps"] for r in learning.model_report.rounds]
    assert steps[0] == 100 and steps[-1] <= 130 and learning.model_report.explored == steps[-1]
    assert all(len(r["error"]) == 2 for r in learning.model_report.rounds)


def test_rounds_of_one_walk_store_what_one_long_phase_stores() -> None:
    rounds = _wrapper(n_exploration_steps=40, max_exploration_steps=400, fdm_initial_updates=0)
    rounds.learn_model()
    n = rounds.model_report.explored
    assert n > 40
    one = _wrapper(n_exploration_steps=n, max_exploration_steps=0, fdm_initial_updates=0)
    one.learn_model()
    for name in ("observations", "actions", "next_observations"):
        np.testing.assert_array_equal(
            getattr(rounds.experience.all(), name), getattr(one.experience.all(), name)
        )


def test_a_cap_at_or_below_n_keeps_the_papers_phase() -> None:
    for cap in (0, 10, 50):
        wrapper = _wrapper(n_exploration_steps=50, max_exploration_steps=cap)
        wrapper.learn_model()
        assert wrapper.model_report.explored == 50 and wrapper.model_report.rounds == []


def test_the_default_sizes_itself_and_the_presets_keep_the_papers_phase() -> None:
    assert _wrapper().config["max_exploration_steps"] == 4000  # 8 x the default 500
    assert _wrapper(n_exploration_steps=50).config["max_exploration_steps"] == 400
    for env_id in ("CartPole-v1", "TIPS/ReacherFixedTarget-v0", "LunarLanderContinuous-v3"):
        assert presets.get(env_id).wrapper["max_exploration_steps"] == 0


def test_each_episode_reports_the_error_on_its_own_transitions_before_training() -> None:
    wrapper = _wrapper(n_exploration_steps=40, max_exploration_steps=0, fdm_updates_per_episode=0)
    rows = _teach(wrapper, 2)
    for row in rows:
        assert len(row["model_error"]) == 2
    batch = wrapper.experience.latest(rows[-1]["steps"])
    again = coordinate_error(
        wrapper.fdm, wrapper.realiser.codec, columns, batch, torch.device("cpu")
    )
    np.testing.assert_allclose(rows[-1]["model_error"], again, rtol=1e-6)
    assert [e["episode"] for e in wrapper.model_report.episodes] == [0, 1]


def test_auto_sizes_e_from_the_exploration_and_records_it_in_the_config() -> None:
    wrapper = _wrapper(error_constant="auto", n_exploration_steps=80)
    assert wrapper.config["error_constant"] == "auto"
    wrapper.learn_model()
    change = coordinate_change(columns, wrapper.experience.all())
    np.testing.assert_allclose(wrapper.error_constant, AUTO_ERROR_SCALE * change)
    assert wrapper.config["error_constant"] == wrapper.error_constant.tolist()
    state = wrapper.state_dict()
    again = _wrapper(error_constant="auto", n_exploration_steps=80)
    again.load_state_dict(state)  # a resumed "auto" run keeps the e it was sized with
    np.testing.assert_array_equal(again.error_constant, wrapper.error_constant)
    assert again.model_report.explored == wrapper.model_report.explored > 80


def test_without_a_preset_e_defaults_to_auto_and_the_presets_keep_their_numbers() -> None:
    made = TIPSWrapper(linear_env(B), ScriptedFeedback([[1, 0]]), SPACE, progress=False, seed=0,
                       n_exploration_steps=80, fdm_initial_updates=100)  # fmt: skip
    assert made.config["error_constant"] == "auto"
    made.learn_model()
    change = coordinate_change(columns, made.experience.all())
    np.testing.assert_allclose(made.error_constant, AUTO_ERROR_SCALE * change)
    assert made.config["n_action_samples"] == 10
    with pytest.raises(ValueError, match=r"auto.*trained fdm.*give error_constant as a number"):
        TIPSWrapper(linear_env(B), ScriptedFeedback([[1, 0]]), SPACE, fdm=linear_fdm())
    cartpole = presets.make_wrapper("CartPole-v1", feedback=ScriptedFeedback([[0]]), seed=0)
    assert cartpole.config["error_constant"] == [0.1]  # the paper's, as before


def test_auto_is_refused_where_it_cannot_be_sized() -> None:
    with pytest.raises(ValueError, match=r"or 'auto' \(sized from the exploration\), got 'Auto'"):
        _wrapper(error_constant="Auto")
    with pytest.raises(ValueError, match=r"auto.*trained fdm"):
        _wrapper(error_constant="auto", fdm=linear_fdm())
    frozen = np.zeros((2, 2))  # actions move nothing
    env = linear_env(frozen)
    wrapper = TIPSWrapper(env, ScriptedFeedback([[1, 0]]), SPACE, "auto", progress=False,
                          seed=0, n_exploration_steps=20, fdm_initial_updates=0)  # fmt: skip
    env.reset(seed=0)
    with pytest.raises(RuntimeError, match=r"\['x', 'v'\] did not change in \d+ exploration"):
        wrapper.learn_model()


def test_a_model_too_poor_for_e_is_warned_about_once() -> None:
    wrapper = _wrapper(
        error_constant=1e-4, n_exploration_steps=20, fdm_initial_updates=0,
        fdm_updates_per_episode=0,
    )  # fmt: skip
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        _teach(wrapper, 4)
    said = [str(w.message) for w in caught if "held-out error" in str(w.message)]
    assert len(said) == 1 and "twice in a row" in said[0] and "max_exploration_steps" in said[0]


def _poor(**options) -> TIPSWrapper:
    """A model far too poor for its e: untrained (the phase stops after two rounds)."""
    settings = {"error_constant": 1e-4, "n_exploration_steps": 20, "fdm_initial_updates": 0,
                "fdm_updates_per_episode": 0, "max_exploration_steps": 100,
                "keep_exploring": True, **options}  # fmt: skip
    return _wrapper(**settings)


def test_a_model_still_too_poor_explores_between_episodes_within_the_cap() -> None:
    wrapper = _poor(max_exploration_steps=140)
    wrapper.learn_model()
    phase = wrapper.model_report.explored
    assert phase <= 100  # an untrained model stops improving within a few rounds
    rows = _teach(wrapper, 8)
    report = wrapper.model_report
    between = [(r["episode"], r["steps"]) for r in report.rounds if "episode" in r]
    # after episode 0 the phase's last round and episode 0 are both too large; each round
    # explores N_e = 20 steps, until the cap
    assert between == [(i, phase + 20 * (i + 1)) for i in range((140 - phase) // 20)]
    assert report.explored == 140
    assert len(wrapper.experience) == 140 + sum(row["steps"] for row in rows)


def test_by_default_a_good_model_or_the_papers_phase_does_not_explore_between_episodes() -> None:
    assert _wrapper().config["keep_exploring"] is False
    cases = (_poor(keep_exploring=False), _poor(error_constant=100.0),
             _poor(max_exploration_steps=0))  # fmt: skip
    for wrapper in cases:
        rows = _teach(wrapper, 3)
        report = wrapper.model_report
        assert not [r for r in report.rounds if "episode" in r]
        assert len(wrapper.experience) == report.explored + sum(row["steps"] for row in rows)


def test_without_keep_exploring_a_reset_does_not_wait_for_the_fdm_update() -> None:
    wrapper = _poor(keep_exploring=False, fdm_updates_per_episode=50)
    _teach(wrapper, 1)
    lane, joins = wrapper.realiser.lane, []
    join = lane.join
    lane.join = lambda: joins.append(1) or join()  # type: ignore[method-assign]
    wrapper.reset(seed=1)  # the update after episode 0 goes on beside this reset
    assert joins == []
    lane.join = join  # type: ignore[method-assign]


def test_a_reset_without_a_new_episode_does_not_explore_again() -> None:
    wrapper = _poor()
    wrapper.learn_model()
    phase = wrapper.model_report.explored
    _teach(wrapper, 1)
    wrapper.reset(seed=5)
    explored = wrapper.model_report.explored
    assert explored == phase + 20
    wrapper.reset(seed=6)  # no step since: no new measurement
    assert wrapper.model_report.explored == explored


def test_between_episodes_half_the_steps_take_the_policys_action() -> None:
    wrapper = _poor(n_exploration_steps=200, max_exploration_steps=1000)
    _teach(wrapper, 1)
    marker = np.array([0.25, -0.5], dtype=np.float32)
    explored = wrapper.model_report.explored
    n = wrapper.realiser.explore_more(wrapper.env, lambda flat: marker)
    assert n == 200 and wrapper.model_report.explored == explored + 200
    actions = wrapper.experience.latest(n).actions
    share = np.mean(np.all(np.isclose(actions, marker), axis=1))
    assert 0.35 < share < 0.65  # POLICY_SHARE = 0.5 of 200 steps


def test_a_resumed_run_explores_between_episodes_as_the_uninterrupted_one() -> None:
    whole = _poor()
    _teach(whole, 3)
    first = _poor()
    _teach(first, 1)
    resumed = _poor()
    resumed.load_state_dict(first.state_dict())
    for episode in (1, 2):
        obs, _ = resumed.reset(seed=episode)
        done = False
        while not done:
            obs, _, terminated, truncated, _ = resumed.step(resumed.predict(obs)[0])
            done = terminated or truncated
    assert resumed.model_report.rounds == whole.model_report.rounds
    for name in ("observations", "actions", "next_observations"):
        np.testing.assert_array_equal(
            getattr(resumed.experience.all(), name), getattr(whole.experience.all(), name)
        )


def test_a_run_folder_keeps_the_model_report(tmp_path: Path) -> None:
    overrides = {"n_exploration_steps": 50, "max_exploration_steps": 150,
                 "fdm_initial_updates": 50, "fdm_updates_per_episode": 20}  # fmt: skip
    run = runs.teach("CartPole-v1", episodes=2, out=tmp_path / "run", quiet=True,
                     overrides=overrides)  # fmt: skip
    model = json.loads((run / runs.MODEL).read_text())
    assert model["names"] and model["explored"] >= 100 and model["rounds"]
    assert [e["episode"] for e in model["episodes"]] == [0, 1]
    assert model["error"] == model["episodes"][-1]["error"]


class TowardZero:
    """Feedback that asks each coordinate back toward 0 (a deadband of 0.05)."""

    def reset(self, obs, info) -> None:
        pass

    def __call__(self, obs, action, info) -> np.ndarray:
        return -np.sign(np.where(np.abs(obs) > 0.05, obs, 0.0)).astype(np.int8)

    def close(self) -> None:
        pass


def test_calibration_keeps_the_scale_whose_teaching_episodes_return_more() -> None:
    def make():
        env = linear_env(0.1 * B)
        env.step = _distance_reward(env.step)
        return env

    found = calibrate_error_constant(
        make, TowardZero(), SPACE, scales=(0.5, 3.0), episodes=2, seed=0,
        n_exploration_steps=50, fdm_initial_updates=200,
    )  # fmt: skip
    rms = np.asarray(one_step_change(make(), SPACE, seed=0)["rms"])
    for scale, error in zip(found["scales"], found["error_constants"], strict=True):
        np.testing.assert_allclose(error, scale * rms)
    best = int(np.argmax(found["teaching_returns"]))
    assert found["scale"] == found["scales"][best]
    assert found["error_constant"] == found["error_constants"][best]
    assert len(set(found["teaching_returns"])) == 2  # the two scales taught differently
    with pytest.raises(ValueError, match="scales must be positive"):
        calibrate_error_constant(make, TowardZero(), SPACE, scales=(0.0,))
    with pytest.raises(ValueError, match="episodes must be an int >= 1"):
        calibrate_error_constant(make, TowardZero(), SPACE, episodes=0)


def _distance_reward(step):
    def stepped(action):
        obs, _, terminated, truncated, info = step(action)
        return obs, -float(np.abs(obs).sum()), terminated, truncated, info

    return stepped


def test_the_window_shows_the_error_in_units_of_e_and_warns_in_colour() -> None:
    pytest.importorskip("pygame", reason="pygame: pip install pygame-ce")
    from tips_gym.runs import window

    assert window._model_line({}) == "model error -"
    assert window._model_line({"model_error_e": 0.123}) == "model error 0.12 e"
    assert window._model_colour({"model_error_e": 0.7}) != window._model_colour(
        {"model_error_e": 0.1}
    )


def test_the_line_during_exploration_shows_the_rounds_change_not_nan() -> None:
    report = ModelReport(["x", "v"])
    assert report.line(np.array([0.1, 0.2])) == "held-out error: not measured yet"
    report.add_round(100, np.array([0.01, 0.02]), np.array([0.05, 0.5]))
    line = report.line(np.array([0.1, 0.2]))
    assert "nan" not in line
    assert line == "held-out error x 0.01 (step 0.05, e 0.1), v 0.02 (step 0.5, e 0.2)"
    report.change = [0.06, 0.4]  # the phase's own, once it ended
    assert "(step 0.06, e 0.1)" in report.line(np.array([0.1, 0.2]))
