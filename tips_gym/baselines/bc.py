"""Behavioural cloning from the successful episodes of a Minari demonstration dataset.

The cloned policy is the TIPS policy of the task (:class:`tips_gym.core.models.Policy`, the
preset's ``policy_hidden``): a Discrete head trained with cross-entropy for CartPole, a
tanh head on actions scaled to ``[-1, 1]`` trained with squared error for Box actions,
on standardised observations, with the preset's learning rate and batch size.

The dataset helpers here (:func:`successful_pairs`) are shared with
:mod:`tips_gym.baselines.gail`.
"""

from __future__ import annotations

import contextlib
import csv
import math
import os
import time
import warnings
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np
import torch

from tips_gym.core import atomic
from tips_gym.core.actions import ActionCodec, make_codec
from tips_gym.core.checkpoint import load_checkpoint, save_checkpoint
from tips_gym.core.learners import PolicyLearner
from tips_gym.core.models import Policy
from tips_gym.core.observations import sb3_predict
from tips_gym.core.progress import bar as progress_bar
from tips_gym.data.demonstrations import load_demonstrations
from tips_gym.tasks import registry as presets
from tips_gym.tasks.evaluation import evaluate_policy

if TYPE_CHECKING:
    from minari import EpisodeData, MinariDataset

__all__ = [
    "BCPolicy",
    "BCResult",
    "Demonstrations",
    "load_bc_policy",
    "open_dataset",
    "successful_episodes",
    "successful_pairs",
    "train_bc",
]

#: The result.json keys every baseline writes.
RESULT_KEYS = (
    "method", "env_id", "seed", "episodes_in_dataset", "episodes_used", "steps_used",
    "eval_returns", "eval_return_mean", "eval_normalised_return", "seconds",
)  # fmt: skip

BC_FORMAT = "tips_gym.bc"
TRAINING_FIELDS = ["epoch", "train_loss", "val_loss"]


# ---------------------------------------------------------------------- datasets
def open_dataset(dataset: Any) -> Any:
    """A :class:`minari.MinariDataset` from a dataset, a dataset id or a dataset folder.

    Args:
        dataset: A ``MinariDataset``; a dataset id such as ``"tips/cartpole-teleop-v0"``
            (looked up under ``MINARI_DATASETS_PATH``, default ``~/.minari/datasets``); or
            the path of a dataset folder (the one holding ``data/``, or ``data/`` itself).
            Ids and folders are opened by :func:`tips_gym.data.demonstrations.load_demonstrations`.

    Raises:
        TypeError: For any other kind of argument.
        ValueError: When the id or the folder holds no Minari dataset.

    """
    import minari

    if isinstance(dataset, minari.MinariDataset):
        return dataset
    if not isinstance(dataset, str | os.PathLike):
        raise TypeError(
            "dataset must be a minari.MinariDataset, a dataset id (str) or the path of a "
            f"dataset folder, got {type(dataset).__name__}"
        )
    try:
        return load_demonstrations(dataset)
    except (FileNotFoundError, ValueError) as exc:
        raise ValueError(
            f"{os.fspath(dataset)!r} is neither a Minari dataset folder nor the id of a dataset "
            f"under MINARI_DATASETS_PATH ({exc})"
        ) from None


@dataclass
class Demonstrations:
    """The (s, a) pairs of the episodes that pass the success filter.

    Attributes:
        observations: ``(n, obs_dim)`` float32, the state each action was taken in.
        actions: ``(n, raw_dim)`` float32 raw actions (a Discrete action as its index).
        episodes_in_dataset: Episodes in the dataset.
        episodes_used: Episodes that passed the filter.
        normalised_returns: Every episode's normalised return, in dataset order.
        episode_ids: The ids of the episodes used.
        codec: The task's action codec (its action space).

    """

    observations: np.ndarray
    actions: np.ndarray
    episodes_in_dataset: int
    episodes_used: int
    normalised_returns: list[float]
    episode_ids: list[int]
    codec: ActionCodec = field(repr=False)

    @property
    def steps(self) -> int:
        """Pairs used."""
        return len(self.observations)


