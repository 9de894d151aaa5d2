"""Reaction times and credit assignment: late feedback labels the states it answers."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from tips_gym import FeedbackSpace, TIPSWrapper
from tips_gym.core.credit import (
    NO_DELAY,
    PERSON,
    CreditAssigner,
    ReactionTime,
    control_period,
    declared,
)
from tips_gym.methods.dcoach import DCOACHWrapper

SMALL = {"n_exploration_steps": 60, "fdm_initial_updates": 5, "fdm_updates_per_episode": 2}
# The tiny model-learning phase is far from a good FDM, and says so.
pytestmark = pytest.mark.filterwarnings("ignore:the forward dynamics model:RuntimeWarning")


def test_a_reaction_time_is_cut_at_two_spreads_and_its_weights_sum_to_one() -> None:
    person = ReactionTime(mean=0.3, spread=0.075)
    assert (person.low, person.high) == (0.15, 0.45)
    lags, weights = person.weights(step_seconds=0.02)
    assert lags[0] == 8 and lags[-1] in (22, 23)  # 0.15 s and 0.45 s at 50 Hz, rounded
    assert weights.sum() == pytest.approx(1.0)
    assert lags[np.argmax(weights)] == 15  # the mean, 0.3 s
    rng = np.random.default_rng(0)
    draws = [person.draw(rng) for _ in range(2000)]
    assert min(draws) >= 0.15 and max(draws) <= 0.45
    assert np.mean(draws) == pytest.approx(0.3, abs=0.01)


def test_a_reaction_time_without_spread_is_one_lag() -> None:
    lags, weights = ReactionTime(mean=0.2).weights(step_seconds=0.02)
    assert lags.tolist() == [10] and weights.tolist() == [1.0]
    assert NO_DELAY.none and not PERSON.none


@pytest.mark.parametrize(
    ("fields", "error"),
    [
        ({"mean": -0.1}, ValueError),
        ({"spread": float("nan")}, ValueError),
        ({"mean": "1"}, TypeError),
    ],
)
def test_a_reaction_time_refuses_what_is_not_seconds(fields: dict[str, Any], error: type) -> None:
    with pytest.raises(error, match="seconds"):
        ReactionTime(**fields)


def test_a_reaction_time_round_trips_through_its_dict_and_refuses_others() -> None:
    assert ReactionTime.from_dict(PERSON.to_dict()) == PERSON
    assert ReactionTime.from_dict(None) == NO_DELAY
    with pytest.raises(ValueError, match="mean"):
        ReactionTime.from_dict({"mean": 0.3})


def test_a_tap_is_credited_to_the_states_its_reaction_time_reaches() -> None:
    credit: CreditAssigner[int] = CreditAssigner(ReactionTime(0.3, 0.05), seconds=0.1, k=1)
    decided = []
    for t in range(12):
        decided += credit.push(t, np.array([-1 if t == 8 else 0]))
    decided += credit.flush()
    assert [step for step, _ in decided] == [4, 5, 6]  # 8 - 4 .. 8 - 2 steps of 0.1 s
    assert all(h.tolist() == [-1] for _, h in decided)


def test_a_held_key_labels_each_state_once_and_opposite_signals_cancel() -> None:
    credit: CreditAssigner[int] = CreditAssigner(ReactionTime(0.2), seconds=0.1, k=2)
    signals = {3: [1, 1], 4: [1, -1], 5: [1, 0]}
    decided = []
    for t in range(8):
        decided += credit.push(t, np.array(signals.get(t, [0, 0])))
    assert [(step, h.tolist()) for step, h in decided] == [(1, [1, 1]), (2, [1, -1]), (3, [1, 0])]


def test_signals_after_the_episode_reach_its_last_states() -> None:
    credit: CreditAssigner[int] = CreditAssigner(ReactionTime(0.2), seconds=0.1, k=1)
    for t in range(5):
        assert credit.push(t, np.zeros(1)) == []
    credit.late([np.array([0]), np.array([1])])  # arrive at steps 5 and 6
    assert [(step, h.tolist()) for step, h in credit.flush()] == [(4, [1])]


def test_the_control_period_comes_from_the_env() -> None:
    assert control_period(gym.make("CartPole-v1")) == pytest.approx(0.02)
    assert control_period(gym.make("Pendulum-v1")) == pytest.approx(0.05)
    assert control_period(object()) is None


def test_a_source_declares_a_reaction_time_or_nothing() -> None:
    class Late:
        reaction_time = "0.3 s"

    assert declared(object()) == NO_DELAY
    with pytest.raises(TypeError, match="ReactionTime"):
        declared(Late())


class Scripted:
    """Gives ``h`` at the steps of ``at`` (counted in the episode), late by ``reaction``."""

    def __init__(self, at: dict[int, int], reaction: ReactionTime | None, seconds: float) -> None:
        self.at, self.reaction_time, self.step_seconds = at, reaction, seconds
        self.episodes: list[list[np.ndarray]] = []
        self._step = 0

    @property
    def seen(self) -> list[np.ndarray]:
        """The first episode's observations, by step."""
        return self.episodes[0]

    def reset(self, obs: Any, info: dict[str, Any]) -> None:
        self._step = 0
        self.episodes.append([np.asarray(obs, dtype=np.float32)])

    def __call__(self, obs: Any, action: Any, info: dict[str, Any]) -> np.ndarray:
        if self._step:
            self.episodes[-1].append(np.asarray(obs, dtype=np.float32))
        h = self.at.get(self._step, 0)
        self._step += 1
        return np.array([h], dtype=np.int8)

    def late_feedback(self) -> list[np.ndarray]:
        return [np.array([1], dtype=np.int8)]  # one more signal after the last step

    def close(self) -> None:
        pass


