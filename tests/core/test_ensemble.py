"""The FDM ensemble: members, bootstrap training, disagreement, exploration, wrapper options."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium import spaces
from testing_env import ScriptedFeedback, linear_env

from tips_gym import FeedbackSpace, TIPSWrapper
from tips_gym.core.actions import make_codec
from tips_gym.core.buffers import ExperienceBuffer
from tips_gym.core.ensemble import EnsembleDynamicsModel, build_dynamics_model, member_predictions
from tips_gym.core.exploration import DisagreementExplorer, state_disagreement
from tips_gym.core.learners import DynamicsLearner
from tips_gym.core.models import ForwardDynamicsModel
from tips_gym.core.selection import UniformSelector
from tips_gym.feedback import NoFeedback
from tips_gym.study.selection_studies import HeldActionLookahead, exploration_study

B = np.array([[1.0, 0.5], [0.0, 1.0]])
SMALL = {"n_exploration_steps": 60, "fdm_initial_updates": 20, "progress": False, "seed": 0}


def linear_ensemble(columns: list[np.ndarray]) -> EnsembleDynamicsModel:
    """Member ``i`` predicts ``s' = s + columns[i] @ a`` exactly."""
    obs_dim, act_dim = columns[0].shape
    fdm = EnsembleDynamicsModel(obs_dim, act_dim, hidden=(), members=len(columns))
    with torch.no_grad():
        for net, Bi in zip(fdm.nets, columns, strict=True):
            weight = np.concatenate([np.zeros((obs_dim, obs_dim)), Bi], 1)
            net[0].weight.copy_(torch.as_tensor(weight, dtype=torch.float32))
            net[0].bias.zero_()
    return fdm


def test_prediction_is_the_members_mean_and_members_differ():
    fdm = EnsembleDynamicsModel(3, 2, hidden=(8,), members=4)
    obs, act = torch.randn(6, 3), torch.rand(6, 2)
    with torch.no_grad():
        each = fdm.predict_members(obs, act)
        torch.testing.assert_close(fdm.predict(obs, act), each.mean(dim=0))
        assert each.std(dim=0).mean() > 0  # independent initialisations
        torch.testing.assert_close(member_predictions(fdm, obs, act), each)
    single = ForwardDynamicsModel(3, 2, hidden=(8,))
    assert member_predictions(single, obs, act).shape == (1, 6, 3)


def test_build_dynamics_model_from_config():
    assert isinstance(
        build_dynamics_model({"obs_dim": 2, "action_dim": 1, "hidden": [4]}), ForwardDynamicsModel
    )
    ens = build_dynamics_model({"obs_dim": 2, "action_dim": 1, "hidden": [4], "members": 3})
    assert isinstance(ens, EnsembleDynamicsModel) and ens.members == 3
    with pytest.raises(ValueError, match="members >= 2"):
        EnsembleDynamicsModel(2, 1, members=1)


def test_bootstrap_training_learns_a_linear_system():
    rng = np.random.default_rng(0)
    codec = make_codec(spaces.Box(-1, 1, (2,), np.float32))
    buffer = ExperienceBuffer(500, 2, 2)
    for _ in range(500):
        s, a = rng.uniform(-1, 1, 2), rng.uniform(-1, 1, 2)
        buffer.add(s, a, s + B @ a)
    fdm = EnsembleDynamicsModel(2, 2, hidden=(32,), members=3)
    learner = DynamicsLearner(fdm, codec, 1e-2, 32)
    learner.fit_normalisers(buffer)
    before = learner.validation_error(buffer)
    learner.train(buffer, 400, rng)
    after = learner.validation_error(buffer)
    assert after < 0.05 * before


def test_uncertainty_weight_avoids_the_disputed_action_dimension():
    # all members agree on the first action column; on the second they disagree
    columns = [np.array([[1.0, c], [0.0, 0.0]]) for c in (0.5, 1.0, 1.5)]
    fdm = linear_ensemble(columns)
    codec = make_codec(spaces.Box(-1, 1, (2,), np.float32))
    obs, desired = torch.zeros(1, 2), np.array([0.5])
    chosen = {}
    for weight in (0.0, 5.0):
        select = UniformSelector(
            codec,
            2000,
            lambda s: s[:, :1].astype(np.float64),
            torch.Generator().manual_seed(0),
            uncertainty_weight=weight,
        )
        chosen[weight] = select(fdm, obs, desired)
    assert abs(chosen[5.0].action[1]) < 0.05
    assert chosen[5.0].disagreement < chosen[0.0].disagreement
    assert chosen[5.0].error < 0.05  # still realises the desired coordinate


