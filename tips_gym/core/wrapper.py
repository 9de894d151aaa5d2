"""TIPSWrapper: Teaching Imitative Policies in State-space, as a Gymnasium wrapper."""

from __future__ import annotations

import copy
import os
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces
from tqdm.auto import trange

from tips_gym.core.actions import Bounds, make_codec
from tips_gym.core.buffers import DemonstrationBuffer, ExperienceBuffer
from tips_gym.core.checkpoint import CheckpointError, load_checkpoint, plain, save_checkpoint
from tips_gym.core.ensemble import (
    DynamicsModel,
    EnsembleDynamicsModel,
    build_dynamics_model,
    members_of,
)
from tips_gym.core.exploration import EXPLORATIONS, DisagreementExplorer
from tips_gym.core.learners import DynamicsLearner, PolicyLearner
from tips_gym.core.models import ForwardDynamicsModel, Policy
from tips_gym.core.protocol import Control, FeedbackSource, check_feedback
from tips_gym.core.selection import SELECTORS, make_selector, torch_coordinates, unrealisable
from tips_gym.core.spaces import FeedbackSpace, batch_unflatten, check_observation_space

__all__ = ["TIPSWrapper"]

_MAY_BE_ZERO = {"n_exploration_steps", "fdm_initial_updates", "fdm_updates_per_episode"}
_CHOICES = {"selector": SELECTORS, "exploration": EXPLORATIONS}


