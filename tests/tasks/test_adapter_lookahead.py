"""The robosuite adapter's look-ahead: a step after it is the step without it, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("robosuite")

from tips_gym.tasks.laser_drawing import IiwaLaserDrawingEnv


def _same_python_state(a: dict, b: dict) -> bool:
    assert a.keys() == b.keys()
    for key in a:
        x, y = a[key], b[key]
        if isinstance(x, list):
            assert len(x) == len(y) and all(np.array_equal(p, q) for p, q in zip(x, y, strict=True))
        else:
            assert np.array_equal(np.asarray(x), np.asarray(y)), key
    return True


def test_stepping_after_look_aheads_is_the_step_without_them_bit_for_bit() -> None:
    looked, plain = IiwaLaserDrawingEnv(character="L"), IiwaLaserDrawingEnv(character="L")
    looked.reset(seed=3)
    plain.reset(seed=3)
    rng = np.random.default_rng(0)
    simulated = 0
    original = looked._simulate

    def counting(action: np.ndarray):  # type: ignore[no-untyped-def]
        nonlocal simulated
        simulated += 1
        return original(action)

    looked._simulate = counting  # type: ignore[method-assign]
    for i in range(12):
        action = rng.uniform(-1, 1, 2).astype(np.float32)
        other = rng.uniform(-1, 1, 2).astype(np.float32)
        looked.lookahead(other)  # the expert's, say
        ahead = looked.lookahead(action)  # the agent's
        third = rng.uniform(-1, 1, 2).astype(np.float32)
        executed = third if i % 4 == 3 else (other if i % 4 == 1 else action)
        got = looked.step(executed)
        want = plain.step(executed)
        assert np.array_equal(got[0], want[0]) and got[1:4] == want[1:4]
        assert got[4].keys() == want[4].keys()
        if executed is action:
            assert np.array_equal(ahead, want[0])
        assert np.array_equal(looked._physics(), plain._physics())
        assert _same_python_state(looked.task.python_state(), plain.task.python_state())
    # 2 look-aheads a step; a step of its own only for an action not looked ahead at
    assert simulated == 12 * 2 + 3
    looked.close()
    plain.close()


def test_a_changed_state_is_simulated_not_taken_from_the_look_ahead() -> None:
    env = IiwaLaserDrawingEnv(character="L")
    env.reset(seed=0)
    action = np.array([0.5, -0.5], dtype=np.float32)
    env.lookahead(action)
    env.data.qvel[:] += 0.01  # changed behind the adapter's back
    saved = env.save_state()
    want = env.step(action)[0]
    env.restore_state(saved)
    assert np.array_equal(env.step(action)[0], want)
    env.close()
