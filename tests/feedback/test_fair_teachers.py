"""Fair teachers: the direction from the current state, the same intention for both kinds."""

from __future__ import annotations

import pickle

import gymnasium as gym
import numpy as np
import pytest

from tips_gym.core.spaces import FeedbackSpace
from tips_gym.feedback.competence import candidate_actions, obey
from tips_gym.feedback.fair import FairActionTeacher, FairStateTeacher, expert_intention
from tips_gym.feedback.lookahead import SimulatorLookahead
from tips_gym.feedback.teachers import NoiseModel


def test_state_teacher_gives_the_sign_of_the_wanted_change_gated_on_its_size():
    teacher = FairStateTeacher(lambda obs: np.array(obs), threshold=[0.1, 0.5], noise="expert")
    assert teacher([0.2, -0.4], None, {}).tolist() == [1, 0]
    assert teacher([-0.2, -0.6], None, {}).tolist() == [-1, -1]


def test_state_teacher_ignores_the_agents_action():
    teacher = FairStateTeacher(lambda obs: np.array([0.3]), threshold=0.0, noise="expert")
    assert teacher(None, 0, {}).tolist() == teacher(None, 1, {}).tolist() == [1]


def test_perception_noise_is_reproducible_from_the_seed_and_changes_answers():
    def answers(seed):
        teacher = FairStateTeacher(
            lambda obs: np.array([0.01]),
            threshold=0.0,
            noise="expert",
            perception=0.05,
            seed=seed,
        )
        return [int(teacher(None, 0, {})[0]) for _ in range(200)]

    assert answers(3) == answers(3)
    assert answers(3) != answers(4)
    assert 0.2 < answers(3).count(-1) / 200 < 0.5  # P(N(0.01, 0.05) < 0) = 0.42


def test_action_teacher_corrects_toward_its_models_action():
    teacher = FairActionTeacher(
        lambda obs: np.array([1.0, -1.0]),
        lambda obs, change: 0.5 * change,
        threshold=0.1,
        noise="expert",
        action_space=gym.spaces.Box(-1, 1, (2,)),
    )
    assert teacher(None, np.array([0.45, 0.0]), {}).tolist() == [0, -1]


def test_mental_rotation_turns_the_change_and_keeps_its_length():
    teacher = FairActionTeacher(
        lambda obs: np.array([1.0, 0.0]),
        lambda obs, c: c,
        threshold=0.0,
        noise="expert",
        rotation=0.5,
        seed=0,
    )
    turned = [teacher._turn(np.array([1.0, 0.0])) for _ in range(50)]
    assert np.allclose([np.linalg.norm(t) for t in turned], 1.0)
    assert np.std([t[1] for t in turned]) > 0.2


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"perception": -1.0}, "perception"),
        ({"perception": "0.1"}, "perception"),
        ({"noise": NoiseModel(), "threshold": -1}, "threshold"),
    ],
)
def test_bad_settings_are_refused_naming_the_setting(kwargs, message):
    settings = {"threshold": 0.1, **kwargs}
    with pytest.raises((TypeError, ValueError), match=message):
        FairStateTeacher(lambda obs: np.zeros(1), **settings)


def test_a_non_finite_intention_is_refused():
    teacher = FairStateTeacher(lambda obs: np.array([np.nan]), threshold=0.1, noise="expert")
    with pytest.raises(ValueError, match="non-finite"):
        teacher(None, 0, {})


def test_expert_intention_is_the_change_of_the_experts_next_state_and_pickles():
    env = gym.make("CartPole-v1")
    obs, _ = env.reset(seed=0)
    space = FeedbackSpace.from_indices([3], names=["pole_angular_velocity"])
    intention = expert_intention(lambda o: 1, SimulatorLookahead(env), space)
    state = env.unwrapped.state.copy()
    ahead = SimulatorLookahead(env)(1)
    assert intention(obs) == pytest.approx([ahead[3] - obs[3]])
    assert np.array_equal(env.unwrapped.state, state)  # the look-ahead left the env alone
    pickle.dumps(FairStateTeacher(lambda_free_intention, threshold=0.1))


def lambda_free_intention(obs):
    return np.zeros(1)


def test_candidates_cover_the_box_within_the_bounds():
    box = gym.spaces.Box(-1.0, 1.0, (2,))
    grid = np.stack(candidate_actions(box, 5, bounds=0.4))
    assert grid.shape == (25, 2)
    assert grid.min() == pytest.approx(-0.4) and grid.max() == pytest.approx(0.4)
    assert candidate_actions(gym.spaces.Discrete(3, start=1)) == [1, 2, 3]


def test_an_agent_obeying_a_teacher_that_points_the_wrong_way_fails():
    env = gym.make("CartPole-v1")
    lookahead = SimulatorLookahead(env)
    space = FeedbackSpace.from_indices([3], names=["pole_angular_velocity"])
    right = expert_intention(_balance, lookahead, space)
    teacher = FairStateTeacher(lambda obs: -right(obs), threshold=0.0, noise="expert")
    runs = obey(env, teacher, kind="state", error_constant=0.1, space=space, episodes=1)
    assert runs[0].reward < 100


def _balance(obs):
    return int(obs[2] + 0.5 * obs[3] > 0)


class _Approach:
    """An intention that shrinks, then grows (the agent passes the goal and moves away)."""

    def __init__(self, sizes):
        self.sizes, self.t = list(sizes), 0

    def __call__(self, obs):
        size = self.sizes[min(self.t, len(self.sizes) - 1)]
        self.t += 1
        return np.array([size, -size])


def test_hold_is_pressed_inside_the_band_when_the_wanted_change_grows():
    from tips_gym.core.protocol import Control

    sizes = [0.5, 0.01, 0.005, 0.008, 0.3]
    teacher = FairStateTeacher(_Approach(sizes), threshold=0.001, noise="expert", hold=0.02)
    teacher.reset(None, {})
    answers = [(teacher(None, 0, {}).tolist(), teacher.control()) for _ in sizes]
    assert answers == [
        ([1, -1], Control.NONE),  # outside the band: direction keys
        ([1, -1], Control.NONE),  # inside, coming closer: direction keys as without HOLD
        ([1, -1], Control.NONE),
        ([0, 0], Control.HOLD),  # inside, moving away: HOLD
        ([1, -1], Control.NONE),  # outside again
    ]


def test_without_a_hold_band_the_teacher_never_holds_and_answers_as_before():
    sizes = [0.5, 0.01, 0.005, 0.008, 0.3]
    plain = FairStateTeacher(_Approach(sizes), threshold=0.001, noise="non_expert", seed=3)
    banded = FairStateTeacher(
        _Approach(sizes), threshold=0.001, noise="non_expert", seed=3, hold=1e-9
    )
    a = [(plain(None, 0, {}).tolist(), plain.control().value) for _ in sizes]
    b = [banded(None, 0, {}).tolist() for _ in sizes]
    assert all(control == "none" for _, control in a)
    assert [h for h, _ in a] == b  # a band nothing falls in changes nothing


@pytest.mark.parametrize("hold", [-0.1, float("inf"), "0.1"])
def test_a_bad_hold_band_is_refused(hold):
    with pytest.raises((TypeError, ValueError), match="hold"):
        FairStateTeacher(lambda obs: np.zeros(2), threshold=0.0, hold=hold)
