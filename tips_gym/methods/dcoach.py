"""DCOACHWrapper: corrective feedback in action space (D-COACH), the paper's baseline.

Deep COACH (Pérez-Dattari, Celemin, Ruiz-del-Solar and Kober, 2019) takes binary
feedback per **action** dimension: ``h_j = +1`` means "more of action dimension j".
The corrected action ``clip(a + h ⊙ e, low, high)`` is the label for the policy's
proposal ``a``; the policy is updated on it at once and on a batch from a bounded
buffer of such labels, and again every ``T_update`` steps.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces

from tips_gym.core.action_policy import ActionPolicy
from tips_gym.core.actions import make_codec
from tips_gym.core.buffers import DemonstrationBuffer
from tips_gym.core.config import DCOACHConfig, error_constant
from tips_gym.core.imitation import Imitator
from tips_gym.core.models import Policy
from tips_gym.core.protocol import FeedbackSource, TipsInfo
from tips_gym.core.teaching import TeachingWrapper, check_source

__all__ = ["DCOACHWrapper"]


class DCOACHWrapper(TeachingWrapper):
    """Learn a policy online from binary corrective feedback in action space (D-COACH).

    At every step the feedback source says, per action dimension, "more" (+1), "less"
    (-1) or nothing (0) about the action the policy proposes. With feedback, the
    corrected action ``clip(a + h * error_constant)`` is executed, stored in a bounded
    buffer and trained on (one step on it, one on a batch of the buffer); every
    ``t_update`` steps the policy trains on another batch.

    ``Discrete`` actions have one feedback coordinate: +1 asks for the next
    higher-numbered action and -1 for the next lower one (for CartPole, +1 = push right,
    -1 = push left), whatever ``error_constant`` is.

    The policy's inputs are standardised, as TIPS's are, with statistics of
    ``n_normalisation_steps`` observations of random actions at the first reset;
    nothing else is learnt from those steps.

    Args:
        env: A Gymnasium env with a ``Box`` or ``Discrete`` action space and a ``Box``
            observation space.
        feedback: A :class:`~tips_gym.feedback.FeedbackSource` with one coordinate per
            action dimension (e.g. :class:`~tips_gym.feedback.ActionTeacher`).
        error_constant: ``e`` in action units: a number or one per action dimension.
        policy_hidden: Hidden layer sizes of the policy.
        learning_rate: Adam's learning rate.
        batch_size: Labels per batch update.
        t_update: Steps between batch updates.
        buffer_capacity: Size of the label buffer (oldest overwritten first).
        n_normalisation_steps: Random steps whose observations fit the input statistics.
        seed: Seeds the networks, the random steps and the batches.
        credit_assignment: Credit feedback to the past steps it answers when the source
            declares a reaction time (see :mod:`tips_gym.core.credit`): a credited step
            is labelled ``clip(a + h * e)`` with the action it executed, while the step
            with the signal still executes its own correction. ``False``: every signal
            labels the step it arrives at.

    Attributes:
        policy: The policy; ``demonstrations``: its buffer of corrected actions.
        config: The settings as JSON values (:class:`~tips_gym.core.config.DCOACHConfig`).
        episodes, total_steps, last_episode, quit_requested, model_ready: See
            :class:`~tips_gym.core.teaching.TeachingWrapper`.

    Example:
        >>> import gymnasium as gym
        >>> from tips_gym.feedback import NoFeedback
        >>> env = DCOACHWrapper(gym.make("Pendulum-v1"), NoFeedback(1), error_constant=0.5,
        ...                     n_normalisation_steps=20, seed=0)
        >>> obs, info = env.reset(seed=0)
        >>> obs, *_, info = env.step(env.predict(obs)[0])
        >>> info["tips"]["substituted"]
        False

    """

    _settings: DCOACHConfig
    credits_late_feedback = True

    def __init__(
        self,
        env: gym.Env[Any, Any],
        feedback: FeedbackSource,
        error_constant: float | Sequence[float] = 0.1,
        *,
        policy_hidden: Sequence[int] = (32, 32),
        learning_rate: float = 5e-3,
        batch_size: int = 32,
        t_update: int = 10,
        buffer_capacity: int = 5_000,
        n_normalisation_steps: int = 500,
        seed: int | None = None,
        credit_assignment: bool = True,
    ) -> None:
        if not isinstance(env.observation_space, spaces.Box):
            raise TypeError(f"DCOACHWrapper takes Box observations, got {env.observation_space}")
        check_source(feedback)
        codec = make_codec(env.action_space)
        names = _feedback_names(codec.discrete, codec.raw_dim)
        error = _error_constant(error_constant, names)
        settings = DCOACHConfig(
            error_constant=error.tolist(),
            policy_hidden=policy_hidden,
            learning_rate=learning_rate,
            batch_size=batch_size,
            t_update=t_update,
            buffer_capacity=buffer_capacity,
            n_normalisation_steps=n_normalisation_steps,
            seed=seed,  # type: ignore[arg-type]  # None: a random one, drawn once
            credit_assignment=credit_assignment,
        )
        super().__init__(env, feedback, names, settings)
        self._codec = codec
        self._error = error
        obs_dim = int(np.prod(env.observation_space.shape))
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(settings.seed)
            out = codec.n if codec.discrete else codec.encoded_dim
            policy = Policy(obs_dim, out, settings.policy_hidden, discrete=codec.discrete)
        self._rng = np.random.default_rng(settings.seed)
        self._imitator = Imitator(
            policy,
            codec,
            learning_rate=settings.learning_rate,
            batch_size=settings.batch_size,
            capacity=settings.buffer_capacity,
            t_update=settings.t_update,
            rng=self._rng,
        )
        self.model_ready = settings.n_normalisation_steps == 0
        self._flat = np.zeros(obs_dim, dtype=np.float32)
        self._label_raw: np.ndarray | None = None
        self._executed: Any = None

    @property
    def policy(self) -> Policy:
        """The policy."""
        return self._imitator.policy

    @property
    def demonstrations(self) -> DemonstrationBuffer:
        """The buffer of corrected actions (the labels)."""
        return self._imitator.demonstrations

    @property
    def normalised(self) -> bool:
        """Whether the policy's input statistics are fitted (:attr:`model_ready`)."""
        return self.model_ready

    def learn_model(self) -> None:
        """Fit the policy's input statistics now (D-COACH learns no model)."""
        if self.model_ready:
            return
        seed = self._settings.seed + 1_000_003
        obs, _ = self.env.reset(seed=seed)
        rows = [np.asarray(obs, dtype=np.float32).reshape(-1)]
        for _ in range(self.config["n_normalisation_steps"]):
            obs, _, terminated, truncated, _ = self.env.step(self._codec.random(self._rng))
            rows.append(np.asarray(obs, dtype=np.float32).reshape(-1))
            if terminated or truncated:
                obs, _ = self.env.reset()
        self.policy.normaliser.fit(np.stack(rows))
        self.model_ready = True

    def _action(self, obs: Any) -> Any:
        """The policy's action for one observation (see :meth:`predict`)."""
        return self._imitator.predict(np.asarray(obs, dtype=np.float32).reshape(-1))

    def action_policy(self) -> ActionPolicy:
        """The policy as one torch module (see :meth:`TeachingWrapper.action_policy`)."""
        return ActionPolicy(self._imitator.policy, self._imitator.codec)

    # ------------------------------------------------------------------ checkpoints
    def state_dict(self) -> dict[str, Any]:
        """Everything needed to continue teaching: policy, optimiser, buffer, counters."""
        return {
            "method": "dcoach",
            "config": self.config,
            "spaces": {"action": self._codec.spec()},
            **self._imitator.state_dict(),
            "counters": self._counters(),
            "rng": {"numpy": self._rng.bit_generator.state},
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what :meth:`state_dict` saved.

        Raises:
            ValueError: A state saved by another method or for another policy.

        """
        if state.get("method") != "dcoach":
            raise ValueError(f"not a D-COACH state (method {state.get('method')!r})")
        self._imitator.load_state_dict(state)
        self._restore_counters(state["counters"])
        self._rng.bit_generator.state = state["rng"]["numpy"]

    # ------------------------------------------------------------------ the D-COACH step
    def _act(self, tips: TipsInfo, h: np.ndarray | None) -> None:
        """With feedback: the corrected action, executed, then stored and learnt.

        As in TIPS, the demonstration waits for :meth:`_observe`, after the env's step.
        """
        self._label_raw = None
        if h is not None and h.any():
            label = self._label(tips["action"], h)
            self._label_raw = self._codec.to_raw(label)
            tips["action"] = label
            tips["substituted"] = True
        if self._credit is not None:
            self._executed = tips["action"]

    def _credited(self, record: Any, h: np.ndarray) -> None:
        """A past step's credited feedback: the correction of the action it executed."""
        flat, executed = record
        self._imitator.demonstrate(flat, self._codec.to_raw(self._label(executed, h)), self._stats)

    def _observe(self, obs: Any, h: np.ndarray | None, done: bool) -> None:
        with self._imitator.lane.held():  # the updates start once all are given
            if self._credit is not None:
                self._credit_step((self._flat, self._executed), h)
            elif self._label_raw is not None:
                self._imitator.demonstrate(self._flat, self._label_raw, self._stats)
            self._label_raw = None
            self._imitator.every_t_update(self.total_steps, self._stats)
        self._flat = np.asarray(obs, dtype=np.float32).reshape(-1)

    def _begin(self, obs: Any) -> None:
        self._flat = np.asarray(obs, dtype=np.float32).reshape(-1)

    def _recorded(self) -> int:
        return len(self._imitator.demonstrations)

    def _label(self, action: Any, h: np.ndarray) -> Any:
        """The corrected action ``clip(a + h * e)`` (Discrete: the neighbouring action)."""
        codec = self._codec
        if codec.discrete:
            first, last = codec.start, codec.start + codec.n - 1
            return int(np.clip(int(action) + int(h[0]), first, last))
        raw = codec.to_raw(action) + h * self._error
        return codec.to_env(np.clip(raw, codec.low, codec.high).astype(np.float32))


def _feedback_names(discrete: bool, dims: int) -> tuple[str, ...]:
    """``action`` (Discrete) or ``action_0``, ``action_1``, ...: one per action dimension."""
    return ("action",) if discrete else tuple(f"action_{i}" for i in range(dims))


def _error_constant(value: Any, names: tuple[str, ...]) -> np.ndarray:
    """``e`` in action units, float32 as the labels are computed."""
    return error_constant(value, names, dtype=np.float32)
