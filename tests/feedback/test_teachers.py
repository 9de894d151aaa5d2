from __future__ import annotations

import dataclasses
import math
import warnings
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
import pytest

from tips_gym.core.protocol import FeedbackSource, check_feedback
from tips_gym.core.spaces import FeedbackSpace
from tips_gym.feedback.lookahead import Lookahead, SimulatorLookahead
from tips_gym.feedback.teachers import (
    NOISE_PRESETS,
    ActionTeacher,
    NoiseModel,
    StateTeacher,
    resolve_noise,
)
from tips_gym.tasks.experts import CartPoleExpert

pytestmark = pytest.mark.simulator

PUSH_LEFT, PUSH_RIGHT = 0, 1


def pole_velocity_space() -> FeedbackSpace:
    return FeedbackSpace.from_indices([3], names=["pole_angular_velocity"])


def cartpole(seed: int = 0) -> tuple[gym.Env[Any, Any], np.ndarray, dict[str, Any]]:
    env = gym.make("CartPole-v1")
    obs, info = env.reset(seed=seed)
    return env, obs, info


def cartpole_teacher(env: gym.Env[Any, Any], **kwargs: Any) -> StateTeacher:
    kwargs.setdefault("threshold", 0.0)
    kwargs.setdefault("space", pole_velocity_space())
    return StateTeacher(env, CartPoleExpert(env), **kwargs)


class ConstantLookahead:
    """A cheap look-ahead: action ``a`` leads to the observation ``-a * direction``.

    With an expert that always answers 0 and an agent that proposes 1, the raw feedback
    is ``sign(direction)`` at every step.
    """

    def __init__(self, direction: np.ndarray) -> None:
        self.direction = np.asarray(direction, dtype=np.float64)
        self.calls = 0

    def __call__(self, action: Any) -> np.ndarray:
        self.calls += 1
        return -float(np.asarray(action).ravel()[0]) * self.direction


def constant_teacher(noise: NoiseModel | str, seed: int = 0, k: int = 1) -> StateTeacher:
    return StateTeacher(
        None,
        lambda obs: 0,
        FeedbackSpace.from_indices(list(range(k))),
        threshold=0.0,
        noise=noise,
        lookahead=ConstantLookahead(np.ones(k)),
        seed=seed,
    )


# --- the look-ahead -----------------------------------------------------------------------


#: Scratch of MuJoCo's island solver: arena memory that every forward pass rewrites and
#: that the Python bindings hand out as copies, so it cannot be written back.
ISLAND_SCRATCH = {"dof_island", "iLD", "iM", "iM_colind", "map_dof2idof", "map_idof2dof"}


def mjdata_arrays(data: mujoco.MjData) -> dict[str, np.ndarray]:
    out = {}
    for name in dir(data):
        if name.startswith("_") or name in ISLAND_SCRATCH:
            continue
        try:
            value = getattr(data, name)
        except Exception:
            continue
        if isinstance(value, np.ndarray):
            out[name] = value.copy()
    return out


def test_lookahead_is_a_lookahead() -> None:
    env, _, _ = cartpole()
    assert isinstance(SimulatorLookahead(env), Lookahead)


def test_cartpole_lookahead_equals_a_real_step_and_restores() -> None:
    env, _, _ = cartpole()
    twin, _, _ = cartpole()
    lookahead = SimulatorLookahead(env)
    for t in range(30):
        action = t % 2
        predicted = {a: lookahead(a) for a in (PUSH_LEFT, PUSH_RIGHT)}
        np.testing.assert_array_equal(env.unwrapped.state, twin.unwrapped.state)
        obs, *_ = env.step(action)
        twin_obs, *_ = twin.step(action)
        np.testing.assert_array_equal(obs, twin_obs)
        np.testing.assert_array_equal(predicted[action], obs)
    assert env.get_wrapper_attr("_elapsed_steps") == 30


@pytest.mark.parametrize(
    ("env_id", "actions"),
    [
        ("Pendulum-v1", [np.array([2.0]), np.array([-1.5])]),
        ("MountainCar-v0", [0, 2]),
        ("MountainCarContinuous-v0", [np.array([1.0]), np.array([-0.5])]),
        ("Acrobot-v1", [0, 2]),
    ],
)
def test_classic_control_lookahead_restores(env_id: str, actions: list[Any]) -> None:
    env = gym.make(env_id)
    env.reset(seed=1)
    if env_id == "Acrobot-v1":
        env.unwrapped.torque_noise_max = 0.5  # stepping draws from the env's RNG
    lookahead = SimulatorLookahead(env)
    for action in actions * 3:
        predicted = lookahead(actions[0])
        again = lookahead(actions[0])
        np.testing.assert_array_equal(predicted, again)
        np.testing.assert_array_equal(predicted, env.step(actions[0])[0])
        env.step(action)


