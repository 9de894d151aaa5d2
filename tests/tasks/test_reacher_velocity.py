"""The Reacher preset variant with feedback on the fingertip velocity."""

from __future__ import annotations

import gymnasium as gym
import numpy as np

import tips_gym  # noqa: F401  (registers the ids)
from tips_gym import presets
from tips_gym.tasks.fair import fair_action_teacher, fair_state_teacher
from tips_gym.tasks.reacher import VELOCITY_ID, fingertip, fingertip_velocity

DT = 0.02  # Reacher-v5: frame_skip 2 of 0.01 s


def test_fingertip_velocity_matches_the_fingertips_motion() -> None:
    env = gym.make(VELOCITY_ID)
    obs, _ = env.reset(seed=0)
    for torque in ([0.3, -0.2], [-0.4, 0.4], [0.0, 0.1]):
        nxt, *_ = env.step(np.array(torque))
        moved = (fingertip(nxt[None]) - fingertip(obs[None]))[0] / DT
        mean = 0.5 * (fingertip_velocity(obs[None]) + fingertip_velocity(nxt[None]))[0]
        np.testing.assert_allclose(moved, mean, atol=0.02)
        obs = nxt
    env.close()


def test_the_variant_is_the_same_env_with_other_feedback_coordinates() -> None:
    base, variant = presets.get("TIPS/ReacherFixedTarget-v0"), presets.get(VELOCITY_ID)
    assert variant.space().names == ("fingertip_vx", "fingertip_vy")
    assert variant.wrapper["error_constant"] == 0.1 and variant.teacher_threshold == 0.08
    assert variant.wrapper["horizon"] == 1  # a torque changes the velocity within one step
    own = ("error_constant", "horizon")
    assert {k: v for k, v in variant.wrapper.items() if k not in own} == {
        k: v for k, v in base.wrapper.items() if k not in own
    }
    a, b = base.make_env(), variant.make_env()
    np.testing.assert_array_equal(a.reset(seed=4)[0], b.reset(seed=4)[0])
    a.close(), b.close()


def test_the_fair_teachers_want_the_velocity_that_reaches_the_target() -> None:
    env = gym.make(VELOCITY_ID)
    obs, _ = env.reset(seed=0)
    obs = obs.copy()
    obs[6:8] = 0.0  # at rest: the wanted change is the wanted velocity itself
    state = fair_state_teacher(env, VELOCITY_ID, "expert", seed=0)
    to_target = -obs[8:10]
    np.testing.assert_array_equal(state(obs, None, {}), np.sign(to_target))
    action = fair_action_teacher(env, VELOCITY_ID, "expert", seed=0)
    h = action(obs, np.zeros(2), {})
    assert h.shape == (2,) and h.any()
    env.close()


def test_the_oracle_teacher_works_on_the_variant() -> None:
    env = gym.make(VELOCITY_ID)
    obs, _ = env.reset(seed=0)
    teacher = presets.make_teacher(env, VELOCITY_ID, "expert", seed=0)
    teacher.reset(obs, {})
    answers = [teacher(obs, np.zeros(2, dtype=np.float32), {}) for _ in range(3)]
    assert all(h.shape == (2,) for h in answers) and any(h.any() for h in answers)
    env.close()
