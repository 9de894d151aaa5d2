"""GAIL: PPO (stable-baselines3) against a discriminator of expert and generator (s, a).

The discriminator ``D(s, a)`` is an MLP with the hidden sizes of the task's TIPS forward
dynamics model (``fdm_hidden``: it reads the same input, a standardised state and an
encoded action: one-hot for Discrete, scaled to ``[-1, 1]`` for Box). It outputs a
logit ``l``; ``D = sigmoid(l)`` is the probability that the pair is the expert's. It is
trained with binary cross-entropy, expert pairs (from the successful demonstration
episodes) labelled 1 and the generator's pairs 0, once per PPO rollout.

How the discriminator's reward reaches PPO: a ``VecEnvWrapper`` between the envs and
PPO replaces each step's env reward by the reward of the current discriminator on the
pair ``(s_t, a_t)`` just executed, so PPO's rollout buffer stores discriminator rewards
from the start: SB3's own bootstrap of time-limit truncations (``reward += gamma V``)
and its returns and advantages (GAE) are all computed from them, and nothing needs to
be recomputed after the fact. The env reward is kept in ``info["env_reward"]`` and the
``Monitor`` under the wrapper still reports env returns (``info["episode"]``) for the log.
At the end of every rollout (after SB3 has computed the advantages, before PPO's
update) a callback reads ``model.rollout_buffer`` and updates the discriminator, so the
rewards of rollout ``k`` come from the discriminator trained on rollouts ``< k``.

The generator's reward, per task (``GAIL_SETTINGS``):

- ``"positive"``: ``-log(1 - D) = softplus(l) > 0``. Every step earns something, so the
  generator is drawn to long episodes: on CartPole an episode ends only by failing or at
  the time limit, so that bias points the way the task does. On LunarLander it was also
  the better choice (measured, seed 0, 250 000 steps: normalised return 0.78 against 0.23
  for ``"logit"``, whose negative rewards taught the lander to fall and crash early).
- ``"logit"``: ``log D - log(1 - D) = l``, the density-ratio estimate, with no sign bias
  toward long or short episodes; used on Reacher, whose episodes have a fixed length.

Observations: PPO sees raw observations (no ``VecNormalize``: one less set of
statistics to save with the policy and to apply at evaluation, and PPO learns these
three tasks without it). The discriminator standardises its input with the expert
observations' mean and standard deviation, fixed before training.

stable-baselines3 is an optional dependency: ``pip install 'tips_gym[baselines]'``.
"""

from __future__ import annotations

import io
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch
from torch import nn

from tips_gym.baselines.bc import (
    Demonstrations,
    _check_int,
    _csv_log,
    _evaluate,
    _prepare,
    _space_from_spec,
    successful_pairs,
)
from tips_gym.core import atomic
from tips_gym.core.actions import ActionCodec, make_codec
from tips_gym.core.checkpoint import load_checkpoint, save_checkpoint
from tips_gym.core.models import Normaliser, mlp
from tips_gym.core.observations import sb3_predict
from tips_gym.core.progress import bar as progress_bar
from tips_gym.tasks import registry as presets

if TYPE_CHECKING:
    from stable_baselines3 import PPO

__all__ = [
    "GAIL_SETTINGS",
    "REWARDS",
    "Discriminator",
    "GAILResult",
    "gail_reward",
    "load_discriminator",
    "load_gail_policy",
    "train_gail",
]

REWARDS = ("positive", "logit")

