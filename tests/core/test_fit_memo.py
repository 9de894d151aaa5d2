"""Shared FDM fits: a recalled fit leaves what the computation leaves; any input changes its key."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch
from gymnasium import spaces

from tips_gym.core import fit_memo
from tips_gym.core.actions import make_codec
from tips_gym.core.buffers import ExperienceBuffer
from tips_gym.core.ensemble import EnsembleDynamicsModel
from tips_gym.core.learners import DynamicsLearner
from tips_gym.core.models import ForwardDynamicsModel


def learner(members: int = 1, learning_rate: float = 1e-3, batch_size: int = 16) -> DynamicsLearner:
    torch.manual_seed(0)
    fdm = (
        EnsembleDynamicsModel(3, 2, hidden=(8,), members=members)
        if members > 1
        else ForwardDynamicsModel(3, 2, hidden=(8,))
    )
    codec = make_codec(spaces.Box(-1.0, 1.0, (2,)))
    return DynamicsLearner(fdm, codec, learning_rate, batch_size)


def buffer(n: int = 50, capacity: int = 40) -> ExperienceBuffer:
    """``n`` transitions in a ring of ``capacity``: full and wrapped when ``n > capacity``."""
    data = np.random.default_rng(1)
    buf = ExperienceBuffer(capacity, obs_dim=3, action_dim=2)
    for _ in range(n):
        obs = data.normal(size=3)
        buf.add(obs, data.uniform(-1, 1, size=2), obs + data.normal(scale=0.1, size=3))
    return buf


def state(lr: DynamicsLearner, rng: np.random.Generator) -> dict[str, Any]:
    """Everything a fit leaves: parameters, buffers, gradients, optimiser and generator."""
    return {
        "fdm": {k: v.clone() for k, v in lr.fdm.state_dict().items()},
        "grads": [None if p.grad is None else p.grad.clone() for p in lr.fdm.parameters()],
        "optimizer": copy.deepcopy(lr.optimizer.state_dict()),
        "rng": copy.deepcopy(rng.bit_generator.state),
    }


def assert_same(a: Any, b: Any) -> None:
    """Equal bit for bit, through dicts, lists and tensors."""
    if isinstance(a, torch.Tensor):
        assert isinstance(b, torch.Tensor) and a.dtype == b.dtype and torch.equal(a, b)
    elif isinstance(a, dict):
        assert a.keys() == b.keys()
        for key in a:
            assert_same(a[key], b[key])
    elif isinstance(a, list | tuple):
        assert len(a) == len(b)
        for x, y in zip(a, b, strict=True):
            assert_same(x, y)
    else:
        assert a == b


@pytest.mark.parametrize("members", [1, 3])
def test_a_recalled_fit_leaves_what_the_computed_one_left(tmp_path: Path, members: int) -> None:
    buf = buffer()
    computed, rng = learner(members), np.random.default_rng(7)
    computed.train(buf, 5, rng)  # an earlier fit: the optimiser has state to carry over
    before = copy.deepcopy(rng.bit_generator.state)
    loss = computed.train(buf, 30, rng)
    reference = state(computed, rng)

    memo = fit_memo.FitMemo(tmp_path / "fits")
    for expected_hits in (0, 1):  # the first stores the fit, the second loads it
        fresh, rng = learner(members), np.random.default_rng(7)
        fresh.train(buf, 5, rng)
        assert rng.bit_generator.state == before
        with fit_memo.active_memo(memo):
            assert fresh.train(buf, 30, rng) == loss
        assert memo.hits == expected_hits and memo.misses == 1
        assert_same(state(fresh, rng), reference)
    assert fit_memo.current_memo() is None


def test_training_goes_on_the_same_after_a_recalled_fit(tmp_path: Path) -> None:
    buf, memo = buffer(), fit_memo.FitMemo(tmp_path / "fits")
    runs = []
    for _ in range(3):  # computed without a memo, then stored, then loaded
        lr, rng = learner(3), np.random.default_rng(3)
        with fit_memo.active_memo(memo if runs else None):
            lr.train(buf, 20, rng)
        lr.train(buf, 10, rng)  # the next fit sees Adam's moments and the generator
        runs.append(state(lr, rng))
    assert memo.hits == 1
    assert_same(runs[1], runs[0])
    assert_same(runs[2], runs[0])


def test_every_input_of_a_fit_is_in_its_key(tmp_path: Path) -> None:
    memo = fit_memo.FitMemo(tmp_path)
    base = memo.key(learner(), buffer(), 10, np.random.default_rng(0))
    assert memo.key(learner(), buffer(), 10, np.random.default_rng(0)) == base

    changed_weight = learner()
    with torch.no_grad():
        next(changed_weight.fdm.parameters())[0, 0] += 1e-6
    trained = learner()
    trained.train(buffer(), 1, np.random.default_rng(5))  # Adam's state, same weights after
    trained.fdm.load_state_dict(learner().fdm.state_dict())
    changed_row = buffer()
    changed_row._data["actions"][3, 1] += 1e-6
    reordered = ExperienceBuffer(40, obs_dim=3, action_dim=2)
    reordered.load_state_dict(buffer().state_dict())  # the same rows, oldest first in storage
    assert all(np.array_equal(a, b) for a, b in zip(reordered.all(), buffer().all(), strict=True))
    normalised = learner()
    normalised.fdm.fit_normalisers(buffer().all().observations, buffer().all().next_observations)
    variants = {
        "weight": (changed_weight, buffer(), 10, np.random.default_rng(0)),
        "optimizer state": (trained, buffer(), 10, np.random.default_rng(0)),
        "learning rate": (learner(learning_rate=2e-3), buffer(), 10, np.random.default_rng(0)),
        "batch size": (learner(batch_size=8), buffer(), 10, np.random.default_rng(0)),
        "members": (learner(members=2), buffer(), 10, np.random.default_rng(0)),
        "normalisers": (normalised, buffer(), 10, np.random.default_rng(0)),
        "a stored row": (learner(), changed_row, 10, np.random.default_rng(0)),
        "the ring's order": (learner(), reordered, 10, np.random.default_rng(0)),
        "rows stored": (learner(), buffer(n=30), 10, np.random.default_rng(0)),
        "updates": (learner(), buffer(), 11, np.random.default_rng(0)),
        "generator": (learner(), buffer(), 10, np.random.default_rng(1)),
    }
    keys = {name: memo.key(*args) for name, args in variants.items()}
    assert all(key != base for key in keys.values()), [n for n, k in keys.items() if k == base]
    assert len(set(keys.values())) == len(keys)
    threads = torch.get_num_threads()
    try:
        torch.set_num_threads(threads + 1)
        assert memo.key(learner(), buffer(), 10, np.random.default_rng(0)) != base
    finally:
        torch.set_num_threads(threads)


def test_a_damaged_stored_fit_is_computed_again(tmp_path: Path) -> None:
    buf, memo = buffer(), fit_memo.FitMemo(tmp_path)
    lr, rng = learner(), np.random.default_rng(0)
    key = memo.key(lr, buf, 10, rng)
    (tmp_path / f"{key}.pt").write_bytes(b"not a fit")
    untouched = state(lr, rng)
    assert memo.recall(key, lr, rng) is None
    assert_same(state(lr, rng), untouched)
    with fit_memo.active_memo(memo):
        lr.train(buf, 10, rng)
    assert (memo.hits, memo.misses) == (0, 1)
    assert not list(tmp_path.glob("*.tmp"))  # the store's temporary file was renamed


def test_a_fit_that_cannot_be_stored_is_kept_with_a_warning(tmp_path: Path) -> None:
    buf, folder = buffer(), tmp_path / "fits"
    memo = fit_memo.FitMemo(folder)
    folder.rmdir()
    folder.write_text("a file where the folder was")
    lr, rng = learner(), np.random.default_rng(0)
    expected, expected_rng = learner(), np.random.default_rng(0)
    loss = expected.train(buf, 10, expected_rng)
    with fit_memo.active_memo(memo), pytest.warns(RuntimeWarning, match="could not be stored"):
        assert lr.train(buf, 10, rng) == loss
    assert_same(state(lr, rng), state(expected, expected_rng))
