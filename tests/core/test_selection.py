"""Selectors (uniform, CEM, gradient), the horizon, and the selection benchmark."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from gymnasium import spaces

from tips_gym.cli import main
from tips_gym.core.actions import make_codec
from tips_gym.core.models import ForwardDynamicsModel
from tips_gym.core.selection import (
    CEMSelector,
    GradientSelector,
    UniformSelector,
    make_selector,
    rollout,
    torch_coordinates,
)
from tips_gym.core.spaces import FeedbackSpace
from tips_gym.study import selection_bench

OBS_SPACE = spaces.Box(-np.inf, np.inf, (3,), np.float32)


def linear_fdm(B: np.ndarray, A: np.ndarray | None = None) -> ForwardDynamicsModel:
    """``s' = s + A s + B a`` exactly (identity normalisers)."""
    obs_dim, act_dim = B.shape
    fdm = ForwardDynamicsModel(obs_dim, act_dim, hidden=())
    A = np.zeros((obs_dim, obs_dim)) if A is None else A
    with torch.no_grad():
        fdm.net[0].weight.copy_(torch.as_tensor(np.concatenate([A, B], 1), dtype=torch.float32))
        fdm.net[0].bias.zero_()
    return fdm


def columns(*idx: int):
    cols = np.asarray(idx)
    return lambda flat: flat[:, cols].astype(np.float64)


def box(dim: int, bound: float = 1.0):
    return make_codec(spaces.Box(-bound, bound, (dim,), np.float32))


def differentiable(idx):
    return torch_coordinates(OBS_SPACE, FeedbackSpace.from_indices(list(idx)))


B7 = np.random.default_rng(3).normal(size=(3, 7)) * 0.3


def achieved(fdm, obs, action, idx=(0, 1, 2)):
    with torch.no_grad():
        out = fdm.predict(obs, torch.as_tensor(action[None]))[0].numpy()
    return out[list(idx)]


@pytest.mark.parametrize("name", ["cem", "gradient"])
def test_cem_and_gradient_beat_uniform_at_equal_budget_on_a_known_model(name):
    fdm = linear_fdm(B7)
    codec = box(7)
    obs = torch.zeros(1, 3)
    rng = np.random.default_rng(0)
    errors = {"uniform": [], name: []}
    for _ in range(5):
        target = B7 @ rng.uniform(-0.8, 0.8, 7)  # realisable: the optimum is 0
        for label in errors:
            select = make_selector(
                label,
                codec,
                columns(0, 1, 2),
                torch.Generator().manual_seed(1),
                n_samples=1000,
                differentiable=differentiable((0, 1, 2)),
            )
            chosen = select(fdm, obs, target)
            errors[label].append(np.linalg.norm(achieved(fdm, obs, chosen.action) - target))
            assert chosen.error == pytest.approx(errors[label][-1], abs=1e-5)
            assert chosen.disagreement == 0.0
    assert np.mean(errors[name]) < 0.5 * np.mean(errors["uniform"])


def test_gradient_projects_onto_the_bounds():
    B = np.array([[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]])
    codec = box(2, bound=0.5)
    select = GradientSelector(
        codec, columns(0, 1), differentiable((0, 1)), torch.Generator().manual_seed(0)
    )
    # the FDM sees encoded actions (scaled to [-1, 1]): x = 3 is out of reach
    chosen = select(linear_fdm(B), torch.zeros(1, 3), np.array([3.0, -0.2]))
    assert np.all(np.abs(chosen.action) <= 0.5 + 1e-6)
    assert chosen.action[0] == pytest.approx(0.5, abs=1e-4)
    assert chosen.action[1] == pytest.approx(-0.1, abs=0.01)


def test_cem_stays_in_the_bounds_and_finds_an_interior_optimum():
    B = np.array([[2.0, 0.0], [0.0, 2.0], [0.0, 0.0]])
    codec = box(2, bound=0.5)
    select = CEMSelector(codec, columns(0, 1), torch.Generator().manual_seed(0))
    chosen = select(linear_fdm(B), torch.zeros(1, 3), np.array([0.3, -0.5]))
    np.testing.assert_allclose(chosen.action, [0.075, -0.125], atol=0.005)
    assert np.all(np.abs(chosen.action) <= 0.5)