#: Per task: the default budget, the generator's reward and PPO's settings.
#:
#: Budgets: SB3 PPO measured here on one core (torch 1 thread, 2-core machine shared
#: with other work), with the discriminator reward and its updates, at about
#: 4000 (CartPole, 8 envs), 1400 (Reacher, 4 envs) and 1600-2900 (LunarLander, 4 envs)
#: steps/s (plain PPO with 1 env and SB3 defaults: 1000, 970, 860); a budget keeps one
#: run with its evaluation within about 3 minutes (measured: 36 s, 108 s, 161 s). The
#: CartPole and Reacher budgets already reach the expert's return (seed 0). PPO
#: settings follow common tuned values for these tasks (shorter rollouts and more
#: envs for CartPole, gamma 0.999 and an entropy bonus for the lander).
GAIL_SETTINGS: dict[str, dict[str, Any]] = {
    "CartPole-v1": {
        "total_timesteps": 150_000,
        "reward": "positive",
        "n_envs": 8,
        "ppo": {
            "n_steps": 128,
            "batch_size": 256,
            "n_epochs": 10,
            "gamma": 0.98,
            "gae_lambda": 0.8,
            "learning_rate": 1e-3,
            "ent_coef": 0.0,
        },
    },
    "TIPS/ReacherFixedTarget-v0": {
        "total_timesteps": 150_000,
        "reward": "logit",
        "n_envs": 4,
        "ppo": {
            "n_steps": 512,
            "batch_size": 64,
            "n_epochs": 10,
            "gamma": 0.9,
            "gae_lambda": 0.95,
            "learning_rate": 3e-4,
            "ent_coef": 0.0,
        },
    },
    "LunarLanderContinuous-v3": {
        "total_timesteps": 250_000,
        "reward": "positive",
        "n_envs": 4,
        "ppo": {
            "n_steps": 1024,
            "batch_size": 64,
            "n_epochs": 4,
            "gamma": 0.999,
            "gae_lambda": 0.98,
            "learning_rate": 3e-4,
            "ent_coef": 0.01,
        },
    },
}

#: Settings for a task with a preset but no entry above.
_FALLBACK: dict[str, Any] = {"total_timesteps": 100_000, "reward": "logit", "n_envs": 4, "ppo": {}}

TRAINING_FIELDS = [
    "timesteps", "disc_loss", "expert_accuracy", "generator_accuracy", "env_return_mean",
    "episodes", "disc_reward_mean",
]  # fmt: skip
GAIL_FORMAT = "tips_gym.gail.discriminator"
_LOGIT_LIMIT = 10.0


def _require_sb3() -> Any:
    try:
        import stable_baselines3
    except ImportError as exc:
        raise ImportError(
            "GAIL needs stable-baselines3 (PPO is its generator): pip install 'tips_gym[baselines]'"
        ) from exc
    return stable_baselines3


# ---------------------------------------------------------------------- discriminator
def gail_reward(logits: torch.Tensor, kind: str) -> torch.Tensor:
    """The generator's reward from discriminator logits ``l`` (``D = sigmoid(l)``).

    ``"positive"``: ``-log(1 - D) = softplus(l)``; ``"logit"``: ``log D - log(1 - D) = l``.
    Logits are clipped to ``[-10, 10]`` first.
    """
    logits = logits.clamp(-_LOGIT_LIMIT, _LOGIT_LIMIT)
    if kind == "positive":
        return nn.functional.softplus(logits)
    if kind == "logit":
        return logits
    raise ValueError(f"reward must be one of {list(REWARDS)}, got {kind!r}")