class TIPSWrapper(gym.Wrapper[Any, Any, Any, Any], gym.utils.RecordConstructorArgs):
    """Learn a policy online from binary corrective feedback in state space.

    At every step the feedback source says, per feedback coordinate, whether the state
    should move up (+1), down (-1) or stay (0). When it says anything, the wrapper asks
    its forward dynamics model (FDM) which of ``n_action_samples`` candidate actions best
    realises ``g_des = g(s) + h * error_constant``, executes that action instead of the
    agent's, stores it as a demonstration and trains the policy on it. The first
    ``reset`` runs the model-learning phase (random exploration, FDM training); the FDM
    is re-trained on the experience buffer after every episode.

    Args:
        env: Any Gymnasium env with a ``Box`` or ``Discrete`` action space and ``Box`` or
            ``Dict`` (of ``Box``) observations.
        feedback: The :class:`~tips_gym.feedback.FeedbackSource`.
        space: The :class:`FeedbackSpace` the feedback refers to.
        error_constant: ``e``, how far one unit of feedback moves a coordinate (scalar or
            one per coordinate).
        n_action_samples: ``N_a``, candidates scored per selection (``Discrete``: all).
        candidate_bounds: Where ``Box`` candidates and exploration actions are drawn: a
            number ``b`` for ``[-b, b]`` or ``(low, high)``; default the action space.
        n_exploration_steps: ``N_e``, random steps of the model-learning phase.
        fdm_hidden: Hidden layer sizes of the FDM.
        policy_hidden: Hidden layer sizes of the policy.
        learning_rate: Adam's learning rate for the policy.
        fdm_learning_rate: Adam's learning rate for the FDM.
        batch_size: Demonstrations per policy batch update.
        fdm_batch_size: Transitions per FDM update.
        t_update: ``T_update``, steps between policy updates on a batch of D.
        fdm_initial_updates: FDM gradient steps after exploration.
        fdm_updates_per_episode: FDM gradient steps after every episode.
        experience_capacity: Size of the experience buffer E (oldest overwritten first).
        demonstration_capacity: Size of the demonstration buffer D.
        seed: Seeds network initialisation, exploration, candidates and batches.
        device: Torch device of the networks.
        fdm: An already-trained FDM (or ensemble); the model-learning phase is then skipped.
        progress: Show progress bars during model learning.
        selector: How the realising action is chosen: ``"uniform"`` (the paper's:
            ``n_action_samples`` uniform candidates), ``"cem"`` (cross-entropy method) or
            ``"gradient"`` (projected gradient descent through the FDM; needs
            differentiable feedback coordinates). ``Discrete`` actions: all are scored.
        horizon: FDM steps rolled with the candidate held; the coordinates are scored
            at the last one (for coordinates that lag the action).
        fdm_members: ``K``, members of the FDM ensemble (1: a single model).
        uncertainty_weight: ``λ``: selection minimises error + λ · disagreement.
        proximity_weight: ``μ``: selection also adds ``μ · ‖a − a_agent‖`` (in the action
            box scaled to ``[-1, 1]``), preferring, among actions that realise the
            desired coordinates, the one nearest the agent's own; for redundant actions.
        exploration: The model-learning phase's policy: ``"random"`` (uniform actions)
            or ``"disagreement"`` (the candidate the ensemble disagrees most on; needs
            ``fdm_members >= 2``).
        exploration_interval: With ``"disagreement"``: random steps before the first
            fit, then steps between re-fits of the ensemble (``fdm_updates_per_episode``
            updates each).
        cem_population: CEM candidates per iteration.
        cem_iterations: CEM populations per selection (the first uniform).
        cem_elites: CEM's best candidates the next Gaussian is fitted to.
        gradient_starts: Gradient selection's starting actions.
        gradient_steps: Gradient steps from each start.
        gradient_step_size: Adam's initial step size, in the action box scaled to [-1, 1].

    Example:
        >>> import gymnasium as gym
        >>> from tips_gym import FeedbackSpace, TIPSWrapper
        >>> from tips_gym.feedback import NoFeedback
        >>> env = TIPSWrapper(gym.make("CartPole-v1"), NoFeedback(1),
        ...                   FeedbackSpace.from_indices([3]), n_exploration_steps=50,
        ...                   fdm_initial_updates=10, seed=0, progress=False)
        >>> obs, info = env.reset(seed=0)
        >>> obs, *_, info = env.step(env.predict(obs))
        >>> info["tips"]["substituted"]
        False

    """

    def __init__(
        self,
        env: gym.Env[Any, Any],
        feedback: FeedbackSource,
        space: FeedbackSpace,
        error_constant: float | Sequence[float] = 0.1,
        n_action_samples: int = 10,
        *,
        candidate_bounds: Bounds = None,
        n_exploration_steps: int = 500,
        fdm_hidden: Sequence[int] = (64, 64),
        policy_hidden: Sequence[int] = (32, 32),
        learning_rate: float = 5e-3,
        fdm_learning_rate: float = 1e-3,
        batch_size: int = 32,
        fdm_batch_size: int = 64,
        t_update: int = 10,
        fdm_initial_updates: int = 2000,
        fdm_updates_per_episode: int = 200,
        experience_capacity: int = 100_000,
        demonstration_capacity: int = 20_000,
        seed: int | None = None,
        device: str | torch.device = "cpu",
        fdm: DynamicsModel | None = None,
        progress: bool = True,
        selector: str = "uniform",
        horizon: int = 1,
        fdm_members: int = 1,
        uncertainty_weight: float = 0.0,
        proximity_weight: float = 0.0,
        exploration: str = "random",
        exploration_interval: int = 100,
        cem_population: int = 100,
        cem_iterations: int = 10,
        cem_elites: int = 10,
        gradient_starts: int = 16,
        gradient_steps: int = 10,
        gradient_step_size: float = 0.1,
    ) -> None:
        gym.Wrapper.__init__(self, env)
        _check_source(feedback)
        if not isinstance(space, FeedbackSpace):
            raise TypeError(f"space must be a tips_gym.FeedbackSpace, got {type(space).__name__}")
        check_observation_space(env.observation_space)
        space.validate(env.observation_space, env.observation_space.sample())
        if fdm is None and n_exploration_steps == 0:
            raise ValueError(
                "n_exploration_steps must be at least 1 unless an already-trained fdm is given"
            )
        self._codec = make_codec(env.action_space, candidate_bounds)
        self._space = space
        self._error = _error_constant(error_constant, space)
        self.config: dict[str, Any] = {
            "error_constant": self._error.tolist(),
            "candidate_bounds": None
            if self._codec.discrete
            else [self._codec.low.tolist(), self._codec.high.tolist()],
            **_settings(
                n_action_samples=n_action_samples,
                n_exploration_steps=n_exploration_steps,
                batch_size=batch_size,
                fdm_batch_size=fdm_batch_size,
                t_update=t_update,
                fdm_initial_updates=fdm_initial_updates,
                fdm_updates_per_episode=fdm_updates_per_episode,
                experience_capacity=experience_capacity,
                demonstration_capacity=demonstration_capacity,
                fdm_hidden=fdm_hidden,
                policy_hidden=policy_hidden,
                learning_rate=learning_rate,
                fdm_learning_rate=fdm_learning_rate,
                seed=seed,
                device=device,
                selector=selector,
                horizon=horizon,
                fdm_members=fdm_members,
                uncertainty_weight=uncertainty_weight,
                proximity_weight=proximity_weight,
                exploration=exploration,
                exploration_interval=exploration_interval,
                cem_population=cem_population,
                cem_iterations=cem_iterations,
                cem_elites=cem_elites,
                gradient_starts=gradient_starts,
                gradient_steps=gradient_steps,
                gradient_step_size=gradient_step_size,
            ),
        }
        _check_combination(self.config)
        gym.utils.RecordConstructorArgs.__init__(self, **self.config)
        self._progress = progress
        self._device = torch.device(self.config["device"])
        self._codec.to(self._device)
        self._source = feedback
        self._control: Callable[[], Control] | None = getattr(feedback, "control", None)
        self._build(fdm)

    # ------------------------------------------------------------------ construction
    def _build(self, fdm: DynamicsModel | None) -> None:
        cfg, codec = self.config, self._codec
        obs_space = self.env.observation_space
        self._obs_dim = spaces.flatdim(obs_space)
        self._flatten = _flattener(obs_space)
        self._coordinates = _coordinates(obs_space, self._space)
        self._rng = np.random.default_rng(cfg["seed"])
        self._generator = torch.Generator().manual_seed(cfg["seed"])
        given = fdm is not None
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(cfg["seed"])
            if fdm is None:
                fdm = build_dynamics_model(
                    {
                        "obs_dim": self._obs_dim,
                        "action_dim": codec.encoded_dim,
                        "hidden": cfg["fdm_hidden"],
                        "members": cfg["fdm_members"],
                    }
                )
            else:
                _check_fdm(fdm, self._obs_dim, codec.encoded_dim, cfg["fdm_members"])
                fdm = copy.deepcopy(fdm)
            policy_out = codec.n if codec.discrete else codec.encoded_dim
            policy = Policy(
                self._obs_dim, policy_out, cfg["policy_hidden"], discrete=codec.discrete
            )
        self.fdm = fdm.to(self._device)
        self.policy = policy.to(self._device)
        self.experience = ExperienceBuffer(cfg["experience_capacity"], self._obs_dim, codec.raw_dim)
        self.demonstrations = DemonstrationBuffer(
            cfg["demonstration_capacity"], self._obs_dim, codec.raw_dim
        )
        self._policy_learner = PolicyLearner(
            self.policy, codec, cfg["learning_rate"], cfg["batch_size"]
        )
        self._fdm_learner = DynamicsLearner(
            self.fdm, codec, cfg["fdm_learning_rate"], cfg["fdm_batch_size"]
        )
        self._selector = self._make_selector()
        self._proximity = cfg.get("proximity_weight", 0.0) > 0
        self.model_ready = given
        if self.model_ready:
            self.policy.normaliser.load_state_dict(self.fdm.state_normaliser.state_dict())
        self.episodes = 0
        self.total_steps = 0
        self.last_episode: dict[str, Any] = {}
        self.quit_requested = False
        self._episode_open = False
        self._warned: set[str] = set()
        self._skipped = 0
        self._obs: Any = None
        self._flat = np.zeros(self._obs_dim, dtype=np.float32)
        self._flat_finite = True
        self._info: dict[str, Any] = {}

    def _make_selector(self) -> Any:
        cfg = self.config
        differentiable = None
        if cfg["selector"] == "gradient":
            differentiable = torch_coordinates(self.env.observation_space, self._space)
        return make_selector(
            cfg["selector"],
            self._codec,
            self._coordinates,
            self._generator,
            n_samples=cfg["n_action_samples"],
            horizon=cfg["horizon"],
            uncertainty_weight=cfg["uncertainty_weight"],
            proximity_weight=cfg.get("proximity_weight", 0.0),
            differentiable=differentiable,
            cem={
                "population": cfg["cem_population"],
                "iterations": cfg["cem_iterations"],
                "elites": cfg["cem_elites"],
            },
            gradient={
                "starts": cfg["gradient_starts"],
                "steps": cfg["gradient_steps"],
                "step_size": cfg["gradient_step_size"],
            },
        )

    @property
    def selector(self) -> Any:
        """The action selector (``selector=``), callable ``(fdm, obs, desired) -> Selection``."""
        return self._selector

    @property
    def feedback(self) -> FeedbackSource:
        """The feedback source."""
        return self._source

    @property
    def space(self) -> FeedbackSpace:
        """The feedback space."""
        return self._space

    @property
    def error_constant(self) -> np.ndarray:
        """``e``, one entry per feedback coordinate."""
        return self._error.copy()

    # ------------------------------------------------------------------ gymnasium API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Start an episode; the first call runs the model-learning phase."""
        if self._episode_open and self._stats["steps"]:
            self._end_episode()
        self._episode_open = False
        if not self.model_ready:
            self.learn_model()
        obs, info = self.env.reset(seed=seed, options=options)
        self._start_episode(obs, info)
        return obs, info

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """Ask for feedback, substitute the realising action if any, step, learn."""
        if not self._episode_open:
            raise RuntimeError("call reset() before step(), and after an episode ends")
        h = check_feedback(self._source(self._obs, action, self._info), self._space.k)
        control = self._control() if self._control is not None else Control.NONE
        desired, disagreement = None, float("nan")
        if h is not None and h.any() and self._flat_finite:
            raw, desired, disagreement = self._realise(h, action)
            action = self._codec.to_env(raw)
        else:
            raw = self._codec.to_raw(action)
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._record(raw, obs, float(reward), skipped=h is None)
        if control is Control.END_EPISODE or control is Control.QUIT:
            truncated = True
            self.quit_requested = control is Control.QUIT
        info["tips"] = {
            "feedback": h if h is not None else np.zeros(self._space.k, np.int8),
            "substituted": desired is not None,
            "action": action,
            "desired": desired,
            "control": control.value,
            "disagreement": disagreement,
        }
        self._obs, self._info = obs, info
        if terminated or truncated:
            self._end_episode()
        return obs, reward, terminated, truncated, info

    @torch.no_grad()
    def predict(self, obs: Any) -> Any:
        """The policy's action for one observation (numpy in, env action out)."""
        flat = torch.as_tensor(self._flatten(obs), device=self._device)[None]
        out = self.policy(flat)[0]
        if self._codec.discrete:
            return int(out.argmax()) + self._codec.start
        return self._codec.to_env(self._codec.decode(out.cpu()).numpy())

    def close(self) -> None:
        """Close the feedback source and the env."""
        self._source.close()
        super().close()

    # ------------------------------------------------------------------ checkpoints
    def state_dict(self) -> dict[str, Any]:
        """Everything needed to continue teaching: models, optimisers, buffers, counters."""
        return {
            "config": self.config,
            "spaces": self._spaces_spec(),
            "fdm": {"config": self.fdm.config, "state": self.fdm.state_dict()},
            "policy": {"config": self.policy.config, "state": self.policy.state_dict()},
            "fdm_optimizer": self._fdm_learner.optimizer.state_dict(),
            "policy_optimizer": self._policy_learner.optimizer.state_dict(),
            "experience": self.experience.state_dict(),
            "demonstrations": self.demonstrations.state_dict(),
            "counters": {
                "episodes": self.episodes,
                "total_steps": self.total_steps,
                "model_ready": self.model_ready,
                "skipped_nonfinite": self._skipped,
                "warned": sorted(self._warned),
            },
            "rng": {
                "numpy": self._rng.bit_generator.state,
                "torch": self._generator.get_state(),
            },
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what :meth:`state_dict` saved.

        Raises:
            ValueError: When the state was saved for other observation, action or
                feedback spaces, or other network sizes.

        """
        _check_spaces(state.get("spaces", {}), self._spaces_spec())
        for name, model in (("fdm", self.fdm), ("policy", self.policy)):
            if state[name]["config"] != model.config:
                raise ValueError(
                    f"the checkpoint's {name} has configuration {state[name]['config']}, "
                    f"this wrapper's has {model.config}"
                )
            model.load_state_dict(state[name]["state"])
        self._fdm_learner.optimizer.load_state_dict(state["fdm_optimizer"])
        self._policy_learner.optimizer.load_state_dict(state["policy_optimizer"])
        self.experience.load_state_dict(state["experience"])
        self.demonstrations.load_state_dict(state["demonstrations"])
        counters = state["counters"]
        self.episodes = int(counters["episodes"])
        self.total_steps = int(counters["total_steps"])
        self.model_ready = bool(counters["model_ready"])
        self._skipped = int(counters["skipped_nonfinite"])
        self._warned = set(counters.get("warned", []))
        self._rng.bit_generator.state = state["rng"]["numpy"]
        self._generator.set_state(state["rng"]["torch"])

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write a checkpoint atomically (see :func:`tips_gym.core.checkpoint.save_checkpoint`)."""
        return save_checkpoint(path, self.state_dict())

    @classmethod
    def load(
        cls,
        path: str | os.PathLike[str],
        env: gym.Env[Any, Any],
        feedback: FeedbackSource,
        space: FeedbackSpace,
        **overrides: Any,
    ) -> TIPSWrapper:
        """Rebuild a wrapper from a checkpoint on ``env``, ready to continue teaching.

        Args:
            path: The checkpoint file.
            env: An env with the same spaces as the one the checkpoint was made on.
            feedback: The feedback source to continue with.
            space: The feedback space (same names as the checkpoint's).
            **overrides: Settings that may differ (``progress``, ``device``).

        Raises:
            tips_gym.core.checkpoint.CheckpointError: A missing, truncated or corrupted file.
            ValueError: A checkpoint made for other spaces.

        """
        state = load_checkpoint(path)
        try:
            saved = plain(state["spaces"])
        except KeyError as exc:
            raise CheckpointError(f"checkpoint {path} lacks its spaces: {exc!r}") from exc
        current = {
            "observation": _space_spec(env.observation_space),
            "action": make_codec(env.action_space).spec()
            if isinstance(env.action_space, spaces.Discrete)
            else {"type": "Box", "shape": list(env.action_space.shape or ())},
        }
        saved_action = dict(saved.get("action", {}))
        saved_action.pop("bounds", None)
        _check_spaces({**saved, "action": saved_action}, current)
        config = dict(state["config"])
        bounds = overrides.pop("candidate_bounds", _bounds(config.pop("candidate_bounds")))
        config.update(overrides)
        fdm = build_dynamics_model(state["fdm"]["config"])
        wrapper = cls(env, feedback, space, candidate_bounds=bounds, fdm=fdm, **config)
        try:
            wrapper.load_state_dict(state)
        except (KeyError, TypeError) as exc:
            raise CheckpointError(f"checkpoint {path} lacks or mangles an entry: {exc!r}") from exc
        return wrapper

    def _spaces_spec(self) -> dict[str, Any]:
        return {
            "observation": _space_spec(self.env.observation_space),
            "action": {k: v for k, v in self._codec.spec().items() if k != "bounds"},
            "feedback": list(self._space.names),
        }

    # ------------------------------------------------------------------ the TIPS step
    def _realise(
        self, h: np.ndarray, action: Any = None
    ) -> tuple[np.ndarray, np.ndarray, float]:
        """Choose, execute-ready, the action that best realises the desired coordinates.

        ``action`` (the agent's) is the proximity term's reference, when that is on.
        """
        obs = torch.as_tensor(self._flat, device=self._device)[None]
        desired = self._coordinates(self._flat[None])[0] + h * self._error
        reference = None
        if self._proximity and action is not None:
            raw = torch.as_tensor(self._codec.to_raw(action), device=self._device)
            reference = self._codec.encode(raw[None])[0]
        selection = self._selector(self.fdm, obs, desired, reference)
        self._check_realisable(h, selection.spread)
        self._demonstrate(selection.action)
        return selection.action, desired, selection.disagreement

    def _demonstrate(self, raw: np.ndarray) -> None:
        self.demonstrations.add(self._flat, raw)
        stats = self._stats
        stats["policy_loss"] += self._policy_learner.step(self._flat[None], raw[None])
        stats["policy_loss"] += self._policy_learner.batch_step(self.demonstrations, self._rng)
        stats["policy_updates"] += 2
        stats["feedback_steps"] += 1

    def _record(self, raw: np.ndarray, obs: Any, reward: float, *, skipped: bool) -> None:
        flat = self._flatten(obs)
        finite = bool(np.isfinite(flat).all())
        if finite and self._flat_finite and np.isfinite(raw).all():
            self.experience.add(self._flat, raw, flat)
        else:
            skipped = True
        self._skipped += skipped
        self._flat, self._flat_finite = flat, finite
        self.total_steps += 1
        stats = self._stats
        stats["steps"] += 1
        stats["return"] += reward
        if self.total_steps % self.config["t_update"] == 0 and len(self.demonstrations):
            stats["policy_loss"] += self._policy_learner.batch_step(self.demonstrations, self._rng)
            stats["policy_updates"] += 1

    # ------------------------------------------------------------------ episodes
    def _start_episode(self, obs: Any, info: dict[str, Any]) -> None:
        self._obs, self._info = obs, info
        self._flat = self._flatten(obs)
        self._flat_finite = bool(np.isfinite(self._flat).all())
        self._stats: dict[str, Any] = {
            "steps": 0,
            "return": 0.0,
            "feedback_steps": 0,
            "policy_loss": 0.0,
            "policy_updates": 0,
        }
        self._episode_open = True
        self._source.reset(obs, info)

    def _end_episode(self) -> None:
        self._episode_open = False
        stats = self._stats
        fdm_loss = float("nan")
        if self.config["fdm_updates_per_episode"] and len(self.experience):
            fdm_loss = self._fdm_learner.train(
                self.experience, self.config["fdm_updates_per_episode"], self._rng
            )
        steps = max(stats["steps"], 1)
        self.last_episode = {
            "episode": self.episodes,
            "return": stats["return"],
            "steps": stats["steps"],
            "feedback_steps": stats["feedback_steps"],
            "feedback_rate": stats["feedback_steps"] / steps,
            "policy_loss": stats["policy_loss"] / stats["policy_updates"]
            if stats["policy_updates"]
            else float("nan"),
            "fdm_loss": fdm_loss,
            "demonstrations": len(self.demonstrations),
            "skipped_nonfinite": self._skipped,
        }
        self.episodes += 1
        if self._skipped and "nonfinite" not in self._warned:
            self._warned.add("nonfinite")
            warnings.warn(
                f"TIPSWrapper skipped {self._skipped} steps with NaN or inf in the observation "
                "or the feedback; they were not trained on (running count in "
                "last_episode['skipped_nonfinite'])",
                RuntimeWarning,
                stacklevel=3,
            )

    def learn_model(self) -> None:
        """Run the model-learning phase now: random exploration into E, then FDM training.

        The first :meth:`reset` calls it when the model is not ready yet; call it earlier
        to choose when the time is spent.

        Raises:
            RuntimeError: During an episode (exploration resets the env).

        """
        if self._episode_open:
            raise RuntimeError(
                "learn_model() resets the env; call it before reset(), not mid-episode"
            )
        cfg = self.config
        obs, _ = self.env.reset(seed=cfg["seed"] + 1_000_003)
        flat = self._flatten(obs)
        explore = self._explorer()
        for step in trange(
            cfg["n_exploration_steps"],
            desc="model learning: exploring",
            disable=not self._progress,
            leave=False,
        ):
            action = explore(step, flat)
            obs, _, terminated, truncated, _ = self.env.step(action)
            nxt = self._flatten(obs)
            if np.isfinite(flat).all() and np.isfinite(nxt).all():
                self.experience.add(flat, self._codec.to_raw(action), nxt)
            else:
                self._skipped += 1
            if terminated or truncated:
                obs, _ = self.env.reset()
                nxt = self._flatten(obs)
            flat = nxt
        if not len(self.experience):
            raise RuntimeError("the exploration phase produced no finite transition to learn from")
        self._fdm_learner.fit_normalisers(self.experience)
        self.policy.normaliser.load_state_dict(self.fdm.state_normaliser.state_dict())
        self.initial_fdm_loss = self._fdm_learner.train(
            self.experience,
            cfg["fdm_initial_updates"],
            self._rng,
            progress=self._progress,
            description="model learning: training the forward dynamics model",
        )
        self.model_ready = True

    def _explorer(self) -> Callable[[int, np.ndarray], Any]:
        """The exploration policy ``(step, flat obs) -> env action`` (see ``exploration=``)."""
        cfg = self.config
        if cfg["exploration"] == "random":
            return lambda step, flat: self._codec.random(self._rng)
        n = cfg["n_action_samples"]
        chooser = DisagreementExplorer(self._codec, n, self._generator)
        interval = cfg["exploration_interval"]

        def explore(step: int, flat: np.ndarray) -> Any:
            if step < interval or not len(self.experience):
                return self._codec.random(self._rng)
            if step % interval == 0:
                self._fdm_learner.fit_normalisers(self.experience)
                self._fdm_learner.train(self.experience, cfg["fdm_updates_per_episode"], self._rng)
            assert isinstance(self.fdm, EnsembleDynamicsModel)
            return chooser(self.fdm, torch.as_tensor(flat, device=self._device)[None])

        return explore

    # ------------------------------------------------------------------ warnings
    def _check_realisable(self, h: np.ndarray, spread: np.ndarray) -> None:
        if "unrealisable" in self._warned:
            return
        active = h != 0
        names = tuple(n for n, a in zip(self._space.names, active, strict=True) if a)
        stuck = unrealisable(names, spread[active], self._error[active])
        if stuck:
            self._warned.add("unrealisable")
            warnings.warn(
                f"the feedback on {stuck} cannot be realised: over all candidate actions the "
                f"forward dynamics model's predictions of these coordinates differ by "
                f"{spread[active].tolist()}, less than a tenth of the error constant "
                f"{self._error[active].tolist()}. Give feedback on coordinates that respond to "
                "the action within one step (e.g. a velocity instead of a position).",
                RuntimeWarning,
                stacklevel=4,
            )


def _check_source(feedback: Any) -> None:
    missing = [
        name
        for name in ("reset", "__call__", "close")
        if not callable(getattr(feedback, name, None))
    ]
    if missing:
        raise TypeError(
            f"feedback must be a FeedbackSource with reset(obs, info), __call__(obs, action, "
            f"info) and close(); {type(feedback).__name__} lacks {missing}"
        )


def _settings(**given: Any) -> dict[str, Any]:
    """Check the numeric settings and return them as plain, JSON-able values."""
    out: dict[str, Any] = {}
    for name, value in given.items():
        if name in _CHOICES:
            if value not in _CHOICES[name]:
                raise ValueError(f"{name} must be one of {_CHOICES[name]}, got {value!r}")
            out[name] = str(value)
        elif name in ("uncertainty_weight", "proximity_weight", "gradient_step_size"):
            if isinstance(value, bool) or not isinstance(value, int | float | np.number):
                raise ValueError(f"{name} must be a number, got {value!r}")
            low_ok = value >= 0 if name != "gradient_step_size" else value > 0
            if not (np.isfinite(value) and low_ok):
                bound = ">= 0" if name != "gradient_step_size" else "> 0"
                raise ValueError(f"{name} must be a finite number {bound}, got {value!r}")
            out[name] = float(value)
        elif name.endswith("_hidden"):
            sizes = list(value) if isinstance(value, Sequence) else None
            if sizes is None or not all(isinstance(h, int) and h > 0 for h in sizes):
                raise ValueError(f"{name} must be a sequence of positive ints, got {value!r}")
            out[name] = sizes
        elif name.endswith("learning_rate"):
            if isinstance(value, bool) or not isinstance(value, int | float) or not 0 < value < 1:
                raise ValueError(f"{name} must be a number in (0, 1), got {value!r}")
            out[name] = float(value)
        elif name == "device":
            try:
                out[name] = str(torch.device(value))
                torch.empty(1, device=value)
            except (RuntimeError, TypeError, AssertionError) as exc:
                raise ValueError(
                    f"device must be a torch device such as 'cpu', got {value!r}"
                ) from exc
        elif name == "seed":
            value = int(np.random.default_rng().integers(2**31)) if value is None else value
            _check_int(name, value, minimum=0)
            out[name] = int(value)
        else:
            _check_int(name, value, minimum=0 if name in _MAY_BE_ZERO else 1)
            out[name] = int(value)
    return out


def _check_int(name: str, value: Any, *, minimum: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < minimum:
        raise ValueError(f"{name} must be an int >= {minimum}, got {value!r}")


def _check_combination(cfg: dict[str, Any]) -> None:
    """Settings that are valid alone but not together."""
    if cfg["exploration"] == "disagreement" and cfg["fdm_members"] < 2:
        raise ValueError(
            "exploration='disagreement' needs an FDM ensemble: set fdm_members >= 2 "
            f"(got {cfg['fdm_members']})"
        )
    if cfg["cem_elites"] > cfg["cem_population"]:
        raise ValueError(
            f"cem_elites ({cfg['cem_elites']}) must not exceed cem_population "
            f"({cfg['cem_population']})"
        )


def _check_fdm(fdm: Any, obs_dim: int, action_dim: int, members: int) -> None:
    if not isinstance(fdm, ForwardDynamicsModel | EnsembleDynamicsModel):
        raise TypeError(
            f"fdm must be a tips_gym ForwardDynamicsModel or EnsembleDynamicsModel, got "
            f"{type(fdm).__name__}"
        )
    if members_of(fdm) != members:
        raise ValueError(
            f"the given fdm has {members_of(fdm)} member(s) but fdm_members={members}; "
            "pass fdm_members equal to the given model's"
        )
    got = (fdm.config["obs_dim"], fdm.config["action_dim"])
    if got != (obs_dim, action_dim):
        raise ValueError(
            f"the given fdm takes observations of size {got[0]} and encoded actions of size "
            f"{got[1]}; this env needs {obs_dim} and {action_dim}"
        )


def _error_constant(value: Any, space: FeedbackSpace) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(
            f"error_constant must be a positive number or one per feedback coordinate "
            f"{space.names}, got {value!r}"
        ) from exc
    if arr.ndim == 0:
        arr = np.full(space.k, float(arr))
    if arr.shape != (space.k,):
        raise ValueError(
            f"error_constant must be a number or have one entry per feedback coordinate "
            f"{space.names} (shape ({space.k},)), got shape {arr.shape}"
        )
    if not np.all(np.isfinite(arr)) or not np.all(arr > 0):
        raise ValueError(f"error_constant must be finite and positive, got {arr.tolist()}")
    return arr


def _flattener(space: spaces.Space[Any]) -> Callable[[Any], np.ndarray]:
    if isinstance(space, spaces.Box):
        return lambda obs: np.asarray(obs, dtype=np.float32).reshape(-1)
    return lambda obs: np.asarray(spaces.flatten(space, obs), dtype=np.float32)


def _coordinates(
    obs_space: spaces.Space[Any], space: FeedbackSpace
) -> Callable[[np.ndarray], np.ndarray]:
    """``g`` on a batch of flat observations."""
    if space.indices is not None:
        columns = np.asarray(space.indices, dtype=np.intp)
        return lambda flat: flat[:, columns].astype(np.float64)
    return lambda flat: space(batch_unflatten(obs_space, flat))


def _space_spec(space: spaces.Space[Any]) -> dict[str, Any]:
    if isinstance(space, spaces.Dict):
        return {"type": "Dict", "spaces": {k: _space_spec(v) for k, v in space.spaces.items()}}
    assert isinstance(space, spaces.Box)
    return {"type": "Box", "shape": list(space.shape)}


def _check_spaces(saved: Any, current: dict[str, Any]) -> None:
    for key, value in current.items():
        if plain(saved.get(key)) != plain(value):
            raise ValueError(
                f"the checkpoint was made for {key} space {saved.get(key)}, but this env has "
                f"{value}; load it on an env with the same spaces"
            )


def _bounds(saved: Any) -> Any:
    if saved is None:
        return None
    low, high = plain(saved)
    return (np.asarray(low, dtype=np.float32), np.asarray(high, dtype=np.float32))
