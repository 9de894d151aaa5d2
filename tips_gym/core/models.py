"""Networks: the MLP factory, the forward dynamics model and the TIPS policy."""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
from torch import nn

__all__ = ["ForwardDynamicsModel", "Normaliser", "Policy", "mlp"]


def run_mlp(net: nn.Sequential, x: torch.Tensor) -> torch.Tensor:
    """``net(x)`` for a :func:`mlp`, its layers' functions called directly.

    The same operations as ``net(x)`` (so the same numbers) without each module's call
    machinery: for the selection's forward passes, whose networks are small enough
    for that machinery to cost as much as the arithmetic.
    """
    for layer in net:
        if isinstance(layer, nn.Linear):
            x = nn.functional.linear(x, layer.weight, layer.bias)
        else:
            x = nn.functional.relu(x)
    return x


def mlp(in_dim: int, out_dim: int, hidden: Sequence[int]) -> nn.Sequential:
    """A fully connected network with ReLU between its layers."""
    layers: list[nn.Module] = []
    sizes = [in_dim, *hidden]
    for a, b in itertools.pairwise(sizes):
        layers += [nn.Linear(a, b), nn.ReLU()]
    layers.append(nn.Linear(sizes[-1], out_dim))
    return nn.Sequential(*layers)


class Normaliser(nn.Module):
    """Standardisation ``(x - mean) / std`` with statistics kept as buffers."""

    mean: torch.Tensor
    std: torch.Tensor

    def __init__(self, dim: int) -> None:
        super().__init__()
        self.register_buffer("mean", torch.zeros(dim))
        self.register_buffer("std", torch.ones(dim))

    def fit(self, data: np.ndarray) -> None:
        """Set the statistics from rows of ``data``; constant columns keep unit scale."""
        x = torch.as_tensor(np.asarray(data, dtype=np.float32))
        std = x.std(dim=0, unbiased=False) if len(x) > 1 else torch.ones(x.shape[1])
        self.mean.copy_(x.mean(dim=0))
        self.std.copy_(torch.where(std > 1e-6, std, torch.ones_like(std)))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Standardise."""
        return (x - self.mean) / self.std

    def inverse(self, z: torch.Tensor) -> torch.Tensor:
        """Undo the standardisation."""
        return z * self.std + self.mean


class ForwardDynamicsModel(nn.Module):
    """``f(s, a) -> s'``, learnt as the normalised state change.

    The network sees the standardised state and the encoded action and predicts the
    standardised change ``s' - s``; statistics come from the experience buffer.

    Example:
        >>> import torch
        >>> fdm = ForwardDynamicsModel(obs_dim=4, action_dim=2, hidden=(16, 16))
        >>> fdm.predict(torch.zeros(5, 4), torch.zeros(5, 2)).shape
        torch.Size([5, 4])

    """

    def __init__(self, obs_dim: int, action_dim: int, hidden: Sequence[int] = (64, 64)) -> None:
        super().__init__()
        self.config: dict[str, Any] = {
            "obs_dim": int(obs_dim),
            "action_dim": int(action_dim),
            "hidden": [int(h) for h in hidden],
        }
        self.net = mlp(obs_dim + action_dim, obs_dim, hidden)
        self.state_normaliser = Normaliser(obs_dim)
        self.delta_normaliser = Normaliser(obs_dim)

    def fit_normalisers(self, obs: np.ndarray, next_obs: np.ndarray) -> None:
        """Set input and target statistics from transitions."""
        self.state_normaliser.fit(obs)
        self.delta_normaliser.fit(next_obs - obs)

    def forward(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """The normalised predicted state change."""
        return self.net(torch.cat([self.state_normaliser(obs), action], dim=-1))

    def predict(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """The predicted next observation (flat), for raw ``obs`` and encoded ``action``.

        Without autograd (selection) the layers are run by :func:`run_mlp`: the same
        numbers, with less overhead per call.
        """
        if torch.is_grad_enabled():
            return obs + self.delta_normaliser.inverse(self(obs, action))
        states, deltas = self.state_normaliser, self.delta_normaliser
        x = torch.cat([(obs - states.mean) / states.std, action], dim=-1)
        return obs + (run_mlp(self.net, x) * deltas.std + deltas.mean)

    def loss(self, obs: torch.Tensor, action: torch.Tensor, next_obs: torch.Tensor) -> torch.Tensor:
        """Mean squared error on the normalised state change."""
        target = self.delta_normaliser(next_obs - obs)
        return nn.functional.mse_loss(self(obs, action), target)


class Policy(nn.Module):
    """The TIPS policy ``pi(s)`` on standardised observations.

    A ``Discrete`` policy outputs logits and is trained with cross-entropy; a ``Box``
    policy outputs actions scaled to ``[-1, 1]`` (tanh) and is trained with squared error.
    """

    def __init__(
        self, obs_dim: int, action_dim: int, hidden: Sequence[int] = (32, 32), *, discrete: bool
    ) -> None:
        super().__init__()
        self.config: dict[str, Any] = {
            "obs_dim": int(obs_dim),
            "action_dim": int(action_dim),
            "hidden": [int(h) for h in hidden],
            "discrete": bool(discrete),
        }
        self.discrete = discrete
        self.net = mlp(obs_dim, action_dim, hidden)
        self.normaliser = Normaliser(obs_dim)

    def scale_output(self, factor: float) -> None:
        """Multiply the output layer's weights and bias by ``factor`` (0.01: output near 0)."""
        last = [m for m in self.net.modules() if isinstance(m, nn.Linear)][-1]
        with torch.no_grad():
            last.weight.mul_(factor)
            last.bias.mul_(factor)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """Logits (Discrete) or scaled actions in ``[-1, 1]`` (Box)."""
        out = self.net(self.normaliser(obs))
        return out if self.discrete else torch.tanh(out)

    def loss(self, obs: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        """Cross-entropy against action indices, or squared error against scaled actions."""
        out = self(obs)
        if self.discrete:
            return nn.functional.cross_entropy(out, target.long().reshape(-1))
        return nn.functional.mse_loss(out, target)