def test_disagreement_is_the_std_of_the_members_coordinates():
    columns = [np.array([[1.0], [0.0]]) * c for c in (1.0, 2.0, 3.0)]
    fdm = linear_ensemble(columns)
    codec = make_codec(spaces.Box(-1, 1, (1,), np.float32))
    select = UniformSelector(codec, 1, lambda s: s[:, :1].astype(np.float64), torch.Generator())
    chosen = select(fdm, torch.zeros(1, 2), np.array([0.0]))
    a = float(chosen.action[0])
    assert chosen.disagreement == pytest.approx(np.std([a, 2 * a, 3 * a]), rel=1e-5)
    assert chosen.error == pytest.approx(abs(2 * a), rel=1e-5)


def test_disagreement_explorer_picks_the_disputed_action():
    effects = [np.array([[0.0, 0.0, 0.0], [0.0, 0.0, s]]) for s in (-1.0, 0.0, 1.0)]
    fdm = linear_ensemble(effects)  # members disagree only on Discrete action 2
    codec = make_codec(spaces.Discrete(3))
    disagreement = state_disagreement(fdm, torch.zeros(1, 2), torch.eye(3))
    assert int(disagreement.argmax()) == 2 and disagreement[0] == 0
    assert DisagreementExplorer(codec, 3, torch.Generator())(fdm, torch.zeros(1, 2)) == 2


def test_wrapper_reports_disagreement_only_with_an_ensemble():
    for members in (1, 3):
        env = linear_env(B)
        wrapper = TIPSWrapper(
            env,
            ScriptedFeedback([[1, 0], [0, 0]]),
            FeedbackSpace.from_indices([0, 1]),
            fdm_members=members,
            n_action_samples=50,
            **{"error_constant": 0.1, **SMALL},
        )
        obs, _ = wrapper.reset(seed=0)
        _, _, _, _, with_feedback = wrapper.step(np.zeros(2, np.float32))
        _, _, _, _, without = wrapper.step(np.zeros(2, np.float32))
        assert without["tips"]["disagreement"] == 0.0
        value = with_feedback["tips"]["disagreement"]
        assert value == 0.0 if members == 1 else value > 0
        assert isinstance(wrapper.fdm, EnsembleDynamicsModel) == (members > 1)


@pytest.mark.parametrize("selector", ["cem", "gradient"])
def test_wrapper_with_other_selectors_and_horizon(selector):
    wrapper = TIPSWrapper(
        linear_env(B),
        ScriptedFeedback([[1, -1]]),
        FeedbackSpace.from_indices([0, 1]),
        selector=selector,
        horizon=2,
        fdm_members=2,
        uncertainty_weight=0.1,
        **{"error_constant": 0.1, **SMALL},
    )
    obs, _ = wrapper.reset(seed=0)
    _, _, _, _, info = wrapper.step(np.zeros(2, np.float32))
    action = info["tips"]["action"]
    assert info["tips"]["substituted"] and np.all(np.abs(action) <= 1)
    assert wrapper.config["selector"] == selector and wrapper.config["horizon"] == 2


def test_disagreement_exploration_fills_the_experience_buffer():
    wrapper = TIPSWrapper(
        linear_env(B),
        NoFeedback(2),
        FeedbackSpace.from_indices([0, 1]),
        fdm_members=3,
        exploration="disagreement",
        exploration_interval=20,
        fdm_updates_per_episode=5,
        n_action_samples=8,
        **{"error_constant": 0.1, **SMALL},
    )
    wrapper.learn_model()
    assert len(wrapper.experience) == wrapper.model_report.explored
    assert wrapper.model_report.explored >= SMALL["n_exploration_steps"]
    assert wrapper.model_ready


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"selector": "random"}, "selector must be one of"),
        ({"exploration": "curious"}, "exploration must be one of"),
        ({"exploration": "disagreement"}, "needs an FDM ensemble"),
        ({"horizon": 0}, "horizon"),
        ({"fdm_members": 0}, "fdm_members"),
        ({"uncertainty_weight": -1.0}, "uncertainty_weight"),
        ({"gradient_step_size": 0.0}, "gradient_step_size"),
        ({"cem_elites": 500}, "cem_elites"),
        ({"cem_iterations": 1.5}, "cem_iterations"),
        ({"fdm": ForwardDynamicsModel(2, 2), "fdm_members": 3}, "member"),
    ],
)
def test_bad_selection_options_are_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        TIPSWrapper(
            linear_env(B),
            NoFeedback(2),
            FeedbackSpace.from_indices([0, 1]),
            **{"error_constant": 0.1, **kwargs},
        )


