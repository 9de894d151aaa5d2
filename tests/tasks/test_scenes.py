"""The presets' scenes: each anchor lands on what it names in the rendered frame."""

from __future__ import annotations

import numpy as np
import pytest

from tips_gym import presets
from tips_gym.tasks.scene import gymnasium_scene, project

pytestmark = pytest.mark.simulator


def test_the_pole_tip_anchor_is_at_the_end_of_the_drawn_pole() -> None:
    preset = presets.get("CartPole-v1")
    env = preset.make_env("rgb_array")
    try:
        env.reset(seed=2)
        for _ in range(6):
            env.step(1)
        frame = env.render()
        anchor = preset.scene.anchor(env.unwrapped)
        x, y = (round(v) for v in anchor.pixel)
        patch = frame[y - 4 : y + 5, x - 4 : x + 5].reshape(-1, 3)
        pole = np.all(patch == (202, 152, 101), axis=1)
        assert pole.any()  # the pole's colour within 4 pixels of the anchor
        beyond = frame[y - 12 : y - 8, x - 2 : x + 3].reshape(-1, 3)
        assert not np.all(beyond == (202, 152, 101), axis=1).any()  # and it ends there
    finally:
        env.close()


def test_a_mujoco_point_projects_onto_its_pixels_in_the_frame() -> None:
    preset = presets.get("TIPS/ReacherFixedTarget-v0")
    env = preset.make_env("rgb_array")
    try:
        env.reset(seed=0)
        frame = env.render()
        scene, size = gymnasium_scene(env.unwrapped)
        x, y = (round(v) for v in project(scene, env.unwrapped.data.body("target").xpos, size))
        r, g, b = frame[y, x].astype(int)
        assert r > g + 40 and r > b + 40  # the red target sphere
        anchor = preset.scene.anchor(env.unwrapped)
        assert anchor is not None and 0 < anchor.pixel[0] < size[0]
        assert anchor.directions[0] == pytest.approx((1.0, 0.0), abs=0.05)  # x: right
    finally:
        env.close()


def test_the_lander_anchor_is_on_the_lander() -> None:
    preset = presets.get("LunarLanderContinuous-v3")
    env = preset.make_env("rgb_array")
    try:
        env.reset(seed=0)
        for _ in range(20):
            env.step(np.zeros(2, dtype=np.float32))
        frame = env.render()
        anchor = preset.scene.anchor(env.unwrapped)
        x, y = (round(v) for v in anchor.pixel)
        r, g, b = frame[y, x].astype(int)
        assert b > 150 and b > r and b > g  # the lander's violet body
        assert anchor.directions == ((0.0, -1.0), None)  # up, and a turn
    finally:
        env.close()
