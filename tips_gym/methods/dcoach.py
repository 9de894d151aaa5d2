"""DCOACHWrapper: corrective feedback in action space (D-COACH), the paper's baseline.

Deep COACH (Pérez-Dattari, Celemin, Ruiz-del-Solar and Kober, 2019) takes binary
feedback per **action** dimension: ``h_j = +1`` means "more of action dimension j".
The corrected action ``clip(a + h ⊙ e, low, high)`` is the label for the policy's
proposal ``a``; the policy is updated on it at once and on a batch from a bounded
buffer of such labels, and again every ``T_update`` steps.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces

from tips_gym.core.actions import make_codec
from tips_gym.core.buffers import DemonstrationBuffer
from tips_gym.core.learners import PolicyLearner
from tips_gym.core.models import Policy
from tips_gym.core.protocol import Control, FeedbackSource, check_feedback
from tips_gym.core.wrapper import _check_source

__all__ = ["DCOACHWrapper"]


class DCOACHWrapper(gym.Wrapper[Any, Any, Any, Any], gym.utils.RecordConstructorArgs):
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

    Example:
        >>> import gymnasium as gym
        >>> from tips_gym.feedback import NoFeedback
        >>> env = DCOACHWrapper(gym.make("Pendulum-v1"), NoFeedback(1), error_constant=0.5,
        ...                     n_normalisation_steps=20, seed=0)
        >>> obs, info = env.reset(seed=0)
        >>> obs, *_, info = env.step(env.predict(obs))
        >>> info["tips"]["substituted"]
        False

    """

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
    ) -> None:
        gym.Wrapper.__init__(self, env)
        if not isinstance(env.observation_space, spaces.Box):
            raise TypeError(f"DCOACHWrapper takes Box observations, got {env.observation_space}")
        _check_source(feedback)
        self._codec = make_codec(env.action_space)
        self._k = 1 if self._codec.discrete else self._codec.raw_dim
        self._error = _error_constant(error_constant, self._k)
        seed = int(np.random.default_rng().integers(2**31)) if seed is None else int(seed)
        for name, value, low in (("batch_size", batch_size, 1), ("t_update", t_update, 1),
                                 ("buffer_capacity", buffer_capacity, 1),
                                 ("n_normalisation_steps", n_normalisation_steps, 0)):  # fmt: skip
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise ValueError(f"{name} must be an int >= {low}, got {value!r}")
        if not 0 < learning_rate < 1:
            raise ValueError(f"learning_rate must be in (0, 1), got {learning_rate!r}")
        self.config: dict[str, Any] = {
            "error_constant": self._error.tolist(),
            "policy_hidden": [int(h) for h in policy_hidden],
            "learning_rate": float(learning_rate),
            "batch_size": batch_size,
            "t_update": t_update,
            "buffer_capacity": buffer_capacity,
            "n_normalisation_steps": n_normalisation_steps,
            "seed": seed,
        }
        gym.utils.RecordConstructorArgs.__init__(self, **self.config)
        self._source = feedback
        self._control = getattr(feedback, "control", None)
        obs_dim = int(np.prod(env.observation_space.shape))
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            out = self._codec.n if self._codec.discrete else self._codec.encoded_dim
            self.policy = Policy(obs_dim, out, policy_hidden, discrete=self._codec.discrete)
        self.demonstrations = DemonstrationBuffer(buffer_capacity, obs_dim, self._codec.raw_dim)
        self._learner = PolicyLearner(self.policy, self._codec, learning_rate, batch_size)
        self._rng = np.random.default_rng(seed)
        self.normalised = n_normalisation_steps == 0
        self.episodes = self.total_steps = 0
        self.last_episode: dict[str, Any] = {}
        self.quit_requested = False
        self._open = False
        self._flat = np.zeros(obs_dim, dtype=np.float32)
        self._obs: Any = None
        self._info: dict[str, Any] = {}
        self._stats: dict[str, Any] = {}

    @property
    def feedback(self) -> FeedbackSource:
        """The feedback source."""
        return self._source

    @property
    def feedback_names(self) -> tuple[str, ...]:
        """The feedback coordinates: ``action`` (Discrete) or ``action_0``, ``action_1``, ..."""
        if self._codec.discrete:
            return ("action",)
        return tuple(f"action_{i}" for i in range(self._k))

    @property
    def model_ready(self) -> bool:
        """Whether the first reset's preparation (input statistics) is done."""
        return self.normalised

    def learn_model(self) -> None:
        """Fit the policy's input statistics now (D-COACH learns no model)."""
        if not self.normalised:
            self._fit_normaliser()

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to continue teaching: policy, optimiser, buffer, counters."""
        return {
            "method": "dcoach",
            "config": self.config,
            "spaces": {"action": self._codec.spec()},
            "policy": {"config": self.policy.config, "state": self.policy.state_dict()},
            "policy_optimizer": self._learner.optimizer.state_dict(),
            "demonstrations": self.demonstrations.state_dict(),
            "counters": {
                "episodes": self.episodes,
                "total_steps": self.total_steps,
                "model_ready": self.normalised,
            },
            "rng": {"numpy": self._rng.bit_generator.state},
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what :meth:`state_dict` saved.

        Raises:
            ValueError: A state saved by another method or for another policy.

        """
        if state.get("method") != "dcoach":
            raise ValueError(f"not a D-COACH state (method {state.get('method')!r})")
        if state["policy"]["config"] != self.policy.config:
            raise ValueError(
                f"the state's policy has configuration {state['policy']['config']}, this "
                f"wrapper's has {self.policy.config}"
            )
        self.policy.load_state_dict(state["policy"]["state"])
        self._learner.optimizer.load_state_dict(state["policy_optimizer"])
        self.demonstrations.load_state_dict(state["demonstrations"])
        counters = state["counters"]
        self.episodes = int(counters["episodes"])
        self.total_steps = int(counters["total_steps"])
        self.normalised = bool(counters["model_ready"])
        self._rng.bit_generator.state = state["rng"]["numpy"]

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Start an episode; the first call fits the policy's input statistics."""
        if self._open and self._stats["steps"]:
            self._end_episode()
        if not self.normalised:
            self._fit_normaliser()
        obs, info = self.env.reset(seed=seed, options=options)
        self._obs, self._info = obs, info
        self._flat = np.asarray(obs, dtype=np.float32).reshape(-1)
        self._stats = {"steps": 0, "return": 0.0, "feedback_steps": 0, "loss": 0.0, "updates": 0}
        self._open = True
        self._source.reset(obs, info)
        return obs, info

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """Ask for feedback on ``action``, execute the corrected action, learn."""
        if not self._open:
            raise RuntimeError("call reset() before step(), and after an episode ends")
        h = check_feedback(self._source(self._obs, action, self._info), self._k)
        control = self._control() if self._control is not None else Control.NONE
        corrected = h is not None and bool(h.any())
        if corrected:
            assert h is not None
            action = self._label(action, h)
            self._learn(self._codec.to_raw(action))
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._count(float(reward), corrected)
        if control in (Control.END_EPISODE, Control.QUIT):
            truncated = True
            self.quit_requested = control is Control.QUIT
        info["tips"] = {
            "feedback": h if h is not None else np.zeros(self._k, np.int8),
            "substituted": corrected,
            "action": action,
            "desired": None,
            "control": control.value,
        }
        self._obs, self._info = obs, info
        self._flat = np.asarray(obs, dtype=np.float32).reshape(-1)
        if terminated or truncated:
            self._end_episode()
        return obs, reward, terminated, truncated, info

    @torch.no_grad()
    def predict(self, obs: Any) -> Any:
        """The policy's action for one observation (numpy in, env action out)."""
        out = self.policy(torch.as_tensor(np.asarray(obs, dtype=np.float32).reshape(1, -1)))[0]
        if self._codec.discrete:
            return int(out.argmax()) + self._codec.start
        return self._codec.to_env(self._codec.decode(out).numpy())

    def close(self) -> None:
        """Close the feedback source and the env."""
        self._source.close()
        super().close()

    def _label(self, action: Any, h: np.ndarray) -> Any:
        """The corrected action ``clip(a + h * e)`` (Discrete: the neighbouring action)."""
        if self._codec.discrete:
            first, last = self._codec.start, self._codec.start + self._codec.n - 1
            return int(np.clip(int(action) + int(h[0]), first, last))
        raw = self._codec.to_raw(action) + h * self._error
        return self._codec.to_env(
            np.clip(raw, self._codec.low, self._codec.high).astype(np.float32)
        )

    def _learn(self, label: np.ndarray) -> None:
        self.demonstrations.add(self._flat, label)
        stats = self._stats
        stats["loss"] += self._learner.step(self._flat[None], label[None])
        stats["loss"] += self._learner.batch_step(self.demonstrations, self._rng)
        stats["updates"] += 2
        stats["feedback_steps"] += 1

    def _count(self, reward: float, corrected: bool) -> None:
        self.total_steps += 1
        stats = self._stats
        stats["steps"] += 1
        stats["return"] += reward
        if self.total_steps % self.config["t_update"] == 0 and len(self.demonstrations):
            stats["loss"] += self._learner.batch_step(self.demonstrations, self._rng)
            stats["updates"] += 1

    def _end_episode(self) -> None:
        self._open = False
        stats = self._stats
        loss = stats["loss"] / stats["updates"] if stats["updates"] else float("nan")
        self.last_episode = episode_summary(self.episodes, stats, loss, len(self.demonstrations))
        self.episodes += 1

    def _fit_normaliser(self) -> None:
        seed = self.config["seed"] + 1_000_003
        obs, _ = self.env.reset(seed=seed)
        rows = [np.asarray(obs, dtype=np.float32).reshape(-1)]
        for _ in range(self.config["n_normalisation_steps"]):
            obs, _, terminated, truncated, _ = self.env.step(self._codec.random(self._rng))
            rows.append(np.asarray(obs, dtype=np.float32).reshape(-1))
            if terminated or truncated:
                obs, _ = self.env.reset()
        self.policy.normaliser.fit(np.stack(rows))
        self.normalised = True


def _error_constant(value: Any, k: int) -> np.ndarray:
    arr = (
        np.broadcast_to(np.asarray(value, dtype=np.float32), (k,))
        if np.ndim(value) == 0
        else np.asarray(value, dtype=np.float32)
    )
    if arr.shape != (k,) or not np.all(np.isfinite(arr)) or not np.all(arr > 0):
        raise ValueError(
            f"error_constant must be a positive number or {k} positive numbers (one per "
            f"action dimension), got {value!r}"
        )
    return arr.copy()


def episode_summary(
    episode: int, stats: dict[str, Any], policy_loss: float, demonstrations: int
) -> dict[str, Any]:
    """``last_episode`` of a wrapper without an FDM, from its per-episode counters."""
    return {
        "episode": episode,
        "return": stats["return"],
        "steps": stats["steps"],
        "feedback_steps": stats["feedback_steps"],
        "feedback_rate": stats["feedback_steps"] / max(stats["steps"], 1),
        "policy_loss": policy_loss,
        "fdm_loss": float("nan"),
        "demonstrations": demonstrations,
        "skipped_nonfinite": 0,
    }
