from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium import spaces
from testing_env import FakeEnv, ScriptedFeedback, linear_env

from tips_gym import FeedbackSpace, TIPSWrapper
from tips_gym.core.models import ForwardDynamicsModel
from tips_gym.feedback import Control, NoFeedback

B = np.array([[1.0, 0.5], [0.0, 1.0]])
SMALL = {"n_exploration_steps": 50, "fdm_initial_updates": 10, "progress": False, "seed": 0}


def perfect_fdm(B: np.ndarray, half: np.ndarray | float = 1.0) -> ForwardDynamicsModel:
    """A linear FDM predicting s' = s + B a exactly (actions encoded as a / half)."""
    obs_dim, act_dim = B.shape
    fdm = ForwardDynamicsModel(obs_dim, act_dim, hidden=())
    with torch.no_grad():
        weight = np.concatenate([np.zeros((obs_dim, obs_dim)), B * half], axis=1)
        fdm.net[0].weight.copy_(torch.as_tensor(weight, dtype=torch.float32))
        fdm.net[0].bias.zero_()
    return fdm


def linear_wrapper(script, *, B=B, n_samples=100, error=0.1, **kwargs):
    env = linear_env(B)
    source = ScriptedFeedback(script)
    space = FeedbackSpace.from_indices(list(range(B.shape[0])))
    options = {"progress": False, "seed": 0, **kwargs}
    wrapper = TIPSWrapper(env, source, space, error, n_samples, fdm=perfect_fdm(B), **options)
    return wrapper, source


def test_substitutes_only_when_feedback_is_nonzero():
    script = [[0, 0], [1, 0], [0, 0], [0, -1], [-1, 1]]
    wrapper, source = linear_wrapper(script)
    obs, _ = wrapper.reset(seed=0)
    proposed = np.array([0.3, -0.2], dtype=np.float32)
    for h in script:
        obs, _, _, _, info = wrapper.step(proposed)
        tips = info["tips"]
        assert tips["substituted"] == bool(np.any(h))
        np.testing.assert_array_equal(tips["feedback"], h)
        if np.any(h):
            assert not np.array_equal(tips["action"], proposed)
            assert tips["desired"] is not None
        else:
            np.testing.assert_array_equal(tips["action"], proposed)
            assert tips["desired"] is None
    assert len(wrapper.demonstrations) == 3
    assert source.actions[0] is proposed  # the source judges the agent's proposal


def test_executed_box_action_is_the_argmin_over_the_candidates():
    wrapper, _ = linear_wrapper([[1, -1]], n_samples=64, error=0.3)
    obs, _ = wrapper.reset(seed=1)
    generator = torch.Generator()
    generator.set_state(wrapper.realiser.generator.get_state())
    encoded = wrapper.realiser.codec.candidates(64, generator)
    candidates = wrapper.realiser.codec.decode(encoded).numpy().astype(np.float64)
    desired = obs + np.array([0.3, -0.3])
    predicted = obs + candidates @ B.T
    expected = candidates[np.argmin(np.linalg.norm(predicted - desired, axis=1))]
    _, _, _, _, info = wrapper.step(np.zeros(2, np.float32))
    np.testing.assert_allclose(info["tips"]["action"], expected, atol=1e-6)
    np.testing.assert_allclose(info["tips"]["desired"], desired, atol=1e-6)


def discrete_env(effects: np.ndarray) -> FakeEnv:
    return FakeEnv(
        spaces.Box(-np.inf, np.inf, (2,), np.float32),
        spaces.Discrete(len(effects), start=3),
        lambda s, a: (s + effects[a - 3]).astype(np.float32),
        lambda rng: np.zeros(2, np.float32),
    )


