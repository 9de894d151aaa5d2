from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tips_gym.core.buffers import DemonstrationBuffer, ExperienceBuffer


def test_buffer_wraps_and_keeps_the_newest_in_order():
    buffer = ExperienceBuffer(3, obs_dim=2, action_dim=1)
    for i in range(5):
        buffer.add(np.full(2, i), np.full(1, -i), np.full(2, i + 1))
    assert len(buffer) == 3 and buffer.full and buffer.pos == 2
    data = buffer.all()
    np.testing.assert_array_equal(data.observations[:, 0], [2, 3, 4])
    np.testing.assert_array_equal(data.actions[:, 0], [-2, -3, -4])
    np.testing.assert_array_equal(data.next_observations[:, 0], [3, 4, 5])


def test_add_copies_its_inputs():
    buffer = DemonstrationBuffer(4, obs_dim=2, action_dim=1)
    obs = np.zeros(2)
    buffer.add(obs, np.ones(1))
    obs[:] = 7
    np.testing.assert_array_equal(buffer.all().observations, [[0, 0]])


def test_sample_draws_only_stored_rows():
    buffer = DemonstrationBuffer(100, obs_dim=1, action_dim=1)
    for i in range(5):
        buffer.add(np.full(1, i), np.full(1, i))
    batch = buffer.sample(200, np.random.default_rng(0))
    assert batch.observations.shape == (200, 1)
    assert set(batch.observations[:, 0].tolist()) == {0.0, 1.0, 2.0, 3.0, 4.0}
    np.testing.assert_array_equal(batch.observations, batch.actions)


def test_empty_buffer_cannot_be_sampled():
    with pytest.raises(ValueError, match="empty"):
        ExperienceBuffer(3, 1, 1).sample(2, np.random.default_rng(0))


@pytest.mark.parametrize("capacity", [0, -1, 2.5])
def test_capacity_must_be_positive(capacity):
    with pytest.raises(ValueError, match="capacity"):
        ExperienceBuffer(capacity, 1, 1)


def test_state_dict_round_trip_and_shrinking_capacity():
    buffer = ExperienceBuffer(4, obs_dim=1, action_dim=1)
    for i in range(6):
        buffer.add(np.full(1, i), np.zeros(1), np.full(1, i))
    state = buffer.state_dict()
    same = ExperienceBuffer(4, 1, 1)
    same.load_state_dict(state)
    np.testing.assert_array_equal(same.all().observations, buffer.all().observations)
    smaller = ExperienceBuffer(2, 1, 1)
    smaller.load_state_dict(state)
    np.testing.assert_array_equal(smaller.all().observations[:, 0], [4, 5])
    smaller.add(np.full(1, 9), np.zeros(1), np.zeros(1))
    np.testing.assert_array_equal(smaller.all().observations[:, 0], [5, 9])
    with pytest.raises(ValueError, match="shape"):
        ExperienceBuffer(4, 3, 1).load_state_dict(state)


@settings(max_examples=60, deadline=None)
@given(capacity=st.integers(1, 8), values=st.lists(st.integers(-100, 100), max_size=30))
def test_buffer_holds_the_last_capacity_items(capacity, values):
    buffer = DemonstrationBuffer(capacity, obs_dim=1, action_dim=1)
    for v in values:
        buffer.add(np.full(1, v), np.full(1, v))
    expected = values[-capacity:] if values else []
    assert buffer.all().observations[:, 0].tolist() == expected
    assert len(buffer) == len(expected)
