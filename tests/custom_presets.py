"""A task of one's own for the tests: Pendulum-v1 with a preset and no expert.

``--preset custom_presets:pendulum`` (with ``tests/`` on the path) registers it.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tips_gym import FeedbackSpace, runs
from tips_gym.presets import Preset
from tips_gym.tasks import registry

ENV_ID = "Pendulum-v1"
ENTRY = "custom_presets:pendulum"


def pendulum() -> Preset:
    """Feedback on the angular velocity (the torque moves it within one step)."""
    return Preset(
        env_id=ENV_ID,
        space=lambda: FeedbackSpace.from_indices([2], names=["angular_velocity"]),
        wrapper={
            "error_constant": 0.05,
            "n_action_samples": 20,
            "n_exploration_steps": 200,
            "fdm_initial_updates": 20,
            "fdm_updates_per_episode": 10,
            "fdm_hidden": (32, 32),
            "policy_hidden": (16, 16),
        },
        return_range=(-1600.0, 0.0),
    )


class Damping:
    """A teacher of one's own: asks the pendulum to slow down (``h = -sign(velocity)``)."""

    def reset(self, obs: Any, info: Any) -> None:
        pass

    def __call__(self, obs: Any, action: Any, info: Any) -> np.ndarray:
        return -np.sign(np.asarray(obs)[2:3]).astype(np.int8)

    def close(self) -> None:
        pass


@pytest.fixture(scope="module")
def pendulum_run(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """A one-episode Pendulum-v1 run (Box actions in [-2, 2]) taught with ``Damping``.

    The preset registry is restored afterwards, so no other test sees Pendulum-v1.
    """
    saved = dict(registry._PRESETS), dict(registry._ORIGINS), set(registry._LOADED)
    out = tmp_path_factory.mktemp("pendulum") / "run"
    try:
        yield runs.teach(
            ENV_ID, episodes=1, seed=0, out=out, quiet=True, feedback=Damping(), preset=ENTRY
        )
    finally:
        registry._PRESETS, registry._ORIGINS, registry._LOADED = saved


def forget_presets_of_elsewhere() -> None:
    """Leave only tips_gym's own presets registered (as a fresh process has)."""
    for env_id, where in list(registry._ORIGINS.items()):
        if not where.startswith("tips_gym."):
            registry._PRESETS.pop(env_id, None)
            registry._ORIGINS.pop(env_id)
    registry._LOADED.clear()


def raising() -> Preset:
    """A preset entry point whose own code fails."""
    raise RuntimeError("the preset's settings file is missing")