@pytest.mark.parametrize(("h", "expected"), [(1, 6), (-1, 4), (0, 5)])
def test_executed_discrete_action_is_the_argmin(h, expected):
    effects = np.array([[-0.5, 0], [-0.2, 0], [0.0, 0], [0.3, 0], [0.6, 0]])
    fdm = ForwardDynamicsModel(2, 5, hidden=())
    with torch.no_grad():
        fdm.net[0].weight.copy_(torch.as_tensor(np.concatenate([np.zeros((2, 2)), effects.T], 1)))
        fdm.net[0].bias.zero_()
    env = discrete_env(effects)
    source = ScriptedFeedback([[h]])
    wrapper = TIPSWrapper(env, source, FeedbackSpace.from_indices([0]), 0.25, fdm=fdm, seed=0)
    obs, _ = wrapper.reset(seed=0)
    _, _, _, _, info = wrapper.step(5)
    assert info["tips"]["action"] == expected
    assert info["tips"]["substituted"] == (h != 0)
    assert wrapper.predict(obs)[0] in range(3, 8)


def test_perfect_model_realises_the_desired_coordinates():
    wrapper, _ = linear_wrapper([[1, 0], [0, -1], [-1, 1]], n_samples=5000, error=0.2)
    obs, _ = wrapper.reset(seed=0)
    for h in ([1, 0], [0, -1], [-1, 1]):
        new, _, _, _, info = wrapper.step(np.zeros(2, np.float32))
        # the coordinate with feedback moves by e, the one without is held
        np.testing.assert_allclose(new - obs, 0.2 * np.array(h), atol=0.05)
        obs = new


def test_fdm_learns_a_known_linear_system():
    A = np.array([[1.0, 0.05, 0.0], [-0.05, 1.0, 0.0], [0.0, 0.0, 0.98]])
    Bm = np.array([[0.0, 0.1], [0.2, 0.0], [0.05, -0.05]])
    env = FakeEnv(
        spaces.Box(-np.inf, np.inf, (3,), np.float32),
        spaces.Box(-1, 1, (2,), np.float32),
        lambda s, a: (A @ s + Bm @ a).astype(np.float32),
        lambda rng: rng.uniform(-1, 1, 3).astype(np.float32),
        horizon=50,
    )
    wrapper = TIPSWrapper(
        env,
        NoFeedback(1),
        FeedbackSpace.from_indices([0]),
        n_exploration_steps=2000,
        fdm_initial_updates=3000,
        progress=False,
        seed=0,
        error_constant=0.1,
    )
    wrapper.reset(seed=0)
    rng = np.random.default_rng(1)
    s = rng.uniform(-1, 1, (500, 3)).astype(np.float32)
    a = rng.uniform(-1, 1, (500, 2)).astype(np.float32)
    true_delta = (s @ A.T + a @ Bm.T) - s
    with torch.no_grad():
        predicted = wrapper.fdm.predict(torch.as_tensor(s), torch.as_tensor(a)).numpy() - s
    relative = np.linalg.norm(predicted - true_delta) / np.linalg.norm(true_delta)
    assert relative < 0.05


def counting_env() -> FakeEnv:
    """Observation (episode, t): a transition that crossed a reset would show."""
    env = FakeEnv(
        spaces.Box(-np.inf, np.inf, (2,), np.float32),
        spaces.Discrete(2),
        lambda s, a: np.array([s[0], s[1] + 1], np.float32),
        lambda rng: np.array([0, 0], np.float32),
        horizon=7,
    )
    episodes = iter(range(10_000))
    env._initial = lambda rng: np.array([next(episodes), 0], np.float32)
    return env


@pytest.mark.filterwarnings("ignore:the feedback on")  # the step count ignores the action
def test_no_transition_crosses_a_reset():
    wrapper = TIPSWrapper(
        counting_env(),
        ScriptedFeedback([[0], [1]]),
        FeedbackSpace.from_indices([1]),
        n_exploration_steps=30,
        fdm_initial_updates=5,
        progress=False,
        seed=0,
        error_constant=0.1,
    )
    obs, _ = wrapper.reset(seed=0)
    explored = wrapper.model_report.explored  # the phase ran at the first reset, in rounds
    assert len(wrapper.experience) == explored >= 30
    for _ in range(3):
        done = False
        while not done:
            obs, _, terminated, truncated, _ = wrapper.step(wrapper.predict(obs)[0])
            done = terminated or truncated
        obs, _ = wrapper.reset()
    data = wrapper.experience.all()
    assert len(data.observations) == explored + 3 * 7
    np.testing.assert_array_equal(data.next_observations[:, 0], data.observations[:, 0])
    np.testing.assert_array_equal(data.next_observations[:, 1], data.observations[:, 1] + 1)
    assert wrapper.episodes == 3


