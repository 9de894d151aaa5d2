"""Exploration for the model-learning phase: random, or seeking the ensemble's disagreement.

``exploration="disagreement"`` acts, at every step, with the candidate action whose
predicted next state the FDM ensemble disagrees on most. The disagreement of a
candidate is the std across members of the predicted state change, each state dimension
divided by the std of the changes in the experience buffer (the FDM's target
normaliser), averaged over the dimensions. The first ``interval`` steps are random
(there is no ensemble to ask yet); afterwards the ensemble is re-fitted every
``interval`` steps (see :meth:`tips_gym.TIPSWrapper.learn_model`).
"""

from __future__ import annotations

from typing import Any

import torch

from tips_gym.core.actions import ActionCodec
from tips_gym.core.ensemble import EnsembleDynamicsModel

__all__ = ["EXPLORATIONS", "DisagreementExplorer", "state_disagreement"]

EXPLORATIONS = ("random", "disagreement")
"""The names ``TIPSWrapper(exploration=...)`` accepts."""
BETWEEN = ("hold", "neutral")
"""What ``exploration_between`` accepts: between two random actions the last one is
held, or the neutral action (the middle of the candidate box) is taken."""


@torch.inference_mode()
def state_disagreement(
    fdm: EnsembleDynamicsModel, obs: torch.Tensor, encoded: torch.Tensor
) -> torch.Tensor:
    """Per candidate, the members' std of the normalised predicted change, dimension-averaged.

    Args:
        fdm: The ensemble.
        obs: One flat observation, shape ``(1, D)``.
        encoded: Candidate encoded actions, shape ``(n, A)``.

    Returns:
        Shape ``(n,)``.

    """
    change = fdm(obs.expand(len(encoded), -1), encoded)  # (K, n, D), already normalised
    return change.std(dim=0, unbiased=False).mean(dim=1)


class DisagreementExplorer:
    """Picks, among ``n_candidates`` actions, the one the ensemble disagrees most on.

    Args:
        codec: Draws the candidates (``Discrete``: every action).
        n_candidates: Candidates per step for ``Box`` actions.
        generator: The torch generator candidates are drawn with.

    Example:
        >>> import torch
        >>> from gymnasium import spaces
        >>> from tips_gym.core.actions import make_codec
        >>> codec = make_codec(spaces.Discrete(3))
        >>> explorer = DisagreementExplorer(codec, 10, torch.Generator().manual_seed(0))
        >>> fdm = EnsembleDynamicsModel(2, 3, hidden=(8,), members=3)
        >>> explorer(fdm, torch.zeros(1, 2)) in (0, 1, 2)
        True

    """

    def __init__(self, codec: ActionCodec, n_candidates: int, generator: torch.Generator) -> None:
        self.codec = codec
        self.n_candidates = n_candidates
        self.generator = generator

    def __call__(self, fdm: EnsembleDynamicsModel, obs: torch.Tensor) -> Any:
        """The env action to explore with from the flat observation ``obs`` ``(1, D)``."""
        encoded = self.codec.candidates(self.n_candidates, self.generator)
        best = int(state_disagreement(fdm, obs, encoded).argmax())
        return self.codec.to_env(self.codec.from_encoded(encoded[best]))