class Discriminator(nn.Module):
    """``D(s, a)``: the logit that a pair is the expert's.

    Args:
        obs_dim: Flat observation size.
        codec: The task's action codec (one-hot or ``[-1, 1]`` encoding).
        hidden: Hidden layer sizes.
        reward: The generator's reward (see :func:`gail_reward`).

    """

    def __init__(
        self, obs_dim: int, codec: ActionCodec, hidden: Any = (64, 64), reward: str = "logit"
    ) -> None:
        super().__init__()
        if reward not in REWARDS:
            raise ValueError(f"reward must be one of {list(REWARDS)}, got {reward!r}")
        self.config: dict[str, Any] = {
            "obs_dim": int(obs_dim),
            "hidden": [int(h) for h in hidden],
            "reward": reward,
        }
        self.codec = codec
        self.reward_kind = reward
        self.net = mlp(obs_dim + codec.encoded_dim, 1, hidden)
        self.normaliser = Normaliser(obs_dim)

    def encode(self, raw_actions: torch.Tensor) -> torch.Tensor:
        """Raw actions ``(n, raw_dim)`` to the network's input (Box: clipped to the box)."""
        raw = raw_actions.reshape(len(raw_actions), self.codec.raw_dim).float()
        if self.codec.discrete:
            return self.codec.encode(raw)
        return self.codec.encode(raw).clamp(-1.0, 1.0)

    def forward(self, obs: torch.Tensor, raw_actions: torch.Tensor) -> torch.Tensor:
        """Logits ``(n,)`` for raw observations and raw actions."""
        x = torch.cat([self.normaliser(obs.float()), self.encode(raw_actions)], dim=-1)
        return self.net(x)[:, 0]

    def loss(
        self,
        expert: tuple[torch.Tensor, torch.Tensor],
        generator: tuple[torch.Tensor, torch.Tensor],
    ) -> torch.Tensor:
        """Binary cross-entropy: expert pairs labelled 1, generator pairs 0."""
        e, g = self(*expert), self(*generator)
        bce = nn.functional.binary_cross_entropy_with_logits
        return (bce(e, torch.ones_like(e)) + bce(g, torch.zeros_like(g))) / 2

    @torch.no_grad()
    def reward(self, obs: np.ndarray, raw_actions: np.ndarray) -> np.ndarray:
        """The generator's reward for a batch of pairs (numpy in and out, float32)."""
        logits = self(torch.as_tensor(np.asarray(obs)), torch.as_tensor(np.asarray(raw_actions)))
        return gail_reward(logits, self.reward_kind).numpy().astype(np.float32)

    @torch.no_grad()
    def probability(self, obs: np.ndarray, raw_actions: np.ndarray) -> np.ndarray:
        """``D(s, a)``, the probability that each pair is the expert's."""
        logits = self(torch.as_tensor(np.asarray(obs)), torch.as_tensor(np.asarray(raw_actions)))
        return torch.sigmoid(logits).numpy()


class DiscriminatorTrainer:
    """Adam on the discriminator, a few epochs over each rollout against expert pairs."""

    def __init__(
        self,
        discriminator: Discriminator,
        demos: Demonstrations,
        *,
        learning_rate: float = 1e-3,
        batch_size: int = 256,
        epochs: int = 2,
        seed: int = 0,
    ) -> None:
        self.discriminator = discriminator
        self.expert_obs = torch.as_tensor(demos.observations)
        self.expert_actions = torch.as_tensor(demos.actions)
        self.batch_size, self.epochs = batch_size, epochs
        self.optimizer = torch.optim.Adam(discriminator.parameters(), lr=learning_rate)
        self.rng = np.random.default_rng(seed)

    def _expert(self, n: int) -> tuple[torch.Tensor, torch.Tensor]:
        rows = torch.as_tensor(self.rng.integers(len(self.expert_obs), size=n))
        return self.expert_obs[rows], self.expert_actions[rows]

    @torch.no_grad()
    def accuracy(self, obs: torch.Tensor, actions: torch.Tensor) -> tuple[float, float]:
        """Share of expert pairs with ``D > 0.5`` and of these generator pairs with ``D < 0.5``."""
        e_obs, e_act = self._expert(len(obs))
        expert = float((self.discriminator(e_obs, e_act) > 0).float().mean())
        generator = float((self.discriminator(obs, actions) < 0).float().mean())
        return expert, generator

    def update(self, obs: np.ndarray, actions: np.ndarray) -> dict[str, float]:
        """Train on one rollout's generator pairs; returns loss and accuracies (before)."""
        g_obs, g_act = torch.as_tensor(obs).float(), torch.as_tensor(actions).float()
        expert_acc, generator_acc = self.accuracy(g_obs, g_act)
        losses = []
        for _ in range(self.epochs):
            order = torch.as_tensor(self.rng.permutation(len(g_obs)))
            for start in range(0, len(order), self.batch_size):
                rows = order[start : start + self.batch_size]
                loss = self.discriminator.loss(self._expert(len(rows)), (g_obs[rows], g_act[rows]))
                self.optimizer.zero_grad(set_to_none=True)
                loss.backward()
                self.optimizer.step()
                losses.append(float(loss.detach()))
        return {
            "disc_loss": float(np.mean(losses)),
            "expert_accuracy": expert_acc,
            "generator_accuracy": generator_acc,
        }