def test_mujoco_lookahead_restores_the_state_and_matches_a_real_step() -> None:
    env = gym.make("Reacher-v5")
    twin = gym.make("Reacher-v5")
    env.reset(seed=3)
    twin.reset(seed=3)
    lookahead = SimulatorLookahead(env)
    rng = np.random.default_rng(0)
    for _ in range(10):
        action = rng.uniform(-1.0, 1.0, size=2)
        before = mjdata_arrays(env.unwrapped.data)
        predicted = lookahead(action)
        lookahead(-action)
        after = mjdata_arrays(env.unwrapped.data)
        assert before.keys() == after.keys()
        for name in before:
            np.testing.assert_array_equal(before[name], after[name], err_msg=name)
        obs, reward, *_ = env.step(action)
        twin_obs, twin_reward, *_ = twin.step(action)
        np.testing.assert_array_equal(predicted, obs)
        np.testing.assert_array_equal(obs, twin_obs)
        assert reward == twin_reward


def test_a_rollout_restores_the_state_and_matches_real_steps() -> None:
    env = gym.make("Reacher-v5")
    twin = gym.make("Reacher-v5")
    obs, _ = env.reset(seed=3)
    twin.reset(seed=3)
    lookahead = SimulatorLookahead(env)
    policy = lambda o: np.clip(-o[8:10] * 5.0, -1.0, 1.0)  # noqa: E731
    before = mjdata_arrays(env.unwrapped.data)
    ahead = lookahead.rollout(policy, obs, 7)
    after = mjdata_arrays(env.unwrapped.data)
    for name in before:
        np.testing.assert_array_equal(before[name], after[name], err_msg=name)
    real = obs
    for _ in range(7):
        real = twin.step(policy(real))[0]
    np.testing.assert_array_equal(ahead, real)
    with pytest.raises(ValueError, match="steps must be an int >= 1"):
        lookahead.rollout(policy, obs, 0)


def test_a_teacher_with_a_horizon_points_from_the_state_to_the_experts_future() -> None:
    from tips_gym.tasks.experts import ReacherExpert
    from tips_gym.tasks.reacher import fingertip

    env = gym.make("TIPS/ReacherFixedTarget-v0")
    obs, info = env.reset(seed=0)
    space = FeedbackSpace(["x", "y"], fingertip)
    teacher = StateTeacher(env, ReacherExpert(), space, threshold=0.0, noise="expert", horizon=25)
    teacher.reset(obs, info)
    future = SimulatorLookahead(env).rollout(ReacherExpert(), obs, 25)
    want = np.sign(fingertip(future[None])[0] - fingertip(obs[None])[0])
    # the same answer whatever the agent proposes: it depends on the state only
    for action in (np.zeros(2), np.ones(2), -np.ones(2)):
        assert teacher(obs, action, info).tolist() == want.tolist()
    with pytest.raises(ValueError, match="horizon must be None or an int >= 1"):
        StateTeacher(env, ReacherExpert(), space, threshold=0.0, horizon=0)
    with pytest.raises(TypeError, match="needs a look-ahead with rollout"):
        StateTeacher(None, ReacherExpert(), space, threshold=0.0, horizon=5,
                     lookahead=lambda a: obs)  # fmt: skip


def test_lookahead_after_termination_is_quiet_and_restores() -> None:
    env, _, _ = cartpole()
    terminated = False
    while not terminated:
        _, _, terminated, _, _ = env.step(PUSH_RIGHT)
    lookahead = SimulatorLookahead(env)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        lookahead(PUSH_LEFT)
        lookahead(PUSH_LEFT)
    assert not [w for w in caught if "terminated" in str(w.message)]
    assert env.unwrapped.steps_beyond_terminated == 0


def test_lookahead_never_renders() -> None:
    env, _, _ = cartpole()
    env.unwrapped.render_mode = "human"
    rendered = []
    env.unwrapped.render = lambda: rendered.append(True)  # type: ignore[method-assign]
    SimulatorLookahead(env)(PUSH_LEFT)
    assert not rendered
    assert env.unwrapped.render_mode == "human"