def test_dict_observations_with_a_custom_map():
    obs_space = spaces.Dict(
        {"pos": spaces.Box(-np.inf, np.inf, (2,), np.float32),
         "vel": spaces.Box(-np.inf, np.inf, (1,), np.float32)}
    )  # fmt: skip

    def dynamics(s, a):
        return {"pos": (s["pos"] + a).astype(np.float32), "vel": a[:1].astype(np.float32)}

    env = FakeEnv(
        obs_space,
        spaces.Box(-1, 1, (2,), np.float32),
        dynamics,
        lambda rng: {"pos": np.zeros(2, np.float32), "vel": np.zeros(1, np.float32)},
    )
    space = FeedbackSpace(["x"], lambda obs: obs["pos"][:, :1])
    wrapper = TIPSWrapper(
        env,
        ScriptedFeedback([[1]]),
        space,
        0.2,
        200,
        n_exploration_steps=400,
        fdm_initial_updates=800,
        progress=False,
        seed=0,
    )
    obs, _ = wrapper.reset(seed=0)
    new, _, _, _, info = wrapper.step(wrapper.predict(obs)[0])
    assert info["tips"]["substituted"]
    assert new["pos"][0] - obs["pos"][0] == pytest.approx(0.2, abs=0.1)
    assert env.action_space.contains(wrapper.predict(new)[0])


def test_fdm_is_retrained_after_every_episode_and_only_then():
    wrapper, _ = linear_wrapper([[0, 0]], fdm_updates_per_episode=5)
    obs, _ = wrapper.reset(seed=0)
    before = [p.clone() for p in wrapper.fdm.parameters()]
    for _ in range(19):
        obs, *_ = wrapper.step(wrapper.predict(obs)[0])
    assert all(torch.equal(a, b) for a, b in zip(before, wrapper.fdm.parameters(), strict=True))
    _, _, _, truncated, _ = wrapper.step(wrapper.predict(obs)[0])
    assert truncated
    assert not all(torch.equal(a, b) for a, b in zip(before, wrapper.fdm.parameters(), strict=True))
    assert np.isfinite(wrapper.last_episode["fdm_loss"])


def test_policy_moves_toward_demonstrations():
    wrapper, _ = linear_wrapper([[1, 0]], n_samples=500, error=0.5)
    obs, _ = wrapper.reset(seed=0)
    executed = []
    for _ in range(19):
        obs, _, _, _, info = wrapper.step(wrapper.predict(obs)[0])
        executed.append(info["tips"]["action"])
    target = np.mean(executed, axis=0)
    np.testing.assert_allclose(wrapper.predict(obs)[0], target, atol=0.25)
    assert wrapper.last_episode == {}  # the episode has not ended yet


class ControlSource(ScriptedFeedback):
    def __init__(self, request: Control) -> None:
        super().__init__([[0, 0]])
        self.request = request

    def control(self) -> Control:
        return self.request if self.calls >= 3 else Control.NONE


@pytest.mark.parametrize("request_", [Control.END_EPISODE, Control.QUIT])
def test_control_requests_end_the_episode(request_):
    env = linear_env(B)
    wrapper = TIPSWrapper(
        env,
        ControlSource(request_),
        FeedbackSpace.from_indices([0, 1]),
        fdm=perfect_fdm(B),
        error_constant=0.1,
    )
    obs, _ = wrapper.reset(seed=0)
    truncations = [wrapper.step(np.zeros(2, np.float32))[3] for _ in range(3)]
    assert truncations == [False, False, True]
    assert wrapper.quit_requested == (request_ is Control.QUIT)
    assert wrapper.episodes == 1


