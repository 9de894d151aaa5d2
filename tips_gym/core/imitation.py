"""The policy and how it learns from demonstrations, as TIPS and D-COACH teach it."""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
import torch

from tips_gym.core.actions import ActionCodec
from tips_gym.core.buffers import DemonstrationBatch, DemonstrationBuffer
from tips_gym.core.learners import PolicyLearner
from tips_gym.core.models import Policy
from tips_gym.core.teaching import EpisodeStats
from tips_gym.core.worker import Lane, torch_threads

__all__ = ["Imitator"]


class Imitator:
    """The policy, its Adam learner and the demonstration buffer D.

    A demonstration ``(s, a)`` is stored in D and trained on at once: one gradient step
    on it and one on a batch of D; every ``t_update`` steps the policy trains on another
    batch (:meth:`every_t_update`).

    Args:
        policy: The policy (on its device).
        codec: The action codec (targets: indices or actions scaled to ``[-1, 1]``).
        learning_rate: Adam's learning rate.
        batch_size: Demonstrations per batch.
        capacity: Size of D (oldest overwritten first).
        t_update: Steps between batch updates.
        rng: The generator batches are drawn with (shared with the wrapper).
        lane: Where the gradient steps run (default: a new overlapping ``Lane``).
        full_batches: Batch updates only once D holds ``batch_size`` demonstrations
            (before, a demonstration trains on itself alone and ``t_update`` trains on
            nothing); default a batch of what D holds from the first demonstration.
        updates: Gradient steps at each update: on the demonstration's pair, on the
            batch after it and on the batch every ``t_update`` (each batch drawn afresh).

    Example:
        >>> from gymnasium import spaces
        >>> from tips_gym.core.actions import make_codec
        >>> from tips_gym.core.teaching import EpisodeStats
        >>> codec = make_codec(spaces.Discrete(2))
        >>> imitator = Imitator(Policy(3, 2, (8,), discrete=True), codec, learning_rate=0.01,
        ...                     batch_size=4, capacity=10, t_update=5,
        ...                     rng=np.random.default_rng(0))
        >>> stats = EpisodeStats()
        >>> imitator.demonstrate(np.zeros(3, np.float32), np.ones(1, np.float32), stats)
        >>> imitator.lane.join()
        >>> len(imitator.demonstrations), stats.policy_updates
        (1, 2)

    """

    def __init__(
        self,
        policy: Policy,
        codec: ActionCodec,
        *,
        learning_rate: float,
        batch_size: int,
        capacity: int,
        t_update: int,
        rng: np.random.Generator,
        lane: Lane | None = None,
        full_batches: bool = False,
        updates: int = 1,
    ) -> None:
        if isinstance(updates, bool) or not isinstance(updates, int) or updates < 1:
            raise ValueError(f"updates must be an int >= 1, got {updates!r}")
        self._updates = updates
        self._policy = policy
        self._full = batch_size if full_batches else 1
        self.lane = Lane("policy") if lane is None else lane
        self.codec = codec
        self.demonstrations = DemonstrationBuffer(capacity, policy.config["obs_dim"], codec.raw_dim)
        self.learner = PolicyLearner(policy, codec, learning_rate, batch_size)
        self._rng = rng
        self._t_update = t_update
        self._device = next(policy.parameters()).device
        #: Demonstrations given so far and not taken back (the buffer's capacity aside).
        self.added = 0

    @property
    def policy(self) -> Policy:
        """The policy, its pending updates done."""
        self.lane.join()
        return self._policy

    def demonstrate(self, flat: np.ndarray, raw: np.ndarray, stats: EpisodeStats) -> None:
        """Store ``(flat, raw)`` in D and train on it and on a batch of D."""
        self.demonstrations.add(flat, raw)
        self.added += 1
        pairs = [DemonstrationBatch(flat[None].copy(), raw[None].copy())] * self._updates
        if len(self.demonstrations) < self._full:
            stats.policy_updates += len(pairs)
            stats.pending.append(self.lane.submit(self._train, stats, *pairs))
            return
        batches = self._batches()
        stats.policy_updates += len(pairs) + len(batches)
        stats.pending.append(self.lane.submit(self._train, stats, *pairs, *batches))

    def take_back(self, n: int) -> None:
        """Remove the ``n`` newest demonstrations from D (an undo; trained steps stay)."""
        n = max(0, min(int(n), self.added))
        self.demonstrations.remove_newest(n)
        self.added -= n

    def every_t_update(self, total_steps: int, stats: EpisodeStats) -> None:
        """Train on a batch of D when ``total_steps`` is a multiple of ``t_update``."""
        if total_steps % self._t_update == 0 and len(self.demonstrations) >= self._full:
            batches = self._batches()
            stats.policy_updates += len(batches)
            stats.pending.append(self.lane.submit(self._train, stats, *batches))

    def _batches(self) -> list[DemonstrationBatch]:
        """``updates`` batches of D, each drawn afresh."""
        size = self.learner.batch_size
        return [self.demonstrations.sample(size, self._rng) for _ in range(self._updates)]

    def _train(self, stats: EpisodeStats, *batches: DemonstrationBatch) -> None:
        """One gradient step per batch, in order; their losses added to ``stats``."""
        for batch in batches:
            stats.policy_loss += self.learner.step(batch.observations, batch.actions)

    def predict(self, flat: np.ndarray) -> Any:
        """The policy's env action for one flat observation (after the pending updates)."""
        self.lane.join()
        with torch_threads(self.lane.threads), torch.no_grad():
            out = self.policy(torch.as_tensor(flat, device=self._device)[None])[0]
        codec = self.codec
        if codec.discrete:
            return int(out.argmax()) + codec.start
        return codec.to_env(codec.decode(out.cpu()).numpy())

    # ------------------------------------------------------------------ checkpoints
    def state_dict(self) -> dict[str, Any]:
        """The checkpoint entries ``policy``, ``policy_optimizer`` and ``demonstrations``."""
        self.lane.join()
        return {
            "policy": {"config": self.policy.config, "state": self.policy.state_dict()},
            "policy_optimizer": self.learner.optimizer.state_dict(),
            "demonstrations": self.demonstrations.state_dict(),
        }

    def check(self, state: dict[str, Any]) -> None:
        """Refuse the entries of a policy with another configuration.

        Raises:
            ValueError: Naming both configurations.

        """
        if state["policy"]["config"] != self.policy.config:
            raise ValueError(
                f"the checkpoint's policy has configuration {state['policy']['config']}, "
                f"this wrapper's has {self.policy.config}"
            )

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore the policy, its optimiser and D (the optimiser's state is copied).

        Raises:
            ValueError: A policy of another configuration (see :meth:`check`).

        """
        self.check(state)
        self.lane.join()
        self.policy.load_state_dict(state["policy"]["state"])
        self.learner.optimizer.load_state_dict(copy.deepcopy(state["policy_optimizer"]))
        self.demonstrations.load_state_dict(state["demonstrations"])
