"""The competence check: an agent that only obeys a fair teacher reaches the task's goal."""

from __future__ import annotations

import pytest

from tips_gym.tasks.fair import competent

CASES = [
    ("CartPole-v1", "state"),
    ("CartPole-v1", "action"),
    pytest.param("TIPS/ReacherFixedTarget-v0", "state", marks=pytest.mark.simulator),
    pytest.param("TIPS/ReacherFixedTarget-v0", "action", marks=pytest.mark.simulator),
    pytest.param("LunarLanderContinuous-v3", "action", marks=pytest.mark.simulator),
]


@pytest.mark.parametrize(("env_id", "kind"), CASES)
def test_an_agent_obeying_the_fair_teacher_reaches_the_goal(env_id, kind):
    assert all(competent(env_id, kind, "expert", episodes=3))


def test_an_unknown_kind_or_task_is_refused():
    with pytest.raises(ValueError, match="kind"):
        competent("CartPole-v1", "both")
    with pytest.raises(ValueError, match="no fair teachers"):
        competent("Pendulum-v1", "state")
