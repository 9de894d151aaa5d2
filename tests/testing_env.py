"""A tiny env with injected dynamics, so wrapper tests need no simulator."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces


class FakeEnv(gym.Env):
    """Observations and actions from the given spaces; ``dynamics(s, a) -> s'``.

    The observation of step ``t`` of episode ``e`` can carry ``(e, t)`` so tests can see
    transitions that cross a reset.
    """

    metadata = {"render_modes": []}

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        dynamics: Callable[[Any, Any], Any],
        initial: Callable[[np.random.Generator], Any],
        horizon: int = 20,
    ) -> None:
        self.observation_space = observation_space
        self.action_space = action_space
        self._dynamics = dynamics
        self._initial = initial
        self.horizon = horizon
        self.state: Any = None
        self.t = 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.state = self._initial(self.np_random)
        self.t = 0
        return self.state, {}

    def step(self, action):
        self.state = self._dynamics(self.state, action)
        self.t += 1
        return self.state, -1.0, False, self.t >= self.horizon, {}


def linear_env(B: np.ndarray, horizon: int = 20, action_bound: float = 1.0) -> FakeEnv:
    """``s' = s + B a`` with a Box action in ``[-bound, bound]``."""
    obs_dim, act_dim = B.shape
    return FakeEnv(
        spaces.Box(-np.inf, np.inf, (obs_dim,), np.float32),
        spaces.Box(-action_bound, action_bound, (act_dim,), np.float32),
        lambda s, a: (s + B @ np.asarray(a, dtype=np.float64)).astype(np.float32),
        lambda rng: rng.uniform(-1, 1, obs_dim).astype(np.float32),
        horizon,
    )


class ScriptedFeedback:
    """Gives the feedback of a list (cycled), or of a function of the step count."""

    def __init__(self, script: list[Any] | Callable[[int], Any]) -> None:
        self.script = script
        self.calls = 0
        self.resets = 0
        self.actions: list[Any] = []

    def reset(self, obs, info) -> None:
        self.resets += 1

    def __call__(self, obs, action, info):
        self.actions.append(action)
        i, self.calls = self.calls, self.calls + 1
        if callable(self.script):
            return self.script(i)
        return np.asarray(self.script[i % len(self.script)])

    def close(self) -> None:
        pass