def test_lookahead_applies_stateless_observation_wrappers() -> None:
    env, _, _ = cartpole()
    doubled = gym.wrappers.TransformObservation(env, lambda obs: 2 * obs, env.observation_space)
    raw = SimulatorLookahead(env)(PUSH_LEFT)
    np.testing.assert_array_equal(SimulatorLookahead(doubled)(PUSH_LEFT), 2 * raw)


def test_lookahead_rejects_stateful_observation_wrappers() -> None:
    env, _, _ = cartpole()
    with pytest.raises(TypeError, match="lookahead="):
        SimulatorLookahead(gym.wrappers.NormalizeObservation(env))


@pytest.mark.filterwarnings("ignore::DeprecationWarning")  # SWIG types of Box2D
def test_lookahead_rejects_envs_it_cannot_snapshot() -> None:
    env = gym.make("LunarLander-v3")
    with pytest.raises(TypeError, match="lookahead="):
        SimulatorLookahead(env)
    with pytest.raises(TypeError, match="lookahead="):
        StateTeacher(env, lambda obs: 0, pole_velocity_space(), threshold=0.0)


def test_lookahead_returns_a_copy() -> None:
    env, _, _ = cartpole()
    lookahead = SimulatorLookahead(env)
    first = lookahead(PUSH_LEFT)
    first[:] = 99.0
    assert not np.array_equal(lookahead(PUSH_LEFT), first)


# --- the state-space teacher, noiseless ---------------------------------------------------


def test_state_teacher_is_a_feedback_source() -> None:
    env, obs, info = cartpole()
    teacher = cartpole_teacher(env, noise="expert")
    assert isinstance(teacher, FeedbackSource)
    teacher.reset(obs, info)
    h = teacher(obs, PUSH_LEFT, info)
    assert h.dtype == np.int8 and h.shape == (1,)
    check_feedback(h, 1)
    teacher.close()


def test_expert_teacher_corrects_exactly_the_wrong_actions() -> None:
    env, obs, info = cartpole()
    expert = CartPoleExpert(env)
    teacher = cartpole_teacher(env, noise="expert")
    lookahead = SimulatorLookahead(env)
    teacher.reset(obs, info)
    rng = np.random.default_rng(0)
    wrong = 0
    for _ in range(300):
        action = int(rng.integers(2))
        # the true effect: pushing right makes the pole's angular velocity decrease
        assert lookahead(PUSH_RIGHT)[3] < lookahead(PUSH_LEFT)[3]
        h = teacher(obs, action, info)
        if action == expert(obs):
            assert h.tolist() == [0]
        else:
            wrong += 1
            # pushing right when the expert pushes left: the velocity should be higher
            assert h.tolist() == ([1] if action == PUSH_RIGHT else [-1])
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            obs, info = env.reset()
            teacher.reset(obs, info)
    assert wrong > 50
    assert teacher.steps == 300
    assert teacher.given == wrong


def test_teacher_leaves_the_env_unchanged() -> None:
    env, obs, info = cartpole(seed=5)
    twin, _, _ = cartpole(seed=5)
    teacher = cartpole_teacher(env, noise="non_expert", seed=0)
    teacher.reset(obs, info)
    rng = np.random.default_rng(1)
    for _ in range(100):
        action = int(rng.integers(2))
        teacher(obs, action, info)
        teacher(obs, 1 - action, info)
        np.testing.assert_array_equal(env.unwrapped.state, twin.unwrapped.state)
        assert env.unwrapped.steps_beyond_terminated == twin.unwrapped.steps_beyond_terminated
        step = env.step(action)
        twin_step = twin.step(action)
        np.testing.assert_array_equal(step[0], twin_step[0])
        assert step[1:4] == twin_step[1:4]
        obs, info = step[0], step[4]
        if step[2] or step[3]:
            obs, info = env.reset(seed=7)
            twin.reset(seed=7)
            teacher.reset(obs, info)