def test_nonfinite_feedback_and_observations_are_skipped_with_one_warning():
    wrapper, _ = linear_wrapper(lambda i: np.array([np.nan, 1.0]) if i % 2 else np.zeros(2))
    obs, _ = wrapper.reset(seed=0)
    wrapper.env.unwrapped.state = np.array([np.nan, 0], np.float32)  # the next obs is NaN
    with pytest.warns(RuntimeWarning, match="skipped") as record:
        for _ in range(40):
            _, _, _, truncated, info = wrapper.step(np.zeros(2, np.float32))
            assert not info["tips"]["substituted"]
            if truncated:
                wrapper.reset()
    assert len([w for w in record if "skipped" in str(w.message)]) == 1
    assert len(wrapper.demonstrations) == 0
    assert np.isfinite(wrapper.experience.all().observations).all()
    assert wrapper.last_episode["skipped_nonfinite"] >= 20


def test_unrealisable_feedback_warns_once():
    stuck = np.array([[0.0, 0.0], [0.0, 1.0]])  # coordinate 0 ignores the action
    wrapper, _ = linear_wrapper([[1, 0]], B=stuck)
    obs, _ = wrapper.reset(seed=0)
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        for _ in range(10):
            wrapper.step(np.zeros(2, np.float32))
    messages = [str(w.message) for w in record if "cannot be realised" in str(w.message)]
    assert len(messages) == 1
    assert "'s0'" in messages[0]


def test_responsive_feedback_does_not_warn():
    wrapper, _ = linear_wrapper([[1, 0]])
    wrapper.reset(seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for _ in range(5):
            wrapper.step(np.zeros(2, np.float32))


def test_same_seed_same_steps():
    def run():
        wrapper = TIPSWrapper(
            linear_env(B),
            ScriptedFeedback([[1, 0], [0, 0], [-1, 1]]),
            FeedbackSpace.from_indices([0, 1]),
            **{"error_constant": 0.1, **SMALL},
        )
        obs, _ = wrapper.reset(seed=0)
        actions = []
        for _ in range(15):
            obs, _, _, _, info = wrapper.step(wrapper.predict(obs)[0])
            actions.append(np.asarray(info["tips"]["action"]))
        return np.array(actions)

    np.testing.assert_array_equal(run(), run())


# ---------------------------------------------------------------- bad input
def test_unsupported_action_space_is_refused():
    env = FakeEnv(
        spaces.Box(-1, 1, (2,), np.float32),
        spaces.Tuple([spaces.Discrete(2), spaces.Discrete(2)]),
        lambda s, a: s,
        lambda rng: np.zeros(2, np.float32),
    )
    with pytest.raises(TypeError, match=r"accepted are Box .* and Discrete"):
        TIPSWrapper(env, NoFeedback(1), FeedbackSpace.from_indices([0]), error_constant=0.1)


def test_unsupported_observation_space_is_refused():
    env = FakeEnv(spaces.MultiBinary(3), spaces.Discrete(2), lambda s, a: s, lambda rng: None)
    with pytest.raises(TypeError, match="accepted are Box and Dict"):
        TIPSWrapper(env, NoFeedback(1), FeedbackSpace.from_indices([0]), error_constant=0.1)


@pytest.mark.parametrize(
    ("feedback", "match"),
    [([1], r"shape \(2,\)"), ([1, 0, 0], r"shape \(2,\)"), ([2, 0], r"\{-1, 0, 1\}"),
     ([0.5, 0.0], r"\{-1, 0, 1\}"), (["a", "b"], "numbers")],
)  # fmt: skip
def test_bad_feedback_is_refused(feedback, match):
    wrapper, _ = linear_wrapper([feedback])
    wrapper.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        wrapper.step(np.zeros(2, np.float32))


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"error_constant": [0.1, 0.2, 0.3]}, ValueError, r"one entry per feedback coordinate"),
        ({"error_constant": -0.1}, ValueError, "positive"),
        ({"n_action_samples": 0}, ValueError, "n_action_samples"),
        ({"batch_size": 0}, ValueError, "batch_size"),
        ({"t_update": 1.5}, ValueError, "t_update"),
        ({"learning_rate": 2.0}, ValueError, "learning_rate"),
        ({"candidate_bounds": "wide"}, ValueError, "candidate_bounds"),
        ({"candidate_bounds": (1.0, -1.0)}, ValueError, "high > low"),
        ({"n_exploration_steps": 0}, ValueError, "n_exploration_steps"),
        ({"fdm_hidden": (16, -2)}, ValueError, "fdm_hidden"),
        ({"policy_hidden": 32}, ValueError, "policy_hidden"),
        ({"device": "no-such-device"}, ValueError, "device"),
        ({"seed": -1}, ValueError, "seed"),
        ({"fdm": "model.pt"}, TypeError, "ForwardDynamicsModel"),
        ({"fdm": ForwardDynamicsModel(5, 2)}, ValueError, "size 5"),
    ],
)
def test_bad_options_are_refused(kwargs, error, match):
    options = {"error_constant": 0.1, **kwargs}
    with pytest.raises(error, match=match):
        TIPSWrapper(
            linear_env(B),
            NoFeedback(2),
            FeedbackSpace.from_indices([0, 1]),
            **{"error_constant": 0.1, **options},
        )