def successful_pairs(
    dataset: Any, env_id: str, *, success_threshold: float = 0.4
) -> Demonstrations:
    """Read the (s, a) pairs of the successful episodes of ``dataset`` for ``env_id``.

    An episode is successful when its return, normalised by the task's preset
    (:meth:`tips_gym.presets.Preset.normalise`), is at least ``success_threshold``.

    Raises:
        ValueError: When no episode qualifies (the message gives the number of episodes
            and the best normalised return), or the dataset's spaces do not fit the env.

    """
    ds = open_dataset(dataset)
    preset = presets.get(env_id)
    env = preset.make_env()
    try:
        action_space, observation_space = env.action_space, env.observation_space
    finally:
        env.close()
    if not isinstance(observation_space, gym.spaces.Box):
        raise ValueError(f"{env_id} has {observation_space} observations; only Box is supported")
    codec = make_codec(action_space)
    _check_spaces(ds, env_id, action_space, observation_space)
    obs_dim = int(np.prod(observation_space.shape))
    observations, actions, normalised, used = [], [], [], []
    for episode in ds.iterate_episodes():
        score = preset.normalise(float(np.sum(episode.rewards)))
        normalised.append(score)
        if not score >= success_threshold:
            continue
        n = len(episode.actions)
        obs = np.asarray(episode.observations, dtype=np.float32).reshape(n + 1, obs_dim)
        observations.append(obs[:n])
        actions.append(np.asarray(episode.actions, dtype=np.float32).reshape(n, codec.raw_dim))
        used.append(int(episode.id))
    if not used:
        best = max(normalised) if normalised else float("nan")
        raise ValueError(
            f"no episode of the dataset reaches a normalised return of {success_threshold} "
            f"(episodes: {len(normalised)}, best normalised return: {best:.3f}; the range "
            f"{preset.return_range} maps to 0..1); lower success_threshold or record better "
            "demonstrations"
        )
    return Demonstrations(
        observations=np.concatenate(observations),
        actions=np.concatenate(actions),
        episodes_in_dataset=len(normalised),
        episodes_used=len(used),
        normalised_returns=normalised,
        episode_ids=used,
        codec=codec,
    )


def _check_spaces(ds: Any, env_id: str, action_space: Any, observation_space: Any) -> None:
    spec = getattr(ds.spec, "env_spec", None)
    if spec is not None and spec.id != env_id:
        warnings.warn(
            f"the dataset was recorded on {spec.id!r}, not {env_id!r}; using it for {env_id!r}",
            stacklevel=3,
        )
    recorded = ds.action_space
    same_kind = type(recorded) is type(action_space)
    if isinstance(action_space, gym.spaces.Discrete):
        fits = same_kind and int(recorded.n) == int(action_space.n)
    else:
        fits = same_kind and recorded.shape == action_space.shape
    if not fits:
        raise ValueError(
            f"the dataset's action space {recorded} does not fit {env_id}'s {action_space}"
        )
    if tuple(getattr(ds.observation_space, "shape", ()) or ()) != observation_space.shape:
        raise ValueError(
            f"the dataset's observation space {ds.observation_space} does not fit "
            f"{env_id}'s {observation_space}"
        )


# ---------------------------------------------------------------------- the policy
class BCPolicy:
    """A cloned policy: the TIPS policy network and its action codec.

    Example:
        >>> import gymnasium as gym
        >>> policy = BCPolicy.build(gym.spaces.Box(-1, 1, (4,)), gym.spaces.Discrete(2), (16, 16))
        >>> policy.predict([0.0, 0.0, 0.0, 0.0])[0] in (0, 1)
        True

    """

    def __init__(self, policy: Policy, codec: ActionCodec) -> None:
        self.policy = policy
        self.codec = codec

    @classmethod
    def build(cls, observation_space: Any, action_space: Any, hidden: Any) -> BCPolicy:
        """A fresh policy for the spaces, with hidden layer sizes ``hidden``."""
        codec = make_codec(action_space)
        out = codec.n if codec.discrete else codec.encoded_dim
        obs_dim = int(np.prod(observation_space.shape))
        return cls(Policy(obs_dim, out, hidden, discrete=codec.discrete), codec)

    @torch.no_grad()
    def __call__(self, obs: Any) -> Any:
        """The action for one observation (numpy in, env action out)."""
        flat = torch.as_tensor(np.asarray(obs, dtype=np.float32).reshape(1, -1))
        out = self.policy(flat)[0]
        if self.codec.discrete:
            return int(out.argmax()) + self.codec.start
        return self.codec.to_env(self.codec.decode(out).numpy())

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[Any, Any]:
        """Stable-Baselines3's ``predict``: ``(action, state)`` for one observation or a batch.

        See :meth:`tips_gym.TIPSWrapper.predict`; the observation is checked against
        a ``Box`` of the policy's input size.
        """
        space = gym.spaces.Box(-np.inf, np.inf, (self.policy.config["obs_dim"],), np.float32)
        return sb3_predict(self, space, observation, state)

    def save(self, path: str | os.PathLike[str], **extra: Any) -> Path:
        """Write the policy atomically (a :func:`tips_gym.core.checkpoint.save_checkpoint`)."""
        return save_checkpoint(
            path,
            {
                "format": BC_FORMAT,
                "policy": {"config": self.policy.config, "state": self.policy.state_dict()},
                "action": self.codec.spec(),
                **extra,
            },
        )