# ---------------------------------------------------------------------- SB3 glue
def _make_reward_wrapper(venv: Any, discriminator: Discriminator) -> Any:
    """``venv`` with its rewards replaced by ``discriminator``'s (SB3 ``VecEnvWrapper``)."""
    from stable_baselines3.common.vec_env import VecEnvWrapper

    class DiscriminatorReward(VecEnvWrapper):
        """Rewards from the discriminator on (observation before the step, action)."""

        def __init__(self, venv: Any) -> None:
            super().__init__(venv)
            self.discriminator = discriminator
            self._obs: Any = None
            self._actions: np.ndarray | None = None

        def reset(self) -> Any:
            self._obs = self.venv.reset()
            return self._obs

        def step_async(self, actions: np.ndarray) -> None:
            self._actions = np.asarray(actions)
            self.venv.step_async(actions)

        def step_wait(self) -> Any:
            obs, env_rewards, dones, infos = self.venv.step_wait()
            assert self._obs is not None and self._actions is not None
            rewards = self.discriminator.reward(self._obs, self._actions)
            for info, env_reward in zip(infos, env_rewards, strict=True):
                info["env_reward"] = float(env_reward)
            self._obs = obs  # after an auto-reset: the next episode's first observation
            return obs, rewards, dones, infos

    return DiscriminatorReward(venv)


def _make_callback(
    trainer: DiscriminatorTrainer, log: Any, total: int, progress: bool, description: str
) -> Any:
    from stable_baselines3.common.callbacks import BaseCallback

    codec = trainer.discriminator.codec

    class GAILCallback(BaseCallback):
        """Updates the discriminator on each finished rollout and logs the round."""

        def __init__(self) -> None:
            super().__init__()
            self.history: list[dict[str, float]] = []
            self._returns: list[float] = []
            self._bar: Any = None

        def _on_training_start(self) -> None:
            self._bar = progress_bar(total=total, desc=description, unit="step", enabled=progress)

        def _on_step(self) -> bool:
            for info in self.locals["infos"]:
                if "episode" in info:
                    self._returns.append(float(info["episode"]["r"]))
            if self._bar is not None:  # PPO may run past the budget to finish a rollout
                self._bar.update(min(self.training_env.num_envs, total - self._bar.n))
            return True

        def _on_rollout_end(self) -> None:
            buffer: Any = getattr(self.model, "rollout_buffer")  # noqa: B009  (PPO's)
            obs = buffer.observations.reshape(-1, *buffer.obs_shape)
            actions = buffer.actions.reshape(len(obs), -1)
            if not codec.discrete:  # the env executed the clipped action
                actions = np.clip(actions, codec.low, codec.high)
            row: dict[str, float] = {
                "timesteps": self.num_timesteps,
                **trainer.update(obs.reshape(len(obs), -1), actions),
                "env_return_mean": float(np.mean(self._returns)) if self._returns else math.nan,
                "episodes": len(self._returns),
                "disc_reward_mean": float(buffer.rewards.mean()),
            }
            self._returns = []
            self.history.append(row)
            log(row)
            for key, value in row.items():  # beside PPO's own: TensorBoard when it logs there
                if key != "timesteps":
                    self.logger.record(f"gail/{key}", value)
            if self._bar is not None:
                self._bar.set_postfix(
                    D_loss=f"{row['disc_loss']:.3f}", env_return=f"{row['env_return_mean']:.1f}"
                )

        def _on_training_end(self) -> None:
            if self._bar is not None:
                self._bar.close()

    return GAILCallback()


