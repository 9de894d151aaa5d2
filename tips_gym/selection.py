"""Action selection: the candidate whose predicted feedback coordinates are nearest the desired."""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np
import torch

from tips_gym.actions import ActionCodec
from tips_gym.models import ForwardDynamicsModel

__all__ = ["Selection", "UniformSelector", "unrealisable"]


class Selection(NamedTuple):
    """The outcome of one selection.

    Attributes:
        action: The chosen raw action, flat float32.
        error: ``‖g(f(s, a_des)) − g_des‖`` of the chosen candidate.
        spread: Per feedback coordinate, max − min of the predictions over candidates.

    """

    action: np.ndarray
    error: float
    spread: np.ndarray


class UniformSelector:
    """The paper's selector: score candidates drawn uniformly (or all discrete actions).

    Args:
        codec: Encodes candidates and draws them.
        n_samples: ``N_a``, candidates per selection (ignored for ``Discrete``: all are used).
        coordinates: Maps a batch of predicted flat observations ``(n, D)`` to ``(n, k)``.
        generator: The torch generator candidates are drawn with.

    """

    def __init__(
        self,
        codec: ActionCodec,
        n_samples: int,
        coordinates: Callable[[np.ndarray], np.ndarray],
        generator: torch.Generator,
    ) -> None:
        self.codec = codec
        self.n_samples = n_samples
        self.coordinates = coordinates
        self.generator = generator
        self._fixed = codec.candidates(0, generator) if codec.discrete else None

    def _draw(self) -> torch.Tensor:
        if self._fixed is not None:
            return self._fixed
        return self.codec.candidates(self.n_samples, self.generator)

    @torch.inference_mode()
    def __call__(
        self, fdm: ForwardDynamicsModel, obs: torch.Tensor, desired: np.ndarray
    ) -> Selection:
        """Choose ``a_des = argmin_i ‖g(f(s, a_i)) − g_des‖``.

        Args:
            fdm: The forward dynamics model.
            obs: The current flat observation, shape ``(1, D)``.
            desired: ``g_des``, shape ``(k,)``.

        """
        encoded = self._draw()
        predicted = fdm.predict(obs.expand(len(encoded), -1), encoded)
        g = self.coordinates(predicted.cpu().numpy())
        distance = np.linalg.norm(g - desired, axis=1)
        best = int(np.argmin(distance))
        action = self.codec.from_encoded(encoded[best])
        return Selection(action, float(distance[best]), np.ptp(g, axis=0))


def unrealisable(names: tuple[str, ...], spread: np.ndarray, error: np.ndarray) -> list[str]:
    """Names of the coordinates whose predictions differ by less than a tenth of ``e``."""
    return [name for name, s, e in zip(names, spread, error, strict=True) if s < 0.1 * e]