def load_bc_policy(path: str | os.PathLike[str]) -> BCPolicy:
    """Load a policy written by :func:`train_bc` (``policy.pt``, or the run folder)."""
    path = Path(path)
    content = load_checkpoint(path / "policy.pt" if path.is_dir() else path)
    if content.get("format") != BC_FORMAT:
        raise ValueError(f"{path} is not a behavioural-cloning policy")
    policy = Policy(**content["policy"]["config"])
    policy.load_state_dict(content["policy"]["state"])
    policy.eval()
    return BCPolicy(policy, make_codec(_space_from_spec(content["action"])))


def _space_from_spec(spec: dict[str, Any]) -> Any:
    if spec["type"] == "Discrete":
        return gym.spaces.Discrete(int(spec["n"]), start=int(spec["start"]))
    low, high = (np.asarray(b, dtype=np.float32).reshape(spec["shape"]) for b in spec["bounds"])
    return gym.spaces.Box(low, high, dtype=np.float32)


# ---------------------------------------------------------------------- training
@dataclass
class BCResult:
    """What :func:`train_bc` returns.

    Attributes:
        policy: The cloned policy (the epoch with the lowest validation loss).
        result: The summary also written to ``result.json``.
        history: One row per epoch: ``epoch``, ``train_loss``, ``val_loss``.
        out: The output folder, if one was given.

    """

    policy: BCPolicy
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
        """The cloned policy's ``(action, state)`` (:meth:`BCPolicy.predict`)."""
        return self.policy.predict(observation, state, episode_start, deterministic)


def train_bc(
    dataset: Any,
    env_id: str,
    *,
    seed: int = 0,
    out: str | os.PathLike[str] | None = None,
    success_threshold: float = 0.4,
    max_epochs: int = 200,
    patience: int = 10,
    val_fraction: float = 0.1,
    eval_episodes: int = 10,
    progress: bool = True,
) -> BCResult:
    """Clone the successful episodes of a Minari ``dataset`` into the TIPS policy of ``env_id``.

    Training runs Adam (the preset's learning rate) on shuffled batches (the preset's
    batch size) of a random ``1 - val_fraction`` of the pairs, one epoch at a time, and
    keeps the weights of the epoch with the lowest loss on the other pairs; it stops
    after ``patience`` epochs without improvement or after ``max_epochs``.

    Args:
        dataset: A ``minari.MinariDataset``, a dataset id or a dataset folder.
        env_id: The task (an id with a preset: it gives network sizes and return range).
        seed: Seeds the split, the batches, the initial weights and the evaluation
            (episodes seeded from ``10_000 + seed``).
        out: A folder for ``policy.pt``, ``training.csv`` and ``result.json``.
        success_threshold: Episodes with a lower normalised return are left out.
        max_epochs: The cap on epochs.
        patience: Epochs without a better validation loss before stopping.
        val_fraction: The share of pairs held out for validation.
        eval_episodes: Episodes of the policy alone at the end (0: no evaluation).
        progress: Show a progress bar.

    """
    started = time.perf_counter()
    _check_int("max_epochs", max_epochs, 1)
    _check_int("patience", patience, 1)
    _check_int("eval_episodes", eval_episodes, 0)
    if not 0.0 < val_fraction < 1.0:
        raise ValueError(f"val_fraction must be in (0, 1), got {val_fraction!r}")
    demos = successful_pairs(dataset, env_id, success_threshold=success_threshold)
    preset = presets.get(env_id)
    table = preset.wrapper
    folder = _prepare(out)
    rng = np.random.default_rng(seed)
    order = rng.permutation(demos.steps)
    n_val = max(1, round(val_fraction * demos.steps)) if demos.steps > 1 else 0
    val, train = order[:n_val], order[n_val:]
    env = preset.make_env()
    try:
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            bc = BCPolicy.build(env.observation_space, env.action_space, table["policy_hidden"])
    finally:
        env.close()
    bc.policy.normaliser.fit(demos.observations[train])
    learner = PolicyLearner(bc.policy, bc.codec, table["learning_rate"], table["batch_size"])
    obs = torch.as_tensor(demos.observations)
    targets = learner.targets(demos.actions)
    history: list[dict[str, float]] = []
    best_loss, best_state, since_best = math.inf, _copy_state(bc.policy), 0
    batch = int(table["batch_size"])
    with _csv_log(folder, TRAINING_FIELDS) as log:
        bar = progress_bar(
            range(1, max_epochs + 1), desc=f"BC {env_id}", unit="epoch", enabled=progress
        )
        for epoch in bar:
            shuffled = train[rng.permutation(len(train))]
            train_loss = _train_epoch(bc.policy, learner, obs, targets, shuffled, batch)
            val_loss = _eval_loss(bc.policy, obs, targets, val) if n_val else train_loss
            row = {"epoch": epoch, "train_loss": train_loss, "val_loss": val_loss}
            history.append(row)
            log(row)
            bar.set_postfix(train=f"{train_loss:.4f}", val=f"{val_loss:.4f}")
            if val_loss < best_loss - 1e-7:
                best_loss, best_state, since_best = val_loss, _copy_state(bc.policy), 0
            else:
                since_best += 1
                if since_best >= patience:
                    break
        bar.close()
    bc.policy.load_state_dict(best_state)
    bc.policy.eval()
    if folder is not None:
        bc.save(folder / "policy.pt", env_id=env_id, seed=seed)
    evaluation = _evaluate(bc, env_id, eval_episodes, seed)
    result = {
        "method": "bc",
        "env_id": env_id,
        "seed": seed,
        "episodes_in_dataset": demos.episodes_in_dataset,
        "episodes_used": demos.episodes_used,
        "steps_used": demos.steps,
        "success_threshold": success_threshold,
        "dataset_normalised_returns": [round(x, 4) for x in demos.normalised_returns],
        "epochs": len(history),
        "best_epoch": int(min(history, key=lambda r: r["val_loss"])["epoch"]),
        "best_val_loss": best_loss,
        "policy_hidden": list(table["policy_hidden"]),
        "learning_rate": table["learning_rate"],
        "batch_size": batch,
        **evaluation,
        "eval_normalised_return": (
            preset.normalise(evaluation["eval_return_mean"]) if eval_episodes else None
        ),
        "seconds": round(time.perf_counter() - started, 2),
    }
    if folder is not None:
        atomic.write_json(folder / "result.json", result)
    return BCResult(policy=bc, result=result, history=history, out=folder)