def _tips(source: Scripted, **kwargs: Any) -> TIPSWrapper:
    return TIPSWrapper(
        gym.make("CartPole-v1"), source, FeedbackSpace.from_indices([3]), seed=0,
        progress=False, **SMALL, **kwargs,
    )  # fmt: skip


def _episode(env: Any, steps: int) -> None:
    obs, _ = env.reset(seed=1)
    for _ in range(steps):
        obs, *_ = env.step(env.predict(obs)[0])
    env.reset(seed=2)  # closes the episode: late signals and the last states are credited


def test_tips_labels_the_states_a_late_signal_answers() -> None:
    source = Scripted({6: 1}, ReactionTime(0.1), seconds=0.02)  # 5 steps late
    env = _tips(source)
    _episode(env, 9)
    assert env.crediting
    rows = env.demonstrations.sampled_rows()["observations"]
    flat = env.realiser.flatten
    assert len(rows) == 2  # the state the signal at step 6 answers, and the late one's
    assert np.array_equal(rows[0], flat(source.seen[1]))  # step 6 - 5
    assert np.array_equal(rows[1], flat(source.seen[8 + 1 - 5]))  # after the end: step 9 - 5
    assert env.last_episode["feedback_steps"] == 1  # the signal's own step was substituted
    assert [h.tolist() for h in env.late_feedback] == [[1]]


def test_without_credit_assignment_a_signal_labels_its_own_step() -> None:
    source = Scripted({6: 1}, ReactionTime(0.1), seconds=0.02)
    env = _tips(source, credit_assignment=False)
    _episode(env, 9)
    assert not env.crediting
    rows = env.demonstrations.sampled_rows()["observations"]
    assert len(rows) == 1 and np.array_equal(rows[0], env.realiser.flatten(source.seen[6]))


def test_a_source_that_answers_at_once_is_taught_as_before() -> None:
    runs = []
    for reaction in (None, NO_DELAY):
        env = _tips(Scripted({2: 1, 3: -1, 7: 1}, reaction, seconds=0.02))
        _episode(env, 9)
        assert not env.crediting
        runs.append(env.demonstrations.sampled_rows())
    for name in runs[0]:
        assert np.array_equal(runs[0][name], runs[1][name])


def test_dcoach_labels_the_late_signal_s_state_with_its_executed_action() -> None:
    source = Scripted({6: 1}, ReactionTime(0.1), seconds=0.02)
    env = DCOACHWrapper(gym.make("CartPole-v1"), source, n_normalisation_steps=20, seed=0)
    obs, _ = env.reset(seed=1)
    executed = []
    for _ in range(9):
        obs, *_, info = env.step(env.predict(obs)[0])
        executed.append(info["tips"]["action"])
    env.reset(seed=2)
    rows = env.demonstrations.sampled_rows()
    assert len(rows["observations"]) == 2
    assert np.array_equal(rows["observations"][0], source.seen[1])
    assert rows["actions"][0].tolist() == [min(int(executed[1]) + 1, 1)]  # "more", clipped