def build_gail(
    demos: Demonstrations, env_id: str, *, seed: int = 0, reward: str | None = None
) -> tuple[PPO, Discriminator, DiscriminatorTrainer, dict[str, Any]]:
    """PPO on reward-wrapped envs of ``env_id``, the discriminator and its trainer.

    Returns ``(model, discriminator, trainer, settings)``; :func:`train_gail` uses it, and
    it lets a test drive ``model.learn`` itself.
    """
    sb3 = _require_sb3()
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.logger import Logger

    preset = presets.get(env_id)
    settings = GAIL_SETTINGS.get(env_id, _FALLBACK)
    kind = reward or settings["reward"]
    table = preset.wrapper
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        discriminator = Discriminator(
            demos.observations.shape[1], demos.codec, table["fdm_hidden"], kind
        )
    discriminator.normaliser.fit(demos.observations)
    trainer = DiscriminatorTrainer(discriminator, demos, seed=seed)
    venv = make_vec_env(lambda: preset.make_env(), n_envs=settings["n_envs"], seed=seed)
    venv = _make_reward_wrapper(venv, discriminator)
    # The actor has the TIPS policy's hidden sizes; the critic SB3's default.
    policy_kwargs = {"net_arch": {"pi": list(table["policy_hidden"]), "vf": [64, 64]}}
    model = sb3.PPO(
        "MlpPolicy", venv, seed=seed, device="cpu", verbose=0, policy_kwargs=policy_kwargs,
        **settings["ppo"],
    )  # fmt: skip
    # A logger with no outputs: SB3's own default makes an SB3-<date> folder in the
    # system temp folder at every learn(); training.csv is this module's log.
    model.set_logger(Logger(folder=None, output_formats=[]))
    return model, discriminator, trainer, {**settings, "reward": kind}


def _tensorboard_logger(log_dir: str | os.PathLike[str], name: str) -> Any:
    """SB3's logger into ``log_dir/<name>_<n>`` (TensorBoard only: nothing on stdout)."""
    from stable_baselines3.common.utils import configure_logger

    try:
        return configure_logger(0, str(log_dir), name, reset_num_timesteps=True)
    except ImportError as exc:  # SB3 names no package to install
        raise ImportError(
            "tensorboard= needs the tensorboard package: pip install 'tips_gym[tensorboard]'"
        ) from exc


# ---------------------------------------------------------------------- the run
class GAILPolicy:
    """The generator's deterministic policy: ``policy(obs)`` is the env action."""

    def __init__(self, model: Any, discrete: bool) -> None:
        self.model = model
        self.discrete = discrete

    def __call__(self, obs: Any) -> Any:
        """The action for one observation (the mode of PPO's distribution)."""
        action, _ = self.model.predict(np.asarray(obs), deterministic=True)
        return int(action) if self.discrete else np.asarray(action)

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[Any, Any]:
        """Stable-Baselines3's ``predict``: ``(action, state)`` for one observation or a batch.

        The action is always the mode of PPO's distribution (``deterministic`` aside).
        """
        return sb3_predict(self, self.model.observation_space, observation, state)


def load_gail_policy(path: str | os.PathLike[str]) -> GAILPolicy:
    """Load the generator written by :func:`train_gail` (``policy.zip`` or the folder)."""
    sb3 = _require_sb3()
    path = Path(path)
    model = sb3.PPO.load(path / "policy.zip" if path.is_dir() else path, device="cpu")
    from gymnasium import spaces

    return GAILPolicy(model, isinstance(model.action_space, spaces.Discrete))


@dataclass
class GAILResult:
    """What :func:`train_gail` returns.

    Attributes:
        policy: The generator (deterministic ``predict``).
        discriminator: The trained discriminator.
        result: The summary also written to ``result.json``.
        history: One row per PPO rollout (the ``training.csv`` columns).
        out: The output folder, if one was given.

    """

    policy: GAILPolicy
    discriminator: Discriminator
    result: dict[str, Any]
    history: list[dict[str, float]]
    out: Path | None = None

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[Any, Any]:
        """The generator's deterministic ``(action, state)`` (:meth:`GAILPolicy.predict`)."""
        return self.policy.predict(observation, state, episode_start, deterministic)


