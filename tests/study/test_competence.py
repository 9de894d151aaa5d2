"""The competence check: an agent that only obeys a teacher reaches the task's goal."""

from __future__ import annotations

import pytest

from tips_gym.study.competence import competent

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
    pytest.param("TIPS/ReacherFixedTarget-v0", "action", marks=pytest.mark.simulator),
    pytest.param("LunarLanderContinuous-v3", "state", marks=pytest.mark.simulator),
    pytest.param("LunarLanderContinuous-v3", "action", marks=pytest.mark.simulator),
]


@pytest.mark.parametrize(("env_id", "kind"), ORACLES)
def test_an_agent_obeying_the_oracle_teacher_reaches_the_goal(env_id, kind):
    assert all(competent(env_id, kind, "oracle", "expert", episodes=3))


@pytest.mark.simulator
def test_the_reacher_state_oracle_fails_the_check_falling_silent_near_the_target():
    assert not any(competent("TIPS/ReacherFixedTarget-v0", "state", "oracle", episodes=2))


def test_an_unknown_kind_teacher_or_task_is_refused():
    with pytest.raises(ValueError, match="kind"):
        competent("CartPole-v1", "both")
    with pytest.raises(ValueError, match="teacher"):
        competent("CartPole-v1", "state", "person")
    with pytest.raises(ValueError, match="no competence goal"):
        competent("Pendulum-v1", "state")