def _train_epoch(
    policy: Policy,
    learner: PolicyLearner,
    obs: torch.Tensor,
    targets: torch.Tensor,
    rows: np.ndarray,
    batch: int,
) -> float:
    """One pass over ``rows`` (already shuffled) in batches; the mean loss per pair."""
    policy.train()
    total = 0.0
    for start in range(0, len(rows), batch):
        chunk = torch.as_tensor(rows[start : start + batch])
        loss = policy.loss(obs[chunk], targets[chunk])
        learner.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        learner.optimizer.step()
        total += float(loss.detach()) * len(chunk)
    return total / max(1, len(rows))


@torch.no_grad()
def _eval_loss(policy: Policy, obs: torch.Tensor, targets: torch.Tensor, rows: np.ndarray) -> float:
    policy.eval()
    index = torch.as_tensor(rows)
    return float(policy.loss(obs[index], targets[index]))


def _copy_state(module: torch.nn.Module) -> dict[str, torch.Tensor]:
    return {k: v.detach().clone() for k, v in module.state_dict().items()}


# ---------------------------------------------------------------------- shared helpers
def _evaluate(predict: Any, env_id: str, episodes: int, seed: int) -> dict[str, Any]:
    """``eval_returns`` and ``eval_return_mean`` of the policy alone (seeds 10_000 + seed)."""
    if episodes == 0:
        return {"eval_returns": [], "eval_return_mean": None}
    evaluation = evaluate_policy(predict, env_id, episodes=episodes, seed=10_000 + seed)
    return {
        "eval_returns": evaluation["returns"],
        "eval_return_mean": evaluation["return_mean"],
        "eval_return_std": evaluation["return_std"],
    }


def _prepare(out: str | os.PathLike[str] | None) -> Path | None:
    if out is None:
        return None
    folder = Path(out)
    if (folder / "result.json").exists():
        raise ValueError(f"{folder} already holds a finished run (result.json); choose another")
    folder.mkdir(parents=True, exist_ok=True)
    return folder


@contextlib.contextmanager
def _csv_log(folder: Path | None, fields: list[str], name: str = "training.csv") -> Iterator[Any]:
    """A row writer for ``folder/name``, each row flushed to disk (no-op without a folder)."""
    if folder is None:
        yield lambda row: None
        return
    with (folder / name).open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fields)
        writer.writeheader()

        def write(row: dict[str, Any]) -> None:
            writer.writerow({k: row.get(k) for k in fields})
            handle.flush()
            os.fsync(handle.fileno())

        yield write


def _check_int(name: str, value: Any, minimum: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ValueError(f"{name} must be an int >= {minimum}, got {value!r}")


def successful_episodes(
    dataset: MinariDataset, env_id: str | None = None, threshold: float = 0.4
) -> list[EpisodeData]:
    """The episodes whose return normalises (by the task's preset) to at least ``threshold``.

    ``env_id`` defaults to the dataset's env.
    """
    if env_id is None:
        spec = dataset.spec.env_spec
        if spec is None:
            raise ValueError("the dataset names no env; pass env_id")
        env_id = spec.id
    preset = presets.get(env_id)
    return [
        episode
        for episode in dataset.iterate_episodes()
        if preset.normalise(float(np.sum(episode.rewards))) >= threshold
    ]