def test_gradient_needs_a_differentiable_feedback_map():
    space = FeedbackSpace(["x"], lambda obs: np.asarray(obs)[:, :1] ** 3)
    with pytest.raises(ValueError, match="differentiable"):
        TIPSWrapper(linear_env(B), NoFeedback(1), space, selector="gradient", error_constant=0.1)


def test_ensemble_checkpoint_round_trip(tmp_path):
    wrapper = TIPSWrapper(
        linear_env(B),
        ScriptedFeedback([[1, 0]]),
        FeedbackSpace.from_indices([0, 1]),
        fdm_members=3,
        selector="cem",
        **{"error_constant": 0.1, **SMALL},
    )
    obs, _ = wrapper.reset(seed=0)
    for _ in range(15):
        obs, *_ = wrapper.step(wrapper.predict(obs)[0])
    path = wrapper.save(tmp_path / "w.pt")
    loaded = TIPSWrapper.load(
        path,
        linear_env(B),
        ScriptedFeedback([[1, 0]]),
        FeedbackSpace.from_indices([0, 1]),
        progress=False,
    )
    assert isinstance(loaded.fdm, EnsembleDynamicsModel) and loaded.fdm.members == 3
    assert loaded.config["selector"] == "cem"
    x, a = torch.randn(4, 2), torch.rand(4, 2)
    with torch.no_grad():
        torch.testing.assert_close(
            loaded.fdm.predict_members(x, a), wrapper.fdm.predict_members(x, a)
        )


def test_held_action_lookahead_leaves_cartpole_unchanged():
    env = gym.make("CartPole-v1")
    env.reset(seed=0)
    before = env.unwrapped.state.copy()
    two = HeldActionLookahead(env, 2)
    left, right = two(0), two(1)
    np.testing.assert_array_equal(env.unwrapped.state, before)
    one = HeldActionLookahead(env, 1)
    assert one(0)[2] == one(1)[2]  # explicit Euler: the angle lags one step
    assert right[2] < left[2]  # two steps ahead, pushing right tilts the pole left


def test_exploration_study_tiny():
    result = exploration_study(
        "Pendulum-v1",
        samples=(20, 40),
        seeds=(0,),
        members=2,
        hidden=(8,),
        updates=5,
        held_out=30,
        wrapper_settings={"exploration_interval": 10, "fdm_updates_per_episode": 2},
    )
    rows = result["rows"]
    assert [r["strategy"] for r in rows] == ["random", "disagreement"]
    for row in rows:
        assert len(row["validation_error"]) == 2
        assert all(np.isfinite(row["validation_error"]))


@pytest.mark.parametrize("shape", [(7, 4), (3, 7, 4)], ids=["shared rows", "own rows"])
def test_the_batched_members_equal_each_members_own_forward_pass(shape):
    torch.manual_seed(0)
    fdm = EnsembleDynamicsModel(4, 2, hidden=(16, 8), members=3)
    obs, action = torch.randn(*shape), torch.randn(*shape[:-1], 2)
    looped = fdm(obs, action)  # autograd on: every member on its own
    with torch.no_grad():
        batched = fdm(obs, action)
    assert batched.shape == looped.shape == (3, 7, 4)
    assert torch.allclose(batched, looped.detach(), atol=1e-6, rtol=1e-5)


def test_selection_over_many_candidates_is_chunked_and_equal_to_one_pass(monkeypatch):
    from tips_gym.core import selection

    torch.manual_seed(0)
    fdm = EnsembleDynamicsModel(4, 2, hidden=(16,), members=2)
    obs, encoded = torch.randn(1, 4), torch.rand(5000, 2) * 2 - 1
    with torch.no_grad():
        monkeypatch.setattr(selection, "CHUNK", 10**9)
        whole = selection.rollout(fdm, obs, encoded, horizon=2)
        monkeypatch.setattr(selection, "CHUNK", 1000)
        calls = []
        original = selection._rollout
        monkeypatch.setattr(
            selection, "_rollout", lambda *a: calls.append(len(a[2])) or original(*a)
        )
        chunked = selection.rollout(fdm, obs, encoded, horizon=2)
    assert calls == [1000] * 5
    assert torch.allclose(whole, chunked, atol=1e-6, rtol=1e-5)