def test_rollout_holds_the_candidate_for_h_steps():
    A = np.array([[0.0, 0.1, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])  # x integrates v
    B = np.array([[0.0], [1.0], [0.0]])  # the action moves v only
    fdm = linear_fdm(B, A)
    obs = torch.tensor([[0.0, 0.5, 0.0]])
    actions = torch.tensor([[-1.0], [1.0]])
    with torch.no_grad():
        one = rollout(fdm, obs, actions, 1)[0]
        three = rollout(fdm, obs, actions, 3)[0]
        manual = obs.expand(2, -1)
        for _ in range(3):
            manual = fdm.predict(manual, actions)
    torch.testing.assert_close(three, manual)
    assert one[0, 0] == one[1, 0]  # one step ahead x does not depend on the action
    assert three[1, 0] > three[0, 0]


def test_horizon_makes_a_lagging_coordinate_selectable():
    A = np.array([[0.0, 0.1, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    fdm = linear_fdm(np.array([[0.0], [1.0], [0.0]]), A)
    codec = box(1)
    obs = torch.zeros(1, 3)
    for horizon, moves in ((1, False), (2, True)):
        select = UniformSelector(
            codec, 50, columns(0), torch.Generator().manual_seed(0), horizon=horizon
        )
        chosen = select(fdm, obs, np.array([1.0]))
        assert (chosen.spread[0] > 0) == moves
        if moves:
            assert chosen.action[0] > 0.9  # push x up as hard as allowed


def test_discrete_actions_are_enumerated_by_every_selector():
    codec = make_codec(spaces.Discrete(3))
    for name in ("uniform", "cem", "gradient"):
        select = make_selector(name, codec, columns(0), torch.Generator())
        assert isinstance(select, UniformSelector)


def test_torch_coordinates_only_for_differentiable_maps():
    assert differentiable((1,)) is not None
    numpy_only = FeedbackSpace(["c"], lambda obs: np.cos(np.asarray(obs)[:, :1]))
    assert torch_coordinates(OBS_SPACE, numpy_only) is None
    torch_map = FeedbackSpace(["c"], lambda obs: torch.cos(obs[:, :1]))
    mapped = torch_coordinates(OBS_SPACE, torch_map)
    assert mapped is not None
    x = torch.zeros(2, 3, requires_grad=True)
    assert mapped(x).requires_grad
    with pytest.raises(ValueError, match="differentiable feedback coordinates"):
        make_selector("gradient", box(2), columns(0), torch.Generator(), differentiable=None)
    with pytest.raises(ValueError, match="selector must be one of"):
        make_selector("newton", box(2), columns(0), torch.Generator())


def test_selection_benchmark_rows_table_json_and_plot(tmp_path):
    out = tmp_path / "bench.json"
    result = selection_bench.run_benchmark(dims=(2, 7), problems=3, out=out)
    rows = result["rows"]
    assert {r["selector"] for r in rows} == set(selection_bench.SELECTORS)
    assert {r["action_dim"] for r in rows} == {2, 7}
    for row in rows:
        assert row["error_mean"] >= 0 and row["ms_median"] > 0
        assert 0 <= row["relative_error_mean"] < 1  # better than a random action
    assert json.loads(out.read_text())["rows"] == rows
    table = selection_bench.format_table(result)
    assert table.count("\n") == len(rows) + 1
    png = selection_bench.plot(out, tmp_path / "plot.png")
    assert png.stat().st_size > 1000


def test_known_model_is_fixed_and_realisable():
    a, b = selection_bench.known_model(4), selection_bench.known_model(4)
    x, u = torch.randn(5, 10), torch.rand(5, 4)
    torch.testing.assert_close(a.predict(x, u), b.predict(x, u))
    assert not any(p.requires_grad for p in a.parameters())


def test_cli_bench_selection(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(selection_bench, "DIMENSIONS", (2,))
    monkeypatch.setattr(selection_bench.run_benchmark, "__defaults__", ((2,), 50, 0, None))
    out = tmp_path / "sel.json"
    assert main(["bench", "--selection", "--problems", "2", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "| 2 | cem |" in printed and out.exists()
    assert main(["bench", "--selection", "--problems", "0"]) == 2


@pytest.mark.parametrize("name", ["uniform", "cem", "gradient"])
def test_proximity_picks_the_realising_action_nearest_the_reference(name):
    # Coordinate 0 is (a0 + a1) / 2: every action on the line a0 + a1 = 0.5 realises it.
    B = np.zeros((3, 2))
    B[0] = [0.5, 0.5]
    fdm, obs, desired = linear_fdm(B), torch.zeros(1, 3), np.array([0.25])
    # Points off the line whose nearest point on it lies inside the box.
    references = [torch.tensor(r) for r in ([0.9, -0.4], [-0.5, 0.6], [0.2, 0.5], [0.7, 0.1])]
    distance = {}
    for weight in (0.0, 0.05):
        select = make_selector(
            name,
            box(2),
            columns(0),
            torch.Generator().manual_seed(0),
            n_samples=2000,
            proximity_weight=weight,
            differentiable=differentiable((0,)),
        )
        gaps = []
        for reference in references:
            selection = select(fdm, obs, desired, reference)
            assert selection.error < 0.02
            nearest = reference.numpy() + (0.5 - reference.numpy().sum()) / 2
            gaps.append(np.linalg.norm(selection.action - nearest))
        distance[weight] = float(np.mean(gaps))
    assert distance[0.05] < 0.15
    assert distance[0.05] < 0.5 * distance[0.0]


def test_wrapper_rejects_a_negative_proximity_weight():
    import gymnasium as gym

    from tips_gym import TIPSWrapper
    from tips_gym.core.protocol import NoFeedback

    with pytest.raises(ValueError, match="proximity_weight must be a finite number >= 0"):
        TIPSWrapper(
            gym.make("Pendulum-v1"),
            NoFeedback(1),
            FeedbackSpace.from_indices([0]),
            proximity_weight=-1.0,
            error_constant=0.1,
        )
