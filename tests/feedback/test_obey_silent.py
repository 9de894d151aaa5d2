"""What an obeying agent does on steps without feedback: hold its last action, or idle."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from tips_gym.core.spaces import FeedbackSpace
from tips_gym.feedback.competence import obey

SPACE = FeedbackSpace.from_indices([2], names=["angular_velocity"])


class _Actions(gym.Wrapper):
    """Records the actions the agent executes."""

    def __init__(self, env):
        super().__init__(env)
        self.actions = []

    def step(self, action):
        self.actions.append(np.asarray(action, dtype=np.float64).copy())
        return super().step(action)


class _Once:
    """Asks for a faster spin at the first step of an episode, then says nothing."""

    def reset(self, obs, info):
        self.step = 0

    def __call__(self, obs, action, info):
        self.step += 1
        return np.array([1 if self.step == 1 else 0], dtype=np.int8)


def _actions(silent):
    env = _Actions(gym.make("Pendulum-v1", max_episode_steps=5))
    obey(env, _Once(), kind="state", error_constant=1.0, space=SPACE, episodes=1, silent=silent)
    return np.array(env.actions)


def test_a_holding_agent_repeats_the_action_it_realised():
    actions = _actions("hold")
    assert np.abs(actions[0]).max() > 0 and (actions == actions[0]).all()


def test_an_idle_agent_does_nothing_without_feedback():
    actions = _actions("idle")
    assert np.abs(actions[0]).max() > 0 and (actions[1:] == 0).all()


def test_idling_needs_a_box_and_a_known_rule():
    with pytest.raises(ValueError, match="Discrete"):
        obey(gym.make("CartPole-v1"), _Once(), kind="action", error_constant=1, silent="idle")
    with pytest.raises(ValueError, match="silent"):
        obey(gym.make("Pendulum-v1"), _Once(), kind="action", error_constant=1, silent="wait")
