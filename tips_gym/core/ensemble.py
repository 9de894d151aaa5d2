"""An ensemble of forward dynamics models: mean prediction and disagreement.

Each member is an MLP of the same shape as :class:`~tips_gym.core.models.ForwardDynamicsModel`'s,
with its own initialisation; all members share the input and target normalisers (fitted
from the experience buffer E). During training each member gets its own batch drawn with
replacement from E (an online bootstrap), see
:meth:`tips_gym.core.learners.DynamicsLearner.train`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, cast

import numpy as np
import torch
from torch import nn

from tips_gym.core.models import ForwardDynamicsModel, Normaliser, mlp

__all__ = ["DynamicsModel", "EnsembleDynamicsModel", "build_dynamics_model", "member_predictions"]


class EnsembleDynamicsModel(nn.Module):
    """``K`` forward dynamics models ``f_1..f_K(s, a) -> s'``; the prediction is their mean.

    Like the single model it predicts the normalised state change; :meth:`predict`
    returns the mean over members of their predicted next observations and
    :meth:`predict_members` each member's.

    Args:
        obs_dim: Entries of a flat observation.
        action_dim: Entries of an encoded action.
        hidden: Hidden layer sizes of every member.
        members: ``K``, at least 2.

    Example:
        >>> import torch
        >>> fdm = EnsembleDynamicsModel(obs_dim=4, action_dim=2, hidden=(16,), members=3)
        >>> fdm.predict_members(torch.zeros(5, 4), torch.zeros(5, 2)).shape
        torch.Size([3, 5, 4])
        >>> fdm.predict(torch.zeros(5, 4), torch.zeros(5, 2)).shape
        torch.Size([5, 4])

    """

    def __init__(
        self, obs_dim: int, action_dim: int, hidden: Sequence[int] = (64, 64), members: int = 5
    ) -> None:
        super().__init__()
        if isinstance(members, bool) or not isinstance(members, int | np.integer) or members < 2:
            raise ValueError(f"an ensemble needs an int number of members >= 2, got {members!r}")
        self.config: dict[str, Any] = {
            "obs_dim": int(obs_dim),
            "action_dim": int(action_dim),
            "hidden": [int(h) for h in hidden],
            "members": int(members),
        }
        self.members = int(members)
        self.nets = nn.ModuleList(
            mlp(obs_dim + action_dim, obs_dim, hidden) for _ in range(self.members)
        )
        self.state_normaliser = Normaliser(obs_dim)
        self.delta_normaliser = Normaliser(obs_dim)

    def fit_normalisers(self, obs: np.ndarray, next_obs: np.ndarray) -> None:
        """Set input and target statistics from transitions (shared by all members)."""
        self.state_normaliser.fit(obs)
        self.delta_normaliser.fit(next_obs - obs)

    def forward(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """Each member's normalised predicted state change, shape ``(K, n, D)``.

        ``obs`` and ``action`` are ``(n, ·)`` (every member sees the same rows) or
        ``(K, n, ·)`` (member ``i`` sees rows ``[i]``).
        """
        x = torch.cat([self.state_normaliser(obs), action], dim=-1)
        if not torch.is_grad_enabled():
            return self._batched(x)
        if x.dim() == 2:
            return torch.stack([net(x) for net in self.nets])
        return torch.stack([net(x[i]) for i, net in enumerate(self.nets)])

    def _batched(self, x: torch.Tensor) -> torch.Tensor:
        """All members in one batched matrix product per layer (no autograd: selection).

        Equal to the members' own forward passes within float rounding.
        """
        h = x.expand(self.members, -1, -1) if x.dim() == 2 else x
        nets = [cast(nn.Sequential, net) for net in self.nets]
        layers = [
            [cast(nn.Linear, net[i]) for net in nets]
            for i in range(len(nets[0]))
            if isinstance(nets[0][i], nn.Linear)
        ]
        for j, linears in enumerate(layers):
            weight = torch.stack([layer.weight for layer in linears]).transpose(1, 2)
            bias = torch.stack([layer.bias for layer in linears]).unsqueeze(1)
            h = torch.baddbmm(bias, h, weight)
            if j < len(layers) - 1:
                h = torch.relu(h)
        return h

    def predict_members(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """Each member's predicted next observation, shape ``(K, n, D)``."""
        return obs + self.delta_normaliser.inverse(self(obs, action))

    def predict(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """The mean over members of the predicted next observation, shape ``(n, D)``."""
        return self.predict_members(obs, action).mean(dim=0)

    def loss(self, obs: torch.Tensor, action: torch.Tensor, next_obs: torch.Tensor) -> torch.Tensor:
        """Mean squared error on the normalised state change, summed over members.

        Inputs of shape ``(K, B, ·)`` give member ``i`` its own batch ``[i]`` (the
        bootstrap); inputs of shape ``(B, ·)`` score every member on the same rows.
        """
        target = self.delta_normaliser(next_obs - obs)
        out = self(obs, action)
        if target.dim() == 2:
            target = target.expand_as(out)
        return nn.functional.mse_loss(out, target) * self.members

    def mean_loss(
        self, obs: torch.Tensor, action: torch.Tensor, next_obs: torch.Tensor
    ) -> torch.Tensor:
        """Mean squared normalised error of the ensemble's mean prediction."""
        target = self.delta_normaliser(next_obs - obs)
        return nn.functional.mse_loss(self(obs, action).mean(dim=0), target)


DynamicsModel = ForwardDynamicsModel | EnsembleDynamicsModel
"""Either kind of forward dynamics model the wrapper accepts."""


def build_dynamics_model(config: dict[str, Any]) -> DynamicsModel:
    """Rebuild a model from its ``config`` (one member unless ``config["members"] > 1``)."""
    members = int(config.get("members", 1))
    args = (config["obs_dim"], config["action_dim"], config["hidden"])
    if members > 1:
        return EnsembleDynamicsModel(*args, members=members)
    return ForwardDynamicsModel(*args)


def member_predictions(fdm: DynamicsModel, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
    """Every member's predicted next observation, ``(K, n, D)`` (``K = 1`` for one model)."""
    if isinstance(fdm, EnsembleDynamicsModel):
        return fdm.predict_members(obs, action)
    return fdm.predict(obs, action)[None]


def members_of(fdm: DynamicsModel) -> int:
    """``K``: 1 for a single model."""
    return fdm.members if isinstance(fdm, EnsembleDynamicsModel) else 1