def train_gail(
    dataset: Any,
    env_id: str,
    *,
    seed: int = 0,
    out: str | os.PathLike[str] | None = None,
    total_timesteps: int | None = None,
    success_threshold: float = 0.4,
    eval_episodes: int = 10,
    progress: bool = True,
    reward: str | None = None,
    tensorboard: str | os.PathLike[str] | None = None,
) -> GAILResult:
    """Imitate the successful episodes of a Minari ``dataset`` with GAIL (PPO generator).

    Args:
        dataset: A ``minari.MinariDataset``, a dataset id or a dataset folder.
        env_id: The task (an id with a preset).
        seed: Seeds PPO, its envs, the discriminator and the evaluation (episodes seeded
            from ``10_000 + seed``).
        out: A folder for ``policy.zip`` (SB3), ``discriminator.pt``, ``training.csv``
            (one row per rollout, flushed as written) and ``result.json``.
        total_timesteps: Env steps of PPO; default the task's ``GAIL_SETTINGS`` budget.
        success_threshold: Episodes with a lower normalised return are left out.
        eval_episodes: Episodes of the deterministic policy at the end (0: none).
        progress: Show a progress bar.
        reward: ``"positive"`` or ``"logit"`` (see the module); default per task.
        tensorboard: A folder for TensorBoard: PPO's own scalars (``rollout/``,
            ``train/``) and the discriminator's round (``gail/``) go into its subfolder
            ``<name>_<n>``, Stable-Baselines3's convention (``name``: ``out``'s folder
            name, else ``gail``); needs the ``tensorboard`` package.

    Raises:
        ImportError: Without stable-baselines3, or ``tensorboard`` without its package.

    """
    started = time.perf_counter()
    _require_sb3()
    _check_int("eval_episodes", eval_episodes, 0)
    demos = successful_pairs(dataset, env_id, success_threshold=success_threshold)
    preset = presets.get(env_id)
    model, discriminator, trainer, settings = build_gail(demos, env_id, seed=seed, reward=reward)
    budget = settings["total_timesteps"] if total_timesteps is None else total_timesteps
    _check_int("total_timesteps", budget, 1)
    folder = _prepare(out)
    if tensorboard is not None:
        model.set_logger(_tensorboard_logger(tensorboard, folder.name if folder else "gail"))
    with _csv_log(folder, TRAINING_FIELDS) as log:
        callback = _make_callback(trainer, log, budget, progress, f"GAIL {env_id}")
        model.learn(total_timesteps=budget, callback=callback)
    venv = model.get_env()
    if venv is not None:
        venv.close()
    policy = GAILPolicy(model, demos.codec.discrete)
    if folder is not None:
        buffer = io.BytesIO()
        model.save(buffer)
        atomic.write_bytes(folder / "policy.zip", buffer.getvalue())
        save_checkpoint(
            folder / "discriminator.pt",
            {
                "format": GAIL_FORMAT,
                "config": discriminator.config,
                "state": discriminator.state_dict(),
                "action": demos.codec.spec(),
                "env_id": env_id,
            },
        )
    evaluation = _evaluate(policy, env_id, eval_episodes, seed)
    history = callback.history
    result = {
        "method": "gail",
        "env_id": env_id,
        "seed": seed,
        "episodes_in_dataset": demos.episodes_in_dataset,
        "episodes_used": demos.episodes_used,
        "steps_used": demos.steps,
        "success_threshold": success_threshold,
        "dataset_normalised_returns": [round(x, 4) for x in demos.normalised_returns],
        "total_timesteps": int(model.num_timesteps),
        "requested_timesteps": budget,
        "reward": settings["reward"],
        "n_envs": settings["n_envs"],
        "ppo": settings["ppo"],
        "discriminator_hidden": discriminator.config["hidden"],
        "policy_hidden": list(preset.wrapper["policy_hidden"]),
        "final_expert_accuracy": history[-1]["expert_accuracy"] if history else None,
        "final_generator_accuracy": history[-1]["generator_accuracy"] if history else None,
        **evaluation,
        "eval_normalised_return": (
            preset.normalise(evaluation["eval_return_mean"]) if eval_episodes else None
        ),
        "seconds": round(time.perf_counter() - started, 2),
    }
    if folder is not None:
        atomic.write_json(folder / "result.json", result)
    return GAILResult(policy, discriminator, result, history, folder)


def load_discriminator(path: str | os.PathLike[str]) -> Discriminator:
    """Load the discriminator written by :func:`train_gail` (``discriminator.pt``)."""
    path = Path(path)
    content = load_checkpoint(path / "discriminator.pt" if path.is_dir() else path)
    if content.get("format") != GAIL_FORMAT:
        raise ValueError(f"{path} is not a GAIL discriminator")
    config = content["config"]
    codec = make_codec(_space_from_spec(content["action"]))
    discriminator = Discriminator(config["obs_dim"], codec, config["hidden"], config["reward"])
    discriminator.load_state_dict(content["state"])
    return discriminator