def test_unbounded_actions_need_candidate_bounds():
    env = FakeEnv(
        spaces.Box(-1, 1, (2,), np.float32),
        spaces.Box(-np.inf, np.inf, (2,), np.float32),
        lambda s, a: s,
        lambda rng: np.zeros(2, np.float32),
    )
    with pytest.raises(ValueError, match="unbounded; pass candidate_bounds"):
        TIPSWrapper(env, NoFeedback(1), FeedbackSpace.from_indices([0]), error_constant=0.1)
    wrapper = TIPSWrapper(
        env,
        NoFeedback(1),
        FeedbackSpace.from_indices([0]),
        candidate_bounds=0.4,
        error_constant=0.1,
    )
    np.testing.assert_allclose(wrapper.config["candidate_bounds"], [[-0.4, -0.4], [0.4, 0.4]])


def test_not_a_feedback_source_is_refused():
    with pytest.raises(TypeError, match="FeedbackSource"):
        TIPSWrapper(linear_env(B), object(), FeedbackSpace.from_indices([0]), error_constant=0.1)


def test_feedback_space_is_validated_against_the_env():
    with pytest.raises(ValueError, match="outside the flattened observation"):
        TIPSWrapper(
            linear_env(B), NoFeedback(1), FeedbackSpace.from_indices([7]), error_constant=0.1
        )
    wrong = FeedbackSpace(["a", "b"], lambda obs: obs[:, :1])
    with pytest.raises(ValueError, match=r"expected \(1, 2\)"):
        TIPSWrapper(linear_env(B), NoFeedback(2), wrong, error_constant=0.1)


def test_step_before_reset_is_an_error():
    wrapper, _ = linear_wrapper([[0, 0]])
    with pytest.raises(RuntimeError, match="reset"):
        wrapper.step(np.zeros(2, np.float32))


def test_works_on_a_real_gymnasium_env():
    env = gym.make("Pendulum-v1")
    wrapper = TIPSWrapper(
        env,
        ScriptedFeedback([[1], [0]]),
        FeedbackSpace.from_indices([2], ["angular_velocity"]),
        0.2,
        50,
        **SMALL,
    )
    obs, _ = wrapper.reset(seed=0)
    for _ in range(5):
        obs, _, _, _, info = wrapper.step(wrapper.predict(obs)[0])
        assert env.action_space.contains(info["tips"]["action"])
    assert wrapper.config["candidate_bounds"] == [[-2.0], [2.0]]


# ---------------------------------------------------------------- episodes and models
def test_reset_without_steps_does_not_count_an_episode():
    wrapper, _ = linear_wrapper([[0, 0]], fdm_updates_per_episode=5)
    wrapper.reset(seed=0)
    before = [p.clone() for p in wrapper.fdm.parameters()]
    wrapper.reset(seed=1)
    assert wrapper.episodes == 0
    assert all(torch.equal(a, b) for a, b in zip(before, wrapper.fdm.parameters(), strict=True))
    wrapper.step(np.zeros(2, np.float32))
    wrapper.reset(seed=2)  # an episode cut short by reset still counts and trains the FDM
    assert wrapper.episodes == 1 and wrapper.last_episode["steps"] == 1


