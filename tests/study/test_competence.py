"""The competence check: an agent that only obeys a teacher reaches the task's goal."""

from __future__ import annotations

import dataclasses

import pytest

from tips_gym.study.competence import FAILS, KINDS, TEACHERS, competent
from tips_gym.tasks import registry
from tips_gym.tasks.fair import GOALS, VELOCITY_ID

FAIR = [
    ("CartPole-v1", "state"),
    ("CartPole-v1", "action"),
    pytest.param("TIPS/ReacherFixedTarget-v0", "state", marks=pytest.mark.simulator),
    pytest.param("TIPS/ReacherFixedTarget-v0", "action", marks=pytest.mark.simulator),
    pytest.param("LunarLanderContinuous-v3", "state", marks=pytest.mark.simulator),
    pytest.param("LunarLanderContinuous-v3", "action", marks=pytest.mark.simulator),
]


@pytest.mark.parametrize(("env_id", "kind"), FAIR)
def test_an_agent_obeying_the_fair_teacher_reaches_the_goal(env_id, kind):
    assert all(competent(env_id, kind, "fair", "expert", episodes=3))


ORACLES = [
    ("CartPole-v1", "state"),
    ("CartPole-v1", "action"),
    pytest.param("TIPS/ReacherFixedTarget-v0", "state", marks=pytest.mark.simulator),
    pytest.param("TIPS/ReacherFixedTarget-v0", "action", marks=pytest.mark.simulator),
    pytest.param("LunarLanderContinuous-v3", "state", marks=pytest.mark.simulator),
    pytest.param("LunarLanderContinuous-v3", "action", marks=pytest.mark.simulator),
]


@pytest.mark.parametrize(("env_id", "kind"), ORACLES)
def test_an_agent_obeying_the_oracle_teacher_reaches_the_goal(env_id, kind):
    assert all(competent(env_id, kind, "oracle", "expert", episodes=3))


@pytest.mark.simulator
def test_the_one_step_reacher_state_oracle_fails_the_check_that_its_rollout_passes(
    monkeypatch,
):
    # the earlier oracle, sign(g(s* after a*) - g(s' after a)): one step's difference of
    # the fingertip's position is mostly its velocity's, and the obeying arm never settles
    env_id = "TIPS/ReacherFixedTarget-v0"
    one_step = dataclasses.replace(registry.get(env_id), teacher_horizon=None)
    monkeypatch.setitem(registry._PRESETS, env_id, one_step)
    assert not any(competent(env_id, "state", "oracle", episodes=2))


def test_every_teacher_is_either_checked_to_pass_or_listed_as_failing():
    def key(p):
        values = p.values if hasattr(p, "values") else p
        return tuple(values)

    passing = {(*key(p), "fair") for p in FAIR} | {(*key(p), "oracle") for p in ORACLES}
    every = {(e, k, t) for e in GOALS for k in KINDS for t in TEACHERS if e != VELOCITY_ID}
    assert passing | FAILS == every and not passing & FAILS


def test_an_unknown_kind_teacher_or_task_is_refused():
    with pytest.raises(ValueError, match="kind"):
        competent("CartPole-v1", "both")
    with pytest.raises(ValueError, match="teacher"):
        competent("CartPole-v1", "state", "person")
    with pytest.raises(ValueError, match="no competence goal"):
        competent("Pendulum-v1", "state")
