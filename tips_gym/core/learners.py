"""Training: the policy from the demonstration buffer, the FDM from the experience buffer."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import numpy as np
import torch

from tips_gym.core.actions import ActionCodec
from tips_gym.core.buffers import DemonstrationBuffer, ExperienceBatch, ExperienceBuffer
from tips_gym.core.ensemble import DynamicsModel, EnsembleDynamicsModel, members_of
from tips_gym.core.fit_memo import current_memo
from tips_gym.core.models import Policy
from tips_gym.core.progress import bar as progress_bar

__all__ = ["DynamicsLearner", "PolicyLearner", "adam", "tail_loss"]


def adam(parameters: Any, learning_rate: float) -> torch.optim.Adam:
    """Adam with its multi-tensor (``foreach``) implementation.

    The same elementwise arithmetic as the one-tensor-at-a-time loop torch picks by
    default on the CPU, so the same numbers (tested), with less Python per step on
    these small networks.
    """
    return torch.optim.Adam(parameters, lr=learning_rate, foreach=True)


class PolicyLearner:
    """Adam on the policy: one step on a new demonstration, and steps on batches of D."""

    def __init__(
        self, policy: Policy, codec: ActionCodec, learning_rate: float, batch_size: int
    ) -> None:
        self.policy = policy
        self.codec = codec
        self.batch_size = batch_size
        self.device = next(policy.parameters()).device
        self.optimizer = adam(policy.parameters(), learning_rate)

    def targets(self, raw_actions: np.ndarray) -> torch.Tensor:
        """Training targets: action indices (Discrete) or actions scaled to [-1, 1] (Box)."""
        raw = torch.as_tensor(raw_actions, device=self.device)
        if self.codec.discrete:
            return raw - self.codec.start
        return self.codec.encode(raw).clamp(-1.0, 1.0)

    def step(self, obs: np.ndarray, raw_actions: np.ndarray) -> float:
        """One gradient step on demonstrated pairs; returns the loss before the step."""
        loss = self.policy.loss(torch.as_tensor(obs, device=self.device), self.targets(raw_actions))
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        self.optimizer.step()
        return float(loss.detach())

    def batch_step(self, buffer: DemonstrationBuffer, rng: np.random.Generator) -> float:
        """One gradient step on a batch sampled from the demonstration buffer."""
        batch = buffer.sample(self.batch_size, rng)
        return self.step(batch.observations, batch.actions)


class DynamicsLearner:
    """Adam on the forward dynamics model, on batches from the experience buffer.

    An ensemble's members each get their own batch of ``batch_size`` transitions drawn
    with replacement at every update (an online bootstrap of E).
    """

    def __init__(
        self, fdm: DynamicsModel, codec: ActionCodec, learning_rate: float, batch_size: int
    ) -> None:
        self.fdm = fdm
        self.codec = codec
        self.batch_size = batch_size
        self.device = next(fdm.parameters()).device
        self.optimizer = adam(fdm.parameters(), learning_rate)

    def fit_normalisers(self, buffer: ExperienceBuffer) -> None:
        """Set the FDM's input and target statistics from every transition in E."""
        data = buffer.all()
        self.fdm.fit_normalisers(data.observations, data.next_observations)

    def train(
        self,
        buffer: ExperienceBuffer,
        n_updates: int,
        rng: np.random.Generator,
        *,
        progress: bool = False,
        description: str = "training the forward dynamics model",
    ) -> float:
        """``n_updates`` gradient steps; returns the mean loss of the last tenth of them.

        While a :class:`~tips_gym.core.fit_memo.FitMemo` is active, a fit it holds is
        loaded instead of computed (the same parameters, optimiser and ``rng`` state).
        """
        memo = current_memo()
        key = memo.key(self, buffer, n_updates, rng) if memo is not None else ""
        if memo is not None and (recalled := memo.recall(key, self, rng)) is not None:
            return recalled
        batches = (self.draw(buffer, 1, rng)[0] for _ in range(n_updates))
        loss = self.fit(batches, n_updates, progress=progress, description=description)
        if memo is not None:
            memo.store(key, self, rng, loss)
        return loss

    def draw(
        self, buffer: ExperienceBuffer, n_updates: int, rng: np.random.Generator
    ) -> list[ExperienceBatch]:
        """The batches of ``n_updates`` gradient steps, drawn now (as :meth:`train` draws)."""
        size = self.batch_size * members_of(self.fdm)
        return [buffer.sample(size, rng) for _ in range(n_updates)]

    def fit(
        self,
        batches: Iterable[ExperienceBatch],
        n_updates: int,
        *,
        progress: bool = False,
        description: str = "training the forward dynamics model",
    ) -> float:
        """A gradient step on each of ``n_updates`` batches (see :meth:`draw`); as :meth:`train`."""
        losses: list[float] = []
        self.steps(batches, losses, n_updates, progress=progress, description=description)
        return tail_loss(losses, n_updates)

    def steps(
        self,
        batches: Iterable[ExperienceBatch],
        losses: list[float],
        total: int | None = None,
        *,
        progress: bool = False,
        description: str = "training the forward dynamics model",
    ) -> None:
        """A gradient step on each batch, in order; each step's loss appended to ``losses``."""
        bar = progress_bar(
            batches, total=total, desc=description, unit="update", enabled=progress, leave=False
        )
        members = members_of(self.fdm)
        for i, batch in enumerate(bar):
            loss = self._loss(batch, members)
            self.optimizer.zero_grad(set_to_none=True)
            loss.backward()
            self.optimizer.step()
            losses.append(float(loss.detach()))
            if progress and i % 100 == 0:
                bar.set_postfix(loss=f"{losses[-1]:.4f}")

    @torch.no_grad()
    def validation_error(self, buffer: ExperienceBuffer) -> float:
        """Mean squared normalised error of the FDM's (mean) prediction over ``buffer``."""
        obs, actions, next_obs = self._tensors(buffer.all())
        if isinstance(self.fdm, EnsembleDynamicsModel):
            return float(self.fdm.mean_loss(obs, actions, next_obs))
        return float(self.fdm.loss(obs, actions, next_obs))

    def _tensors(self, batch: ExperienceBatch) -> tuple[torch.Tensor, ...]:
        def tensor(x: np.ndarray) -> torch.Tensor:
            return torch.as_tensor(x, device=self.device)

        actions = self.codec.encode(tensor(batch.actions))
        return tensor(batch.observations), actions, tensor(batch.next_observations)

    def _loss(self, batch: ExperienceBatch, members: int = 1) -> torch.Tensor:
        obs, actions, next_obs = self._tensors(batch)
        if members > 1:  # member i trains on its own rows [i]
            obs, actions, next_obs = (
                x.reshape(members, -1, x.shape[-1]) for x in (obs, actions, next_obs)
            )
        return self.fdm.loss(obs, actions, next_obs)


def tail_loss(losses: list[float], n_updates: int) -> float:
    """The mean loss of the last tenth of an update's ``n_updates`` steps (NaN: none)."""
    tail = losses[-max(1, n_updates // 10) :]
    return float(np.mean(tail)) if tail else float("nan")