def test_learn_model_mid_episode_is_refused():
    wrapper, _ = linear_wrapper([[0, 0]])
    wrapper.reset(seed=0)
    with pytest.raises(RuntimeError, match="mid-episode"):
        wrapper.learn_model()


def test_a_given_fdm_is_copied_not_shared():
    fdm = perfect_fdm(B)
    wrapper = TIPSWrapper(
        linear_env(B),
        NoFeedback(2),
        FeedbackSpace.from_indices([0, 1]),
        fdm=fdm,
        error_constant=0.1,
    )
    assert wrapper.fdm is not fdm
    original = [p.clone() for p in fdm.parameters()]
    obs, _ = wrapper.reset(seed=0)
    for _ in range(20):
        obs, *_ = wrapper.step(wrapper.predict(obs)[0])
    assert all(torch.equal(a, b) for a, b in zip(original, fdm.parameters(), strict=True))


def test_a_step_with_nan_feedback_and_nan_observation_counts_once():
    wrapper, _ = linear_wrapper(lambda i: np.array([np.nan, 0.0]) if i == 2 else np.zeros(2))
    wrapper.reset(seed=0)
    wrapper.step(np.zeros(2, np.float32))
    wrapper.step(np.zeros(2, np.float32))
    wrapper.env.unwrapped.state = np.array([np.nan, 0], np.float32)
    wrapper.step(np.zeros(2, np.float32))  # NaN feedback, and its next observation is NaN
    assert wrapper.realiser.skipped == 1


def test_from_indices_on_dict_observations_uses_the_flat_order():
    obs_space = spaces.Dict(
        {"a": spaces.Box(-1, 1, (2,), np.float32), "b": spaces.Box(-1, 1, (1,), np.float32)}
    )
    env = FakeEnv(
        obs_space, spaces.Box(-1, 1, (1,), np.float32),
        lambda s, a: {"a": s["a"], "b": np.clip(s["b"] + a, -1, 1).astype(np.float32)},
        lambda rng: {"a": np.zeros(2, np.float32), "b": np.zeros(1, np.float32)},
    )  # fmt: skip
    space = FeedbackSpace.from_indices([2], names=["b"])
    batch = {"a": np.zeros((3, 2)), "b": np.arange(3.0)[:, None]}
    np.testing.assert_array_equal(space(batch)[:, 0], [0, 1, 2])
    wrapper = TIPSWrapper(env, ScriptedFeedback([[1]]), space, 0.3, 50, **SMALL)
    obs, _ = wrapper.reset(seed=0)
    _, _, _, _, info = wrapper.step(wrapper.predict(obs)[0])
    assert info["tips"]["substituted"]


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"error_constant": "abc"}, "error_constant"),
        ({"candidate_bounds": (np.zeros(3), np.ones(3))}, "one entry per action dimension"),
        ({"candidate_bounds": ("low", "high")}, "candidate_bounds"),
    ],
)
def test_more_bad_options_name_the_option(kwargs, match):
    with pytest.raises(ValueError, match=match):
        TIPSWrapper(
            linear_env(B),
            NoFeedback(2),
            FeedbackSpace.from_indices([0, 1]),
            **{"error_constant": 0.1, **kwargs},
        )


def test_selection_defaults_are_the_papers():
    wrapper, _ = linear_wrapper([[1, 0]])
    cfg = wrapper.config
    assert (cfg["selector"], cfg["horizon"], cfg["fdm_members"]) == ("uniform", 1, 1)
    assert cfg["uncertainty_weight"] == 0.0 and cfg["exploration"] == "random"
    assert isinstance(wrapper.fdm, ForwardDynamicsModel)
    wrapper.reset(seed=0)
    _, _, _, _, info = wrapper.step(np.zeros(2, np.float32))
    assert info["tips"]["disagreement"] == 0.0  # one model: no disagreement
