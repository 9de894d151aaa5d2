"""A taught policy on its own: flat observations in, env actions out, in one torch module."""

from __future__ import annotations

import copy
from typing import TYPE_CHECKING

import torch
from torch import nn

from tips_gym.core.actions import ActionCodec
from tips_gym.core.models import Policy

__all__ = ["ActionPolicy"]


class ActionPolicy(nn.Module):
    """The policy with its input standardisation and its action decoding inside.

    ``forward`` maps a batch of flat float32 observations ``(n, obs_dim)`` (for a
    ``Dict`` observation, ``gymnasium.spaces.flatten``'s order) to the actions the
    wrapper's ``predict`` gives: ``Discrete`` ones as int64 indices ``(n,)`` (the
    argmax of the logits), ``Box`` ones as float32 ``(n, *shape)``, scaled from
    ``[-1, 1]`` to the action bounds. The module is a copy: teaching on does not change
    it. It compiles with ``torch.jit.script`` and exports to ONNX.

    Args:
        policy: The TIPS (or D-COACH) policy network.
        codec: Its action codec (the bounds Box actions are scaled to).

    Example:
        >>> import torch
        >>> from gymnasium import spaces
        >>> from tips_gym.core.actions import make_codec
        >>> policy = Policy(4, 2, (8,), discrete=True)
        >>> module = torch.jit.script(ActionPolicy(policy, make_codec(spaces.Discrete(2))))
        >>> module(torch.zeros(3, 4)).shape
        torch.Size([3])

    """

    if TYPE_CHECKING:  # the buffers, for type checkers (TorchScript reads no string annotations)
        mean: torch.Tensor
        std: torch.Tensor
        offset: torch.Tensor
        scale: torch.Tensor

    def __init__(self, policy: Policy, codec: ActionCodec) -> None:
        super().__init__()
        self.net = copy.deepcopy(policy.net).cpu().eval()
        self.register_buffer("mean", policy.normaliser.mean.detach().cpu().clone())
        self.register_buffer("std", policy.normaliser.std.detach().cpu().clone())
        self.discrete = bool(codec.discrete)
        self.start = int(codec.start) if codec.discrete else 0
        # the action's shape (Discrete: -1, unused; TorchScript needs a non-empty list)
        self.shape = [-1] if codec.discrete else [int(s) for s in codec.shape]
        low, high = codec.low, codec.high  # the codec's own scaling, computed alike
        self.register_buffer("offset", torch.as_tensor((high + low) / 2, dtype=torch.float32))
        self.register_buffer("scale", torch.as_tensor((high - low) / 2, dtype=torch.float32))
        self.requires_grad_(False)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """Env actions for a batch of flat observations ``(n, obs_dim)``."""
        out = self.net((obs.to(torch.float32) - self.mean) / self.std)
        if self.discrete:
            return torch.argmax(out, dim=-1) + self.start
        action = torch.tanh(out) * self.scale + self.offset
        return action.reshape([obs.shape[0]] + self.shape)  # noqa: RUF005 (TorchScript)