def test_threshold_silences_small_differences() -> None:
    env, obs, info = cartpole()
    diff = abs(SimulatorLookahead(env)(PUSH_LEFT)[3] - SimulatorLookahead(env)(PUSH_RIGHT)[3])
    wrong = 1 - CartPoleExpert(env)(obs)
    below = cartpole_teacher(env, noise="expert", threshold=diff * 1.01)
    above = cartpole_teacher(env, noise="expert", threshold=diff * 0.99)
    assert below(obs, wrong, info).tolist() == [0]
    assert above(obs, wrong, info).tolist() != [0]


def test_same_action_skips_the_lookahead() -> None:
    lookahead = ConstantLookahead(np.ones(1))
    teacher = StateTeacher(
        None,
        lambda obs: np.array([0.5]),
        FeedbackSpace.from_indices([0]),
        threshold=0.0,
        noise="expert",
        lookahead=lookahead,
    )
    assert teacher(None, np.array([0.5]), {}).tolist() == [0]
    assert lookahead.calls == 0
    assert teacher.steps == 1
    assert teacher(None, np.array([1.0]), {}).tolist() == [1]
    assert lookahead.calls == 2


def test_dict_observations_are_batched_per_key() -> None:
    def lookahead(action: Any) -> dict[str, np.ndarray]:
        return {"pos": np.array([float(action), 0.0]), "vel": np.array([-float(action)])}

    space = FeedbackSpace(["pos0", "vel"], lambda o: np.hstack([o["pos"][:, :1], o["vel"]]))
    teacher = StateTeacher(
        None, lambda obs: 1, space, threshold=0.0, noise="expert", lookahead=lookahead
    )
    assert teacher(None, 0, {}).tolist() == [1, -1]


def test_space_with_wrong_output_shape_raises() -> None:
    space = FeedbackSpace(["a"], lambda obs: np.zeros((1, 2)))
    teacher = StateTeacher(
        None, lambda obs: 1, space, threshold=0.0, lookahead=ConstantLookahead(np.ones(1)),
        noise="expert",  # answers at every step: the first one looks ahead
    )  # fmt: skip
    with pytest.raises(ValueError, match="shape"):
        teacher(None, 0, {})


# --- the noise model ----------------------------------------------------------------------


@pytest.fixture(scope="module")
def noisy_run() -> tuple[np.ndarray, np.ndarray]:
    """A non-expert teacher on CartPole, always asked about the wrong action."""
    env, obs, info = cartpole()
    expert = CartPoleExpert(env)
    noise = NoiseModel(feedback_probability=0.3, wrong_sign_probability=0.2)
    teacher = cartpole_teacher(env, noise=noise, seed=123)
    teacher.reset(obs, info)
    given, truth = [], []
    for _ in range(6000):
        action = expert(obs)
        given.append(teacher(obs, 1 - action, info)[0])
        truth.append(1 if action == PUSH_LEFT else -1)  # the noiseless answer
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            obs, info = env.reset()
            teacher.reset(obs, info)
    assert teacher.given == int(np.count_nonzero(given))
    return np.array(given), np.array(truth)


def test_feedback_rate_matches_the_probability(noisy_run: tuple[np.ndarray, np.ndarray]) -> None:
    given, _ = noisy_run
    rate = np.mean(given != 0)
    standard_error = math.sqrt(0.3 * 0.7 / len(given))
    assert abs(rate - 0.3) < 4 * standard_error


def test_wrong_sign_rate_matches_the_probability(
    noisy_run: tuple[np.ndarray, np.ndarray],
) -> None:
    given, truth = noisy_run
    nonzero = given != 0
    wrong = np.mean(given[nonzero] != truth[nonzero])
    standard_error = math.sqrt(0.2 * 0.8 / nonzero.sum())
    assert abs(wrong - 0.2) < 4 * standard_error


def test_non_expert_preset_rates() -> None:
    teacher = constant_teacher("non_expert", seed=4)
    h = np.array([teacher(None, 1, {})[0] for _ in range(4000)])
    standard_error = math.sqrt(0.25 / len(h))
    assert abs(np.mean(h != 0) - 0.5) < 4 * standard_error
    assert abs(np.mean(h[h != 0] == -1) - 0.1) < 4 * math.sqrt(0.09 / np.sum(h != 0))


