"""The lander's look-ahead: a twin world; exact in flight, and the env is never touched."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from tips_gym import presets
from tips_gym.tasks.experts import LunarLanderExpert
from tips_gym.tasks.lunar_lander import LunarLanderLookahead

pytestmark = pytest.mark.simulator

ENV_ID = "LunarLanderContinuous-v3"


def _in_contact(env: gym.Env) -> bool:
    lander = env.unwrapped
    return any(body.contacts for body in [lander.lander, *lander.legs])


def _heuristic_episode(seed: int, looks_per_step: int) -> tuple[list[np.ndarray], float]:
    """The heuristic's episode, looking ahead with random actions before every step."""
    env, expert, rng = gym.make(ENV_ID), LunarLanderExpert(), np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    lookahead, observations, total = LunarLanderLookahead(env), [obs], 0.0
    while True:
        for _ in range(looks_per_step):
            lookahead(rng.uniform(-1, 1, 2).astype(np.float32))
        obs, reward, terminated, truncated, _ = env.step(expert(obs))
        observations.append(obs)
        total += float(reward)
        if terminated or truncated:
            return observations, total


def test_in_flight_the_lookahead_is_the_step() -> None:
    env, rng = gym.make(ENV_ID), np.random.default_rng(0)
    obs, _ = env.reset(seed=3)
    lookahead, errors = LunarLanderLookahead(env), []
    for _ in range(60):
        action = rng.uniform(-1, 1, 2).astype(np.float32)
        ahead = lookahead(action)
        flying = not _in_contact(env)
        obs, _, terminated, truncated, _ = env.step(action)
        if flying and not (obs[6] or obs[7]):
            errors.append(np.abs(ahead - obs).max())
        if terminated or truncated:
            break
    assert len(errors) >= 30
    assert max(errors) < 1e-4  # float32 rounding of the observation


def test_the_env_runs_as_if_nobody_looked_ahead() -> None:
    plain, plain_return = _heuristic_episode(seed=1, looks_per_step=0)
    looked, looked_return = _heuristic_episode(seed=1, looks_per_step=3)
    assert len(plain) < 1001  # the lander lands and falls asleep: the episode ends
    assert len(looked) == len(plain) and looked_return == plain_return
    assert all(np.array_equal(a, b) for a, b in zip(plain, looked, strict=True))


def test_a_new_episode_gets_the_new_terrain() -> None:
    env = gym.make(ENV_ID)
    env.reset(seed=0)
    lookahead = LunarLanderLookahead(env)
    lookahead(np.zeros(2, dtype=np.float32))
    env.reset(seed=5)
    action = np.array([1.0, 0.7], dtype=np.float32)
    ahead = lookahead(action)
    assert np.abs(ahead - env.step(action)[0]).max() < 1e-4


def test_the_preset_looks_ahead_with_it() -> None:
    env = gym.make(ENV_ID)
    assert isinstance(presets.get(ENV_ID).lookahead(env), LunarLanderLookahead)


def test_another_env_or_no_reset_is_refused() -> None:
    with pytest.raises(TypeError, match="LunarLander env"):
        LunarLanderLookahead(gym.make("CartPole-v1"))
    with pytest.raises(RuntimeError, match="reset"):
        LunarLanderLookahead(gym.make(ENV_ID))(np.zeros(2, dtype=np.float32))
