from __future__ import annotations

import numpy as np
import pytest
import torch
from gymnasium import spaces

from tips_gym.core.actions import make_codec
from tips_gym.core.models import ForwardDynamicsModel, Normaliser, Policy, mlp, run_mlp
from tips_gym.core.selection import member_mean


def test_mlp_shapes():
    net = mlp(3, 2, (8, 8))
    assert net(torch.zeros(5, 3)).shape == (5, 2)
    assert len([m for m in net if isinstance(m, torch.nn.Linear)]) == 3
    assert isinstance(mlp(3, 2, ())[0], torch.nn.Linear)


@pytest.mark.parametrize("hidden", [(), (8,), (64, 64)])
def test_the_selections_forward_pass_is_the_modules_bit_for_bit(hidden):
    rng = np.random.default_rng(1)
    fdm = ForwardDynamicsModel(4, 2, hidden=hidden)
    obs = rng.normal(size=(300, 4)).astype(np.float32)
    fdm.fit_normalisers(obs, obs + rng.normal(size=(300, 4)).astype(np.float32))
    state, action = torch.as_tensor(obs[:1]).expand(1000, -1), torch.rand(1000, 2) * 2 - 1
    with_grad = fdm.predict(state, action)  # the modules' own forward
    with torch.inference_mode():
        fast = fdm.predict(state, action)  # run_mlp
        assert torch.equal(run_mlp(fdm.net, torch.zeros(3, 6)), fdm.net(torch.zeros(3, 6)))
    assert torch.equal(fast, with_grad.detach())


def test_the_mean_of_one_member_is_its_own_prediction():
    g = np.random.default_rng(2).normal(size=(1, 5, 3))
    assert np.array_equal(member_mean(g), g.mean(axis=0))
    many = np.random.default_rng(3).normal(size=(4, 5, 3))
    assert np.array_equal(member_mean(many), many.mean(axis=0))


def test_normaliser_standardises_and_keeps_constant_columns():
    data = np.stack([np.arange(10.0), np.full(10, 3.0)], axis=1)
    norm = Normaliser(2)
    norm.fit(data)
    z = norm(torch.as_tensor(data, dtype=torch.float32))
    np.testing.assert_allclose(z[:, 0].mean().item(), 0, atol=1e-6)
    np.testing.assert_allclose(z[:, 0].std(unbiased=False).item(), 1, atol=1e-5)
    np.testing.assert_allclose(z[:, 1].numpy(), 0, atol=1e-6)
    np.testing.assert_allclose(norm.inverse(z).numpy(), data, atol=1e-5)


def test_fdm_predicts_state_plus_denormalised_change():
    fdm = ForwardDynamicsModel(2, 1, hidden=())
    obs = np.random.default_rng(0).normal(size=(50, 2)).astype(np.float32)
    fdm.fit_normalisers(obs, obs + np.array([1.0, -2.0], np.float32))
    with torch.no_grad():
        fdm.net[0].weight.zero_()
        fdm.net[0].bias.zero_()  # predicts the mean normalised change
    predicted = fdm.predict(torch.as_tensor(obs), torch.zeros(50, 1)).detach().numpy()
    np.testing.assert_allclose(predicted - obs, np.tile([1.0, -2.0], (50, 1)), atol=1e-5)


def test_policy_heads():
    discrete = Policy(3, 4, (8,), discrete=True)
    assert discrete(torch.zeros(2, 3)).shape == (2, 4)
    loss = discrete.loss(torch.zeros(2, 3), torch.tensor([1.0, 3.0]))
    assert loss.item() == pytest.approx(np.log(4), rel=0.5)
    box = Policy(3, 2, (8,), discrete=False)
    assert box(torch.full((2, 3), 100.0)).abs().max() <= 1.0


def test_codec_box_round_trip_and_bounds():
    codec = make_codec(spaces.Box(-2, 2, (2,), np.float32), 0.5)
    raw = torch.tensor([[0.5, -0.5], [0.0, 0.25]])
    np.testing.assert_allclose(codec.encode(raw).numpy(), [[1, -1], [0, 0.5]])
    np.testing.assert_allclose(codec.decode(codec.encode(raw)).numpy(), raw.numpy())
    encoded = codec.candidates(1000, torch.Generator().manual_seed(0))
    candidates = torch.stack([torch.as_tensor(codec.from_encoded(row)) for row in encoded])
    assert candidates.shape == (1000, 2) and candidates.abs().max() <= 0.5
    assert candidates.min(dim=0).values.max() < -0.45  # they fill the box
    np.testing.assert_allclose(codec.encode(candidates).numpy(), encoded.numpy(), atol=1e-6)


def test_codec_clips_bounds_to_the_action_space():
    codec = make_codec(spaces.Box(-1, 1, (2,), np.float32), (np.array([-5, 0]), np.array([5, 0.5])))
    np.testing.assert_allclose(codec.low, [-1, 0])
    np.testing.assert_allclose(codec.high, [1, 0.5])


def test_codec_discrete_with_start():
    codec = make_codec(spaces.Discrete(3, start=-1))
    encoded = codec.candidates(10, torch.Generator())
    assert [codec.from_encoded(row)[0] for row in encoded] == [-1, 0, 1]
    np.testing.assert_array_equal(codec.encode(torch.tensor([[1.0]])).numpy(), [[0, 0, 1]])
    assert codec.to_env(np.array([1.0])) == 1
    with pytest.raises(ValueError, match="Box actions only"):
        make_codec(spaces.Discrete(3), 0.4)


def test_codec_refuses_other_spaces():
    with pytest.raises(TypeError, match="not supported"):
        make_codec(spaces.MultiDiscrete([2, 2]))


def test_the_learners_adam_gives_torchs_default_numbers():
    from tips_gym.core.learners import adam

    def train(make):
        torch.manual_seed(0)
        net = mlp(6, 4, (16, 16))
        optimizer = make(net.parameters())
        g = torch.Generator().manual_seed(1)
        for _ in range(50):
            x, y = torch.randn(8, 6, generator=g), torch.randn(8, 4, generator=g)
            optimizer.zero_grad()
            torch.nn.functional.mse_loss(net(x), y).backward()
            optimizer.step()
        return list(net.parameters())

    ours = train(lambda p: adam(p, 5e-3))
    default = train(lambda p: torch.optim.Adam(p, lr=5e-3))
    assert all(torch.equal(a, b) for a, b in zip(ours, default, strict=True))
