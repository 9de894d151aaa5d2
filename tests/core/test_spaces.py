from __future__ import annotations

import numpy as np
import pytest
from gymnasium import spaces

from tips_gym import FeedbackSpace
from tips_gym.core.spaces import batch_unflatten


def test_from_indices_selects_columns():
    space = FeedbackSpace.from_indices([3, 0], names=["b", "a"])
    out = space(np.arange(8, dtype=np.float32).reshape(2, 4))
    np.testing.assert_array_equal(out, [[3, 0], [7, 4]])
    assert space.k == 2 and space.names == ("b", "a") and space.indices == (3, 0)
    assert FeedbackSpace.from_indices(2).names == ("s2",)


def test_custom_map_and_validation():
    obs_space = spaces.Box(-1, 1, (4,), np.float32)
    space = FeedbackSpace(["norm"], lambda obs: np.linalg.norm(obs, axis=1, keepdims=True))
    space.validate(obs_space, obs_space.sample())
    bad = FeedbackSpace(["norm"], lambda obs: np.linalg.norm(obs, axis=1))
    with pytest.raises(ValueError, match=r"shape \(1,\).*expected \(1, 1\)"):
        bad.validate(obs_space, obs_space.sample())
    broken = FeedbackSpace(["x"], lambda obs: obs["missing"])
    with pytest.raises(ValueError, match="failed on a batch"):
        broken.validate(obs_space, obs_space.sample())
    nan = FeedbackSpace(["x"], lambda obs: np.full((len(obs), 1), np.nan))
    with pytest.raises(ValueError, match="non-finite"):
        nan.validate(obs_space, obs_space.sample())


@pytest.mark.parametrize(
    ("names", "error"),
    [("xy", TypeError), ([], ValueError), (["x", "x"], ValueError), (["x", 3], TypeError)],
)
def test_bad_names(names, error):
    with pytest.raises(error):
        FeedbackSpace(names, lambda obs: obs)


def test_bad_indices():
    with pytest.raises(ValueError, match="one name per index"):
        FeedbackSpace.from_indices([0, 1], names=["x"])
    with pytest.raises(ValueError, match="unique"):
        FeedbackSpace.from_indices([1, 1])
    with pytest.raises(ValueError, match="outside the flattened"):
        FeedbackSpace.from_indices([4]).validate(spaces.Box(-1, 1, (4,)), np.zeros(4))
    with pytest.raises(TypeError, match="callable"):
        FeedbackSpace(["x"], "obs[0]")


def test_batch_unflatten_undoes_flatten_for_dicts():
    space = spaces.Dict(
        {"a": spaces.Box(-1, 1, (2, 2)), "b": spaces.Dict({"c": spaces.Box(-1, 1, (3,))})}
    )
    samples = [space.sample() for _ in range(4)]
    flat = np.stack([spaces.flatten(space, s) for s in samples])
    batch = batch_unflatten(space, flat)
    for i, sample in enumerate(samples):
        np.testing.assert_allclose(batch["a"][i], sample["a"])
        np.testing.assert_allclose(batch["b"]["c"][i], sample["b"]["c"])