def test_delay_shifts_feedback_and_is_cleared_at_reset() -> None:
    env, obs, info = cartpole(seed=2)
    noise = NOISE_PRESETS["non_expert"]
    prompt = cartpole_teacher(env, noise=noise, seed=9)
    delayed = cartpole_teacher(env, noise=dataclasses.replace(noise, delay=3), seed=9)
    rng = np.random.default_rng(2)
    episodes: list[tuple[list[int], list[int]]] = []
    for _ in range(6):
        prompt.reset(obs, info)
        delayed.reset(obs, info)
        now, late = [], []
        done = False
        while not done:
            action = int(rng.integers(2))
            now.append(int(prompt(obs, action, info)[0]))
            late.append(int(delayed(obs, action, info)[0]))
            obs, _, terminated, truncated, info = env.step(action)
            done = terminated or truncated
        obs, info = env.reset()
        episodes.append((now, late))
    for now, late in episodes:
        assert late[:3] == [0, 0, 0]
        assert late[3:] == now[: len(now) - 3]
    assert any(any(now[-3:]) for now, _ in episodes)  # some feedback was dropped at reset


def test_one_key_keeps_the_largest_relative_coordinate() -> None:
    env, obs, info = cartpole()
    space = FeedbackSpace.from_indices([1, 3], names=["cart_velocity", "pole_angular_velocity"])
    expert = CartPoleExpert(env)
    wrong = 1 - expert(obs)
    lookahead = SimulatorLookahead(env)
    diff = np.abs(lookahead(expert(obs))[[1, 3]] - lookahead(wrong)[[1, 3]])
    both = StateTeacher(env, expert, space, threshold=0.0, noise="expert")
    full = both(obs, wrong, info)
    assert np.count_nonzero(full) == 2
    one_key = NoiseModel(one_key=True)
    for favoured in (0, 1):
        threshold = np.empty(2)
        threshold[1 - favoured] = diff[1 - favoured] * 0.5  # relative size 2 ...
        threshold[favoured] = diff[favoured] * 0.25  # ... against 4
        teacher = StateTeacher(env, expert, space, threshold=threshold, noise=one_key)
        h = teacher(obs, wrong, info)
        expected = np.zeros(2, dtype=np.int8)
        expected[favoured] = full[favoured]
        np.testing.assert_array_equal(h, expected)


def test_decay_lowers_the_rate_across_episodes() -> None:
    decay = 0.002
    teacher = constant_teacher(NoiseModel(feedback_probability=1.0, decay=decay), seed=0)
    h = []
    for _ in range(6):  # reset does not restart the decay
        teacher.reset(None, {})
        h.extend(int(teacher(None, 1, {})[0]) for _ in range(500))
    rates = np.mean(np.array(h).reshape(6, 500) != 0, axis=1)
    expected = [np.mean(np.exp(-decay * np.arange(500 * i, 500 * (i + 1)))) for i in range(6)]
    assert np.all(np.diff(rates[:4]) < 0)
    np.testing.assert_allclose(rates, expected, atol=0.07)
    assert rates[-1] < 0.05


def test_same_seed_same_feedback_and_reset_does_not_reseed() -> None:
    def run(teacher: StateTeacher) -> list[int]:
        out = []
        for _ in range(3):
            teacher.reset(None, {})
            out.extend(int(teacher(None, 1, {})[0]) for _ in range(100))
        return out

    first = run(constant_teacher("non_expert", seed=11))
    assert first == run(constant_teacher("non_expert", seed=11))
    assert first != run(constant_teacher("non_expert", seed=12))
    assert first[:100] != first[100:200]


# --- arguments ----------------------------------------------------------------------------


def test_presets() -> None:
    assert resolve_noise("expert") == NoiseModel()
    assert resolve_noise("non_expert") == NoiseModel(
        feedback_probability=0.5, wrong_sign_probability=0.1, one_key=True
    )
    custom = NoiseModel(delay=2)
    assert resolve_noise(custom) is custom


def test_unknown_preset_lists_the_accepted_names() -> None:
    with pytest.raises(ValueError, match="non_expert"):
        resolve_noise("novice")
    env, _, _ = cartpole()
    with pytest.raises(ValueError, match="expert"):
        cartpole_teacher(env, noise="novice")
    with pytest.raises(TypeError):
        resolve_noise(0.5)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("kwargs", "error"),
    [
        ({"feedback_probability": 1.5}, ValueError),
        ({"feedback_probability": -0.1}, ValueError),
        ({"wrong_sign_probability": 2.0}, ValueError),
        ({"feedback_probability": "high"}, TypeError),
        ({"decay": -0.1}, ValueError),
        ({"decay": math.inf}, ValueError),
        ({"delay": -1}, ValueError),
        ({"delay": 1.5}, TypeError),
        ({"delay": True}, TypeError),
        ({"one_key": "yes"}, TypeError),
    ],
)
def test_bad_noise_models_raise(kwargs: dict[str, Any], error: type[Exception]) -> None:
    with pytest.raises(error):
        NoiseModel(**kwargs)


