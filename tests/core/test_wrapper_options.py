"""TIPS's options that the defaults leave off: each changes what it should, and only that."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from testing_env import ScriptedFeedback, linear_env

from tips_gym import FeedbackSpace, TIPSWrapper
from tips_gym.core.config import TIPSConfig
from tips_gym.core.models import ForwardDynamicsModel
from tips_gym.feedback import Control
from tips_gym.methods.dcoach import DCOACHWrapper

B = np.array([[1.0, 0.5], [0.0, 1.0]])


def perfect_fdm() -> ForwardDynamicsModel:
    fdm = ForwardDynamicsModel(2, 2, hidden=())
    with torch.no_grad():
        fdm.net[0].weight.copy_(torch.as_tensor(np.concatenate([np.zeros((2, 2)), B], axis=1)))
        fdm.net[0].bias.zero_()
    return fdm


class Holding(ScriptedFeedback):
    """Scripted feedback that also asks for HOLD on the steps listed."""

    def __init__(self, script, hold_steps) -> None:
        super().__init__(script)
        self.hold_steps = set(hold_steps)

    def control(self) -> Control:
        return Control.HOLD if self.calls - 1 in self.hold_steps else Control.NONE


def wrapper(source, **options) -> TIPSWrapper:
    space = FeedbackSpace.from_indices([0, 1], names=["x", "v"])
    settings = {"progress": False, "seed": 0, "batch_size": 4, **options}
    return TIPSWrapper(linear_env(B), source, space, 0.1, 200, fdm=perfect_fdm(), **settings)


def steps(env: TIPSWrapper, n: int) -> list[dict]:
    obs, _ = env.reset(seed=0)
    out = []
    for _ in range(n):
        obs, *_, info = env.step(env.predict(obs)[0])
        out.append(info["tips"])
    return out


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("zero_targets", "v"),
        ("zero_targets", ["v", "v"]),
        ("zero_targets", [""]),
        ("policy_init_scale", 0.0),
        ("policy_init_scale", float("nan")),
        ("full_batches", 1),
        ("exploration_period", 0),
        ("exploration_between", "zero"),
        ("selection_norm", "l3"),
        ("normalise", "no"),
        ("fixed_actions", [[[0, 0], [0.0, 0.0]]]),  # h all 0: no feedback to fix
        ("fixed_actions", [[[2, 0], [0.0, 0.0]]]),
        ("fixed_actions", [[[-1, 0], "off"]]),
        ("fixed_actions", [[[-1, 0], [0.0]], [[-1, 0], [1.0]]]),  # the same h twice
        ("fixed_actions", [[-1, 0]]),
        ("policy_updates", 0),
    ],
)
def test_bad_option_values_are_refused_by_name(name, value) -> None:
    with pytest.raises(ValueError, match=name):
        TIPSConfig([0.1], None, **{name: value})


def test_the_defaults_keep_the_paper_rule() -> None:
    config = TIPSConfig([0.1], None)
    assert (config.zero_targets, config.policy_init_scale, config.full_batches) == ([], 1.0, False)
    assert (config.exploration_period, config.exploration_between) == (1, "hold")
    assert (config.selection_norm, config.normalise) == ("l2", True)
    assert (config.fixed_actions, config.policy_updates) == ([], 1)


def test_a_fixed_h_takes_its_action_at_once_and_as_its_label() -> None:
    script = [[-1, 0], [1, 0], [-1, 1], [-1, 0]]
    env = wrapper(ScriptedFeedback(script), fixed_actions=[[[-1, 0], [0.25, -0.5]]])
    fixed = [0.25, -0.5]
    infos = steps(env, len(script))
    for h, info in zip(script, infos, strict=True):
        assert info["substituted"]
        if h == [-1, 0]:
            np.testing.assert_array_equal(info["action"], np.float32(fixed))
        else:  # other feedback: the model's choice, which realises g + h e
            assert not np.allclose(info["action"], fixed)
    stored = env.demonstrations.sampled_rows()["actions"]
    np.testing.assert_array_equal(stored[[0, 3]], np.float32([fixed, fixed]))


@pytest.mark.parametrize(
    ("pairs", "message"),
    [
        ([[[-1], [0.0, 0.0]]], r"h=\[-1\] has 1 entries; the feedback space has 2"),
        ([[[-1, 0], [0.0, 0.0, 0.0]]], r"not in the action space"),
        ([[[-1, 0], [5.0, 0.0]]], r"not in the action space"),
    ],
)
def test_a_fixed_action_must_fit_the_spaces(pairs, message) -> None:
    with pytest.raises(ValueError, match=message):
        wrapper(ScriptedFeedback([[0, 0]]), fixed_actions=pairs)


def test_policy_updates_repeats_each_update_with_a_fresh_batch() -> None:
    def run(updates: int) -> tuple[list[int], list[float]]:
        env = wrapper(ScriptedFeedback([[1, 0]]), t_update=3, policy_updates=updates)
        obs, _ = env.reset(seed=0)
        counts = []
        for _ in range(6):
            obs, *_ = env.step(env.predict(obs)[0])
            counts.append(env._stats.policy_updates)
        weights = [float(p.detach().sum()) for p in env.policy.parameters()]
        return counts, weights

    once, weights_once = run(1)
    five, weights_five = run(5)
    assert [5 * n for n in once] == five  # every update five times over
    assert weights_once != weights_five


def test_exploration_period_needs_random_exploration() -> None:
    with pytest.raises(ValueError, match=r"exploration_period.*exploration='random'"):
        TIPSConfig([0.1], None, exploration="disagreement", fdm_members=2, exploration_period=3)


def test_a_neutral_action_between_needs_box_actions() -> None:
    import gymnasium as gym

    with pytest.raises(ValueError, match=r"Discrete.*exploration_between='hold'"):
        TIPSWrapper(
            gym.make("CartPole-v1"),
            ScriptedFeedback([[0]]),
            FeedbackSpace.from_indices([3]),
            exploration_between="neutral",
            progress=False,
            error_constant=0.1,
        )


def test_zero_targets_must_name_feedback_coordinates() -> None:
    with pytest.raises(ValueError, match=r"zero_targets names \['w'\].*\['x', 'v'\]"):
        wrapper(ScriptedFeedback([[0, 0]]), zero_targets=["w"])


def test_a_zero_target_without_feedback_is_zero_and_with_feedback_moves_from_g() -> None:
    script = [[1, 0], [0, 1], [1, 1], [-1, 0]]
    for names in ([], ["v"]):
        env = wrapper(ScriptedFeedback(script), zero_targets=names)
        obs, _ = env.reset(seed=0)
        for h in script:
            before = obs.astype(np.float64)
            obs, *_, info = env.step(env.predict(obs)[0])
            expected = before + 0.1 * np.asarray(h)
            if names and h[1] == 0:
                expected[1] = 0.0  # the authors' rule: no feedback on v, v should be 0
            np.testing.assert_allclose(info["tips"]["desired"], expected, atol=1e-6)


def test_policy_init_scale_scales_the_output_layer_only() -> None:
    plain = wrapper(ScriptedFeedback([[0, 0]])).policy
    small = wrapper(ScriptedFeedback([[0, 0]]), policy_init_scale=0.01).policy
    layers = [(a, b) for a, b in zip(plain.net, small.net, strict=True) if hasattr(a, "weight")]
    for a, b in layers[:-1]:
        torch.testing.assert_close(a.weight, b.weight, rtol=0, atol=0)
    torch.testing.assert_close(layers[-1][1].weight, 0.01 * layers[-1][0].weight)
    torch.testing.assert_close(layers[-1][1].bias, 0.01 * layers[-1][0].bias)
    out = small(torch.randn(16, 2)).abs().max()
    assert out < 0.05 < plain(torch.randn(16, 2)).abs().max()


def test_full_batches_trains_on_the_demonstration_alone_until_d_holds_a_batch() -> None:
    def updates(**options) -> list[int]:
        env = wrapper(ScriptedFeedback([[1, 0]]), t_update=3, **options)
        obs, _ = env.reset(seed=0)
        counts = []
        for _ in range(6):
            obs, *_ = env.step(env.predict(obs)[0])
            counts.append(env._stats.policy_updates)
        return counts

    # default: 2 per demonstration, +1 at every 3rd step
    assert updates() == [2, 4, 7, 9, 11, 14]
    # batch_size 4: a demonstration alone until D holds 4, no T_update batch before
    assert updates(full_batches=True) == [1, 2, 3, 5, 7, 10]


def test_hold_realises_the_current_coordinates_and_is_learnt() -> None:
    env = wrapper(Holding([[0, 0], [0, 0], [1, 0]], hold_steps=[1]))
    obs, _ = env.reset(seed=0)
    infos = []
    for _ in range(3):
        before = obs.copy()
        obs, *_, info = env.step(np.array([0.5, 0.5], dtype=np.float32))
        infos.append((before, info["tips"]))
    assert [t["substituted"] for _, t in infos] == [False, True, True]
    before, hold = infos[1]
    assert hold["control"] == "hold"
    np.testing.assert_allclose(hold["desired"], before, atol=1e-6)  # g(s): stay here
    assert np.linalg.norm(hold["action"]) < 0.2  # s' = s + B a: the candidate nearest a = 0
    assert len(env.demonstrations) == 2


def test_hold_without_a_forward_model_is_no_feedback() -> None:
    source = Holding([[0, 0]], hold_steps=[0, 1])
    env = DCOACHWrapper(linear_env(B), source, n_normalisation_steps=5, seed=0)
    obs, _ = env.reset(seed=0)
    obs, *_, info = env.step(np.zeros(2, dtype=np.float32))
    assert info["tips"]["control"] == "hold" and not info["tips"]["substituted"]


def test_options_off_give_the_same_run_as_not_naming_them() -> None:
    script = [[1, 0], [0, -1], [0, 0], [1, 1]]
    a = wrapper(ScriptedFeedback(script))
    b = wrapper(
        ScriptedFeedback(script),
        zero_targets=[],
        policy_init_scale=1.0,
        full_batches=False,
        selection_norm="l2",
    )
    for x, y in zip(steps(a, 8), steps(b, 8), strict=True):
        np.testing.assert_array_equal(x["action"], y["action"])
    for p, q in zip(a.policy.parameters(), b.policy.parameters(), strict=True):
        torch.testing.assert_close(p, q, rtol=0, atol=0)


def explored(period: int, steps: int = 12, horizon: int = 20, **options) -> TIPSWrapper:
    env = TIPSWrapper(
        linear_env(B, horizon),
        ScriptedFeedback([[0, 0]]),
        FeedbackSpace.from_indices([0, 1]),
        0.1,
        n_exploration_steps=steps,
        fdm_initial_updates=1,
        exploration_period=period,
        seed=0,
        progress=False,
        **options,
    )
    env.learn_model()
    return env


def explored_actions(period: int, steps: int = 12, horizon: int = 20, **options) -> np.ndarray:
    return explored(period, steps, horizon, **options).experience.state_dict()["actions"][:steps]


def test_an_exploration_period_holds_each_random_action_for_that_many_steps() -> None:
    every, held = explored_actions(1), explored_actions(3)
    assert len({tuple(a) for a in every}) == len(every)  # a new one at every step
    for start in range(0, 12, 3):
        assert (held[start : start + 3] == held[start]).all()
    assert len({tuple(a) for a in held}) == 4
    np.testing.assert_array_equal(held[::3], every[:4])  # the same draws, held


def test_a_reset_draws_a_new_exploration_action() -> None:
    held = explored_actions(3, steps=8, horizon=4)  # episodes of 4 steps: held 3, then 1
    new = [i for i in range(1, 8) if (held[i] != held[i - 1]).any()]
    assert new == [3, 4, 7]


def test_a_neutral_action_between_takes_the_middle_of_the_box() -> None:
    every = explored_actions(1)
    neutral = explored_actions(3, exploration_between="neutral")
    np.testing.assert_array_equal(neutral[::3], every[:4])
    for k in (1, 2):
        assert (neutral[k::3] == 0).all()


def test_normalise_off_leaves_the_fdm_and_policy_inputs_raw() -> None:
    on, off = explored(1, steps=50), explored(1, steps=50, normalise=False)
    assert not torch.equal(on.fdm.state_normaliser.std, torch.ones(2))
    for env in (off,):
        for norm in (env.fdm.state_normaliser, env.fdm.delta_normaliser, env.policy.normaliser):
            assert torch.equal(norm.mean, torch.zeros(2)) and torch.equal(norm.std, torch.ones(2))


def test_the_l1_norm_sums_absolute_differences() -> None:
    from tips_gym.core.selection import Objective

    g = np.array([[[0.0, 0.3], [0.2, 0.2]]])  # one member, two candidates
    desired = np.zeros(2)
    l2 = Objective(lambda s: s).score(g, desired)[1]
    l1 = Objective(lambda s: s, norm="l1").score(g, desired)[1]
    np.testing.assert_allclose(l2, [0.3, np.hypot(0.2, 0.2)])
    np.testing.assert_allclose(l1, [0.3, 0.4])
    # L2 prefers the second candidate, L1 the first
    assert (l2.argmin(), l1.argmin()) == (1, 0)


def test_selection_norm_reaches_the_selector() -> None:
    assert wrapper(ScriptedFeedback([[0, 0]]), selection_norm="l1").selector.objective.norm == "l1"