@pytest.mark.parametrize("threshold", [[0.1, 0.2], np.zeros((1, 1)), -0.1, math.nan])
def test_bad_threshold_raises(threshold: Any) -> None:
    env, _, _ = cartpole()
    with pytest.raises(ValueError, match="threshold"):
        cartpole_teacher(env, threshold=threshold)


def test_threshold_per_coordinate() -> None:
    env, _, _ = cartpole()
    space = FeedbackSpace.from_indices([1, 3])
    teacher = cartpole_teacher(env, space=space, threshold=[0.1, 0.2])
    np.testing.assert_array_equal(teacher.threshold, [0.1, 0.2])
    assert cartpole_teacher(env, space=space, threshold=0.3).threshold.tolist() == [0.3, 0.3]


def test_bad_teacher_arguments_raise() -> None:
    env, _, _ = cartpole()
    with pytest.raises(TypeError, match="FeedbackSpace"):
        StateTeacher(env, CartPoleExpert(), [3], threshold=0.0)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="expert"):
        StateTeacher(env, "lqr", pole_velocity_space(), threshold=0.0)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="lookahead"):
        StateTeacher(None, CartPoleExpert(), pole_velocity_space(), threshold=0.0)
    with pytest.raises(TypeError, match="lookahead"):
        StateTeacher(
            env,
            CartPoleExpert(),
            pole_velocity_space(),
            threshold=0.0,
            lookahead=3,  # type: ignore[arg-type]
        )


# --- the action-space teacher -------------------------------------------------------------


def box_teacher(**kwargs: Any) -> ActionTeacher:
    kwargs.setdefault("noise", "expert")
    kwargs.setdefault("threshold", 0.1)
    return ActionTeacher(
        lambda obs: np.array([0.5, -0.5], dtype=np.float32),
        action_space=gym.spaces.Box(-1.0, 1.0, shape=(2,)),
        **kwargs,
    )


def test_action_teacher_gives_the_sign_of_the_correction() -> None:
    teacher = box_teacher()
    assert isinstance(teacher, FeedbackSource)
    h = teacher(None, np.array([0.0, -0.45]), {})
    assert h.dtype == np.int8 and h.tolist() == [1, 0]
    assert teacher(None, np.array([1.0, -1.0]), {}).tolist() == [-1, 1]
    assert teacher(None, np.array([0.5, -0.5]), {}).tolist() == [0, 0]
    per_dimension = box_teacher(threshold=[0.6, 0.1])
    assert per_dimension(None, np.array([0.0, 0.0]), {}).tolist() == [0, -1]
    assert teacher.steps == 3 and teacher.given == 2


def test_action_teacher_shares_the_noise_pipeline() -> None:
    noise = NoiseModel(feedback_probability=0.7, wrong_sign_probability=0.3, delay=2)
    teacher = box_teacher(noise=noise, seed=5)
    state = constant_teacher(noise, seed=5, k=2)
    for _ in range(200):
        np.testing.assert_array_equal(teacher(None, np.array([0.0, -1.0]), {}), state(None, 1, {}))
    teacher.reset(None, {})
    assert teacher(None, np.array([0.0, -1.0]), {}).tolist() == [0, 0]


def test_action_teacher_without_an_action_space() -> None:
    teacher = ActionTeacher(
        lambda obs: np.array([[1.0, 2.0]]), threshold=[0.0, 0.5], noise="expert"
    )
    assert teacher(None, np.array([[0.0, 2.2]]), {}).tolist() == [1, 0]
    with pytest.raises(ValueError, match="dimensions"):
        teacher(None, np.zeros(3), {})


def test_action_teacher_bad_arguments_raise() -> None:
    with pytest.raises(TypeError, match="Box"):
        ActionTeacher(lambda obs: 0, threshold=0.1, action_space=gym.spaces.Discrete(2))
    with pytest.raises(ValueError, match="threshold"):
        box_teacher(threshold=[0.1, 0.1, 0.1])
    teacher = ActionTeacher(lambda obs: np.zeros(2), threshold=[0.1, 0.1, 0.1])
    with pytest.raises(ValueError, match="threshold"):
        teacher(None, np.ones(2), {})


def test_target_teacher_gives_the_sign_of_the_experts_correction() -> None:
    from tips_gym.feedback import TargetTeacher

    teacher = TargetTeacher(
        lambda obs: np.asarray(obs), lambda obs: 0, threshold=[0.1, 0.2], noise="expert"
    )
    assert teacher(np.array([0.5, -0.5]), None, {}).tolist() == [1, -1]
    assert teacher(np.array([-0.05, 0.15]), None, {}).tolist() == [0, 0]
    with pytest.raises(TypeError, match="corrections"):
        TargetTeacher(None, lambda obs: 0, threshold=0.1)  # type: ignore[arg-type]


def test_lunar_lander_teacher_follows_the_heuristics_targets() -> None:
    from tips_gym import presets
    from tips_gym.feedback import TargetTeacher

    env = gym.make("LunarLanderContinuous-v3")
    teacher = presets.make_teacher(env, "LunarLanderContinuous-v3", "expert", seed=0)
    assert isinstance(teacher, TargetTeacher)
    high = np.array([0.0, 1.2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], dtype=np.float32)
    tilted = np.array([0.0, 0.0, 0.0, 0.0, 0.3, 0.0, 0.0, 0.0], dtype=np.float32)
    assert teacher(high, None, {}).tolist() == [-1, 0]  # come down
    assert teacher(tilted, None, {}).tolist() == [0, -1]  # turn back upright


def test_reacher_action_teacher_shares_the_expert() -> None:
    import tips_gym  # noqa: F401
    from tips_gym import presets
    from tips_gym.tasks.experts import ReacherExpert

    env = gym.make("TIPS/ReacherFixedTarget-v0")
    obs, _ = env.reset(seed=0)
    teacher = presets.make_action_teacher(env, "TIPS/ReacherFixedTarget-v0", "expert", seed=0)
    expert = ReacherExpert()(obs)
    h = teacher(obs, expert - 0.5, {})
    assert h.tolist() == [1, 1]


@pytest.mark.parametrize(
    "noise",
    [
        "non_expert",
        NoiseModel(feedback_probability=0.3, decay=0.001, wrong_sign_probability=0.2, delay=2),
    ],
)
def test_a_dropped_answer_skips_the_lookahead_and_changes_no_feedback(noise: Any) -> None:
    env, obs, info = cartpole(3)
    looks = [ConstantLookahead([1.0, -1.0]), ConstantLookahead([1.0, -1.0])]
    space = FeedbackSpace.from_indices([0, 1])
    teachers = [
        StateTeacher(env, lambda o: 0, space, threshold=0.0, noise=noise, seed=5,
                     lookahead=look, skip_dropped=skip)
        for skip, look in zip((True, False), looks, strict=True)
    ]  # fmt: skip
    answers = [[t(obs, 1, info).tolist() for _ in range(300)] for t in teachers]
    assert answers[0] == answers[1]
    assert any(any(h) for h in answers[0]) and any(not any(h) for h in answers[0])
    assert looks[1].calls == 600
    assert 0 < looks[0].calls < 0.75 * 600 and looks[0].calls % 2 == 0  # dropped: none


def test_a_dropped_answer_skips_the_rollout_and_changes_no_feedback() -> None:
    env, obs, info = cartpole(4)
    rollouts = []

    class Counting(SimulatorLookahead):
        def rollout(self, policy: Any, obs: Any, steps: int) -> Any:
            rollouts.append(steps)
            return super().rollout(policy, obs, steps)

    teachers = [
        StateTeacher(env, CartPoleExpert(env), pole_velocity_space(), threshold=0.0, seed=2,
                     lookahead=Counting(env), horizon=3, skip_dropped=skip)
        for skip in (True, False)
    ]  # fmt: skip
    answers: list[list[list[int]]] = [[], []]
    for _ in range(60):
        for teacher, out in zip(teachers, answers, strict=True):
            out.append(teacher(obs, PUSH_LEFT, info).tolist())
        obs, _, terminated, truncated, info = env.step(env.action_space.sample())
        if terminated or truncated:
            obs, info = env.reset()
    assert answers[0] == answers[1] and any(any(h) for h in answers[0])
    assert 60 < len(rollouts) < 120  # every step for the old one, about half for the new
