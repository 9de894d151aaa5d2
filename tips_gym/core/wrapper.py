"""TIPSWrapper: Teaching Imitative Policies in State-space, as a Gymnasium wrapper."""

from __future__ import annotations

import dataclasses
import os
import warnings
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Future
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces

from tips_gym.core.action_policy import ActionPolicy
from tips_gym.core.actions import ActionCodec, Bounds, make_codec
from tips_gym.core.buffers import DemonstrationBuffer, ExperienceBuffer
from tips_gym.core.checkpoint import CheckpointError, load_checkpoint, plain, save_checkpoint
from tips_gym.core.config import TIPSConfig
from tips_gym.core.config import error_constant as resolve_error_constant
from tips_gym.core.ensemble import DynamicsModel, build_dynamics_model
from tips_gym.core.imitation import Imitator
from tips_gym.core.model_check import AUTO, ModelReport, exploration_cap
from tips_gym.core.models import Policy
from tips_gym.core.protocol import Control, FeedbackSource, TipsInfo
from tips_gym.core.realiser import Realiser, make_fdm
from tips_gym.core.spaces import FeedbackSpace, check_observation_space
from tips_gym.core.teaching import TeachingWrapper, check_source
from tips_gym.core.worker import Lane

__all__ = [
    "ActionClip",
    "PredictInput",
    "TIPSModels",
    "TIPSWrapper",
    "check_arguments",
    "check_device",
    "check_spaces",
    "rebuild",
    "resolved_bounds",
    "spaces_spec",
]


_HOLD = Control.HOLD.value


class TIPSWrapper(TeachingWrapper):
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
            one per coordinate), or ``"auto"`` (default): three times one step's root
            mean square change of each coordinate under exploration, sized at the end of
            the model-learning phase (:data:`~tips_gym.core.model_check.AUTO_ERROR_SCALE`).
            The default is the any-env suite's choice for an env of one's own (docs:
            "Your own environment"): ``e`` sized from one step's change, not a task's
            number; the presets give the paper's values (CartPole's 0.1, ...). With a
            trained ``fdm`` there is no exploration to size it from: give a number.
        n_action_samples: ``N_a``, candidates scored per selection (``Discrete``: all);
            10 by default, as on the any-env suite.
        candidate_bounds: Where ``Box`` candidates and exploration actions are drawn: a
            number ``b`` for ``[-b, b]`` or ``(low, high)``; default the action space.
        n_exploration_steps: ``N_e``, random steps of the model-learning phase.
        max_exploration_steps: The model-learning phase sizes itself: after
            ``n_exploration_steps``, it explores further rounds of as many steps, each
            measured by the FDM before it trains on them, while the held-out error on
            the feedback coordinates still falls by 10 % a round, up to this many steps
            in all (:attr:`model_report`). ``None`` (default): 8 × ``n_exploration_steps``
            (4000 for the default 500). ``0`` (or at most ``n_exploration_steps``):
            exactly ``n_exploration_steps``, the paper's phase, which the presets keep.
            The same cap bounds ``keep_exploring``.
        keep_exploring: Explore between episodes when the model needs it: while the
            held-out error on a teaching episode's transitions stays above half of
            ``e``, the next :meth:`reset` first explores another
            ``n_exploration_steps`` (half of them with the policy's action, to reach
            where teaching went) and trains the FDM on them, within
            ``max_exploration_steps`` (:meth:`~tips_gym.core.realiser.Realiser.explore_more`).
            Off by default: on the any-env suite no environment gained beyond
            its interval around 0, and PointMaze lost (docs: "Your own environment").
        fdm_hidden: Hidden layer sizes of the FDM.
        policy_hidden: Hidden layer sizes of the policy.
        learning_rate: Adam's learning rate for the policy.
        fdm_learning_rate: Adam's learning rate for the FDM.
        batch_size: Demonstrations per policy batch update.
        fdm_batch_size: Transitions per FDM update.
        t_update: ``T_update``, steps between policy updates on a batch of D.
        fdm_initial_updates: FDM gradient steps after exploration.
        fdm_updates_per_episode: FDM gradient steps after every episode.
        fdm_updates_per_step: 0 (the paper's schedule): the FDM update after an episode
            is done before the next episode's first selection. ``m > 0``: it is spread
            over the next episode's steps, ``m`` gradient steps a step, so no step waits
            for the whole update; the first steps of an episode then select with a model
            still being updated, an episode shorter than ``fdm_updates_per_episode / m``
            steps cuts the update short, and an episode's ``fdm_loss`` is that of the
            update given during it (see
            :meth:`~tips_gym.core.realiser.Realiser.end_episode`).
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
        zero_targets: Feedback coordinates (by name) whose desired value is 0, not their
            current value, on a step where the teacher gives them no feedback but gives
            another coordinate some: the authors' rule for velocity coordinates ("no
            feedback: stop moving"). Default none: the paper's ``g_des = g(s) + h * e``.
        fixed_actions: ``[h, action]`` pairs: feedback ``h`` (one entry per coordinate)
            is realised by this env action instead of the FDM's choice, at the step and
            at the past states credited with it; the authors' LunarLander takes "down"
            alone, ``[[-1, 0], [-1.0, 0.0]]``, as engines off. Default none: every
            feedback is realised by the FDM, as in the paper.
        policy_updates: Gradient steps at each update: on a demonstration's own pair,
            on the batch of D after it, and on the batch every ``t_update`` steps
            (each batch drawn afresh). Default ``1``; the authors' LunarLander takes 5.
        policy_init_scale: The policy's output layer (weights and bias) is multiplied by
            this after initialisation; a small value (``0.01``) starts the policy near
            zero output (the middle of the action box), as the authors' untrained policy.
            Default ``1.0``: torch's initialisation, unchanged.
        full_batches: Train on batches of D only once D holds ``batch_size``
            demonstrations (until then a demonstration trains on itself alone). Default
            ``False``: a batch of the few demonstrations there are, from the first one.
        exploration_period: With ``"random"`` exploration, a new random action every
            this many steps (and at every reset). Default ``1``: at every step.
        exploration_between: What the steps between two random actions take:
            ``"hold"`` (the last random action, as the authors' LunarLander: period 5)
            or ``"neutral"`` (the middle of the candidate box, as the authors' Reacher:
            period 3, zero torque between; ``Box`` actions only).
        selection_norm: The norm of the selection error ``‖ḡ − g_des‖``: ``"l2"``
            (Euclidean, the default) or ``"l1"`` (sum of absolute differences, the
            authors' code). It is also the norm of the reported ``selection_error``.
        normalise: Standardise the FDM's input states and target state changes (and so
            the policy's input) with statistics of the exploration (default). ``False``:
            raw states and changes, as the authors' code.
        credit_assignment: Credit feedback to the past states it answers when the
            source declares a reaction time (``feedback.reaction_time``, see
            :mod:`tips_gym.core.credit`; a person's keyboard and gamepad do): each
            credited past state is labelled with the action the FDM chooses there for
            its credited ``h``, while the step with the signal still executes the action
            chosen for its own state. A source without a reaction time is unaffected.
            ``False``: every signal labels the step it arrives at, as in the paper.

    A source whose ``control()`` returns :attr:`~tips_gym.core.protocol.Control.HOLD`
    on a step asks to keep the state where it is: without other feedback, the wrapper
    realises ``g_des = g(s)`` (``h = 0``) and learns from that action as from any
    feedback.

    Attributes:
        models: The FDM side and the policy side at work (``TIPSModels``); also
            :attr:`realiser`, :attr:`fdm`, :attr:`policy`, :attr:`experience`,
            :attr:`demonstrations`, :attr:`selector`.
        config: The settings as JSON values (:class:`~tips_gym.core.config.TIPSConfig`).
        episodes, total_steps, last_episode, quit_requested, model_ready: See
            :class:`~tips_gym.core.teaching.TeachingWrapper`.

    Example:
        >>> import gymnasium as gym
        >>> from tips_gym import FeedbackSpace, TIPSWrapper
        >>> from tips_gym.feedback import NoFeedback
        >>> env = TIPSWrapper(gym.make("CartPole-v1"), NoFeedback(1),
        ...                   FeedbackSpace.from_indices([3]), n_exploration_steps=50,
        ...                   fdm_initial_updates=10, seed=0, progress=False)
        >>> obs, info = env.reset(seed=0)
        >>> obs, *_, info = env.step(env.predict(obs)[0])
        >>> info["tips"]["substituted"]
        False

    """

    credits_late_feedback = True

    def __init__(
        self,
        env: gym.Env[Any, Any],
        feedback: FeedbackSource,
        space: FeedbackSpace,
        error_constant: float | Sequence[float] | str = AUTO,
        n_action_samples: int = 10,
        *,
        candidate_bounds: Bounds = None,
        n_exploration_steps: int = 500,
        max_exploration_steps: int | None = None,
        keep_exploring: bool = False,
        fdm_hidden: Sequence[int] = (64, 64),
        policy_hidden: Sequence[int] = (32, 32),
        learning_rate: float = 5e-3,
        fdm_learning_rate: float = 1e-3,
        batch_size: int = 32,
        fdm_batch_size: int = 64,
        t_update: int = 10,
        fdm_initial_updates: int = 2000,
        fdm_updates_per_episode: int = 200,
        fdm_updates_per_step: int = 0,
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
        zero_targets: Sequence[str] = (),
        fixed_actions: Sequence[Any] = (),
        policy_updates: int = 1,
        policy_init_scale: float = 1.0,
        full_batches: bool = False,
        exploration_period: int = 1,
        exploration_between: str = "hold",
        selection_norm: str = "l2",
        normalise: bool = True,
        credit_assignment: bool = True,
    ) -> None:
        codec, error = check_arguments(env, feedback, space, error_constant, candidate_bounds)
        check_device(device)
        check_auto_error(error, fdm)
        settings = TIPSConfig(
            error_constant=config_error(error),
            candidate_bounds=resolved_bounds(codec),
            n_action_samples=n_action_samples,
            n_exploration_steps=n_exploration_steps,
            max_exploration_steps=exploration_cap(n_exploration_steps, max_exploration_steps),
            keep_exploring=keep_exploring,
            batch_size=batch_size,
            fdm_batch_size=fdm_batch_size,
            t_update=t_update,
            fdm_initial_updates=fdm_initial_updates,
            fdm_updates_per_episode=fdm_updates_per_episode,
            fdm_updates_per_step=fdm_updates_per_step,
            experience_capacity=experience_capacity,
            demonstration_capacity=demonstration_capacity,
            fdm_hidden=fdm_hidden,
            policy_hidden=policy_hidden,
            learning_rate=learning_rate,
            fdm_learning_rate=fdm_learning_rate,
            seed=seed,  # type: ignore[arg-type]  # None: a random one, drawn once
            device=device,  # type: ignore[arg-type]  # a torch.device: stored as its name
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
            zero_targets=zero_targets,
            fixed_actions=fixed_actions,
            policy_updates=policy_updates,
            policy_init_scale=policy_init_scale,
            full_batches=full_batches,
            exploration_period=exploration_period,
            exploration_between=exploration_between,
            selection_norm=selection_norm,
            normalise=normalise,
            credit_assignment=credit_assignment,
        )
        super().__init__(
            env,
            feedback,
            space.names,
            settings,
            remake=_remake(feedback, space, candidate_bounds, progress),
        )
        self._space = space
        self._error = error
        self._codec = codec
        self.models = TIPSModels.build(
            env.observation_space, space, error, codec, settings, fdm, progress=progress
        )
        self._realiser = self.models.realiser
        self._imitator = self.models.imitator
        self.model_ready = fdm is not None
        self._raw = np.zeros(codec.raw_dim, dtype=np.float32)
        self._clip = ActionClip(env.action_space)
        self._input = PredictInput(env.observation_space)
        self._skip = False
        self._selected = False
        self._demonstration: tuple[np.ndarray, np.ndarray] | None = None
        self._proposed: Any = None

    # ------------------------------------------------------------------ public
    @property
    def realiser(self) -> Realiser:
        """The FDM at work: flattening, the feedback coordinates, selection, E."""
        return self._realiser

    @property
    def fdm(self) -> DynamicsModel:
        """The forward dynamics model (or ensemble), its pending update done."""
        self._realiser.lane.join()
        return self._realiser.fdm

    @property
    def policy(self) -> Policy:
        """The TIPS policy, its pending updates done."""
        self._imitator.lane.join()
        return self._imitator.policy

    @property
    def overlap(self) -> bool:
        """Whether learning runs beside the env (default) or inline, as in the paper's loop.

        Both give the same results bit for bit (see :mod:`tips_gym.core.worker`): the
        policy updates of a step run while the env steps and are joined by the next
        :meth:`predict`; the FDM update after an episode runs while the env resets and
        is joined by the next selection (a step with feedback). Setting it joins first.
        """
        return self.models.overlap

    @overlap.setter
    def overlap(self, value: bool) -> None:
        self.models.overlap = value

    @property
    def torch_threads(self) -> int | None:
        """Torch threads of the wrapper's own torch work (default 1; ``None``: torch's).

        The limit holds in the threads doing that work only; the caller's setting
        (``torch.set_num_threads``) is restored after every call.
        """
        return self.models.threads

    @torch_threads.setter
    def torch_threads(self, value: int | None) -> None:
        self.models.threads = value

    @property
    def experience(self) -> ExperienceBuffer:
        """The experience buffer E of transitions ``(s, a, s')``."""
        return self._realiser.experience

    @property
    def demonstrations(self) -> DemonstrationBuffer:
        """The demonstration buffer D of pairs ``(s, a_des)``."""
        return self._imitator.demonstrations

    @property
    def selector(self) -> Any:
        """The action selector (``selector=``), callable ``(fdm, obs, desired) -> Selection``."""
        return self._realiser.selector

    @property
    def space(self) -> FeedbackSpace:
        """The feedback space."""
        return self._space

    @property
    def error_constant(self) -> np.ndarray:
        """``e``, one entry per feedback coordinate."""
        return self._error.copy()

    def _action(self, obs: Any) -> Any:
        """The policy's action for one observation (see :meth:`predict`)."""
        last = self._obs if self._episode_open else None  # what an episode's step returned
        return self._imitator.predict(self._realiser.flatten(self._input(obs, last)))

    def action_policy(self) -> ActionPolicy:
        """The policy as one torch module (see :meth:`TeachingWrapper.action_policy`)."""
        return ActionPolicy(self._imitator.policy, self._imitator.codec)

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
        self.initial_fdm_loss = self.models.learn_model(self.env)
        settle_error(self)
        self.model_ready = True

    @property
    def model_report(self) -> ModelReport:
        """The FDM's held-out error on the feedback coordinates (the model-learning report).

        Its rounds are the model-learning phase's, its episodes one per teaching
        episode; :meth:`ModelReport.to_dict` gives it with ``e`` (the run folder's
        ``model.json``).
        """
        self._realiser.lane.join()
        return self._realiser.report

    def close(self) -> None:
        """Finish the pending learning and stop its threads; close the source and the env."""
        try:
            self.models.close()
        finally:
            super().close()

    # ------------------------------------------------------------------ the TIPS step
    def _act(self, tips: TipsInfo, h: np.ndarray | None) -> None:
        """With feedback: the action realising ``g(s) + h * e``, to demonstrate after the step.

        The demonstration (and the policy's updates it submits) waits for
        :meth:`_observe`: the same updates in the same order, but the env's step does not
        share the interpreter with them.
        """
        self._input.stepped()
        realiser = self._realiser
        self._skip = h is None
        self._selected = False
        self._demonstration = None
        if self._credit is not None:
            self._proposed = tips["action"]
        if h is not None and (h.any() or tips["control"] == _HOLD) and realiser.finite:
            selection, desired = realiser.realise(h, tips["action"])
            self._selected = True
            if np.isfinite(desired).all():
                raw = selection.action
                if self._credit is None or not h.any():  # HOLD: no lag, at once
                    self._demonstration = (realiser.flat, raw)
                tips["action"] = self._codec.to_env(raw)
                tips["substituted"] = True
                tips["desired"] = desired
                tips["disagreement"] = selection.disagreement
                self._raw = raw
                return
            self._skip = True  # the feedback space gave NaN or inf: skipped, counted, warned
        tips["action"] = self._clip(tips["action"])
        self._raw = self._codec.to_raw(tips["action"])

    def _observe(self, obs: Any, h: np.ndarray | None, done: bool) -> None:
        # The step's jobs start once it has given them all (see Lane.held).
        with self._imitator.lane.held(), self._realiser.lane.held():
            if self._demonstration is not None:
                self._imitator.demonstrate(*self._demonstration, self._stats)
                self._demonstration = None
            if self._credit is not None:  # every step, so that lags count steps
                self._credit_step((self._realiser.flat, self._proposed), None if self._skip else h)
            ahead = self._selected and not done  # feedback comes in runs of steps
            self._realiser.record(self._raw, obs, skipped=self._skip, ahead=ahead)
            self._imitator.every_t_update(self.total_steps, self._stats)

    def _begin(self, obs: Any) -> None:
        self._realiser.start(obs)

    def _credited(self, record: Any, h: np.ndarray) -> None:
        """A past state's credited feedback: its own label, the action realising it there."""
        flat, proposed = record
        if not np.isfinite(flat).all():
            return
        selection, desired = self._realiser.realise(h, proposed, flat=flat)
        if np.isfinite(desired).all():
            self._imitator.demonstrate(flat, selection.action, self._stats)

    def _learn_after_episode(self) -> float | Future[float]:
        return self._realiser.end_episode(self.episodes)

    def _between_episodes(self) -> None:
        self._realiser.explore_more(self.env, self._imitator.predict)

    def _model_error(self) -> Any:
        return self._realiser.episode_error

    def _recorded(self) -> int:
        return len(self._imitator.demonstrations)

    def _added(self) -> int:
        return self._imitator.added

    def _remove_newest(self, n: int) -> None:
        self._imitator.take_back(n)

    def _skipped(self) -> int:
        return self._realiser.skipped

    # ------------------------------------------------------------------ checkpoints
    def state_dict(self) -> dict[str, Any]:
        """Everything needed to continue teaching: models, optimisers, buffers, counters."""
        return self.models.state_dict(self.config, self._counters())

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what :meth:`state_dict` saved.

        Raises:
            ValueError: When the state was saved for other observation, action or
                feedback spaces, or other network sizes.

        """
        try:
            counters = self.models.load_state_dict(state)
        except KeyError as exc:
            raise ValueError(
                f"the state lacks the entry {exc.args[0]!r}; pass what state_dict() returned"
            ) from exc
        self._restore_counters(counters)
        if self.model_ready:
            settle_error(self)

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
        wrapper: TIPSWrapper = rebuild(cls, path, env, feedback, space, **overrides)
        return wrapper


class TIPSModels:
    """TIPS's models at work: the realiser (FDM, E, selection) and the imitator (policy, D).

    What :class:`TIPSWrapper` learns with, and what state-space tele-operation composes
    (it selects the same way and keeps the same checkpoint, without training the
    policy). Both share one numpy and one torch generator, seeded with ``seed``.

    Args:
        realiser: The :class:`~tips_gym.core.realiser.Realiser`.
        imitator: The :class:`~tips_gym.core.imitation.Imitator`, sharing the
            realiser's numpy generator.
        observation_space: The env's observations (checkpoints are checked against it).

    """

    def __init__(
        self, realiser: Realiser, imitator: Imitator, observation_space: spaces.Space[Any]
    ) -> None:
        self.realiser = realiser
        self.imitator = imitator
        self.observation_space = observation_space

    @property
    def lanes(self) -> tuple[Lane, Lane]:
        """Where the FDM's and the policy's updates run."""
        return self.realiser.lane, self.imitator.lane

    def join(self) -> None:
        """Wait for every pending update (raising what one raised)."""
        for lane in self.lanes:
            lane.join()

    def close(self) -> None:
        """Join and stop the lanes' threads."""
        for lane in self.lanes:
            lane.close()

    @property
    def overlap(self) -> bool:
        """Whether the updates run beside the caller (see ``TIPSWrapper.overlap``)."""
        return self.realiser.lane.overlap

    @overlap.setter
    def overlap(self, value: bool) -> None:
        if not isinstance(value, bool):
            raise TypeError(f"overlap must be True or False, got {value!r}")
        self.join()
        for lane in self.lanes:
            lane.overlap = value

    @property
    def threads(self) -> int | None:
        """Torch threads of the models' work (see ``TIPSWrapper.torch_threads``)."""
        return self.realiser.lane.threads

    @threads.setter
    def threads(self, value: int | None) -> None:
        if value is not None and (
            isinstance(value, bool) or not isinstance(value, int) or value < 1
        ):
            raise ValueError(f"torch_threads must be None or an int >= 1, got {value!r}")
        self.close()  # a lane's thread keeps the limit it started with
        for lane in self.lanes:
            lane.threads = value

    def spec(self) -> dict[str, Any]:
        """The spaces a checkpoint is checked against (:func:`spaces_spec`)."""
        realiser = self.realiser
        return spaces_spec(self.observation_space, realiser.codec, realiser.space)

    @classmethod
    def build(
        cls,
        observation_space: spaces.Space[Any],
        space: FeedbackSpace,
        error: np.ndarray,
        codec: ActionCodec,
        settings: TIPSConfig,
        fdm: DynamicsModel | None = None,
        *,
        progress: bool = True,
    ) -> TIPSModels:
        """New models for the settings: in one seeded torch stream the FDM, then the policy.

        ``fdm``, when given, is checked and copied (the model-learning phase is then not
        needed: the policy's inputs are standardised with its statistics at once).

        Raises:
            TypeError, ValueError: A given ``fdm`` that does not fit, or no exploration
                steps to learn a model from.

        """
        if fdm is None and settings.n_exploration_steps == 0:
            raise ValueError(
                "n_exploration_steps must be at least 1 unless an already-trained fdm is given"
            )
        device = torch.device(settings.device)
        codec.to(device)
        obs_dim = spaces.flatdim(observation_space)
        rng = np.random.default_rng(settings.seed)
        generator = torch.Generator().manual_seed(settings.seed)
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(settings.seed)
            model = make_fdm(obs_dim, codec, settings, fdm)
            out = codec.n if codec.discrete else codec.encoded_dim
            policy = Policy(obs_dim, out, settings.policy_hidden, discrete=codec.discrete)
        if settings.policy_init_scale != 1.0:
            policy.scale_output(settings.policy_init_scale)
        realiser = Realiser(
            observation_space, space, error, codec, model.to(device), settings,
            rng=rng, generator=generator, device=device, progress=progress,
        )  # fmt: skip
        imitator = Imitator(
            policy.to(device),
            codec,
            learning_rate=settings.learning_rate,
            batch_size=settings.batch_size,
            capacity=settings.demonstration_capacity,
            t_update=settings.t_update,
            rng=rng,
            full_batches=settings.full_batches,
            updates=settings.policy_updates,
        )
        models = cls(realiser, imitator, observation_space)
        if fdm is not None:
            models.standardise_policy()
        return models

    def standardise_policy(self) -> None:
        """Give the policy's input normaliser the FDM's state statistics."""
        self.join()
        self.imitator.policy.normaliser.load_state_dict(
            self.realiser.fdm.state_normaliser.state_dict()
        )

    def learn_model(self, env: gym.Env[Any, Any]) -> float:
        """The model-learning phase on ``env`` (see :meth:`Realiser.learn_model`); its loss."""
        loss = self.realiser.learn_model(env)
        self.standardise_policy()
        return loss

    def state_dict(self, config: dict[str, Any], counters: dict[str, Any]) -> dict[str, Any]:
        """The checkpoint: ``config``, spaces, models, optimisers, buffers, counters, RNG."""
        realiser = self.realiser
        model, policy = realiser.state_dict(), self.imitator.state_dict()
        return {
            "config": config,
            "spaces": self.spec(),
            "fdm": model["fdm"],
            "policy": policy["policy"],
            "fdm_optimizer": model["fdm_optimizer"],
            "policy_optimizer": policy["policy_optimizer"],
            "experience": model["experience"],
            "demonstrations": policy["demonstrations"],
            "model_report": realiser.report.state_dict(),
            "counters": {
                **counters,
                "skipped_nonfinite": realiser.skipped,
                "warned": sorted(realiser.warned),
            },
            "rng": {
                "numpy": realiser.rng.bit_generator.state,
                "torch": realiser.generator.get_state(),
            },
        }

    def load_state_dict(self, state: dict[str, Any]) -> dict[str, Any]:
        """Restore what :meth:`state_dict` saved; returns its counters.

        Raises:
            ValueError: When the state was saved for other spaces or network sizes.

        """
        check_spaces(state.get("spaces", {}), self.spec())
        realiser = self.realiser
        realiser.check(state)
        self.imitator.check(state)
        realiser.load_state_dict(state)
        self.imitator.load_state_dict(state)
        counters: dict[str, Any] = state["counters"]
        realiser.skipped = int(counters["skipped_nonfinite"])
        realiser.warned = set(counters.get("warned", []))
        realiser.rng.bit_generator.state = state["rng"]["numpy"]
        realiser.generator.set_state(state["rng"]["torch"])
        if "model_report" in state:  # checkpoints from before 0.2.0 have none
            realiser.report.load_state_dict(state["model_report"])
        sized = state["config"].get("error_constant")
        if np.isnan(realiser.error).any() and isinstance(sized, list):  # "auto", sized then
            realiser.error[:] = sized
        if int(counters["episodes"]):  # saved at an episode's end: its FDM update is owed
            realiser.owe_update()
        return counters


def check_arguments(
    env: gym.Env[Any, Any],
    feedback: Any,
    space: Any,
    error_constant: Any,
    candidate_bounds: Bounds,
) -> tuple[ActionCodec, np.ndarray]:
    """Check what a wrapper with an FDM is given; its action codec and error constant.

    Raises:
        TypeError, ValueError: Naming the bad argument.

    """
    check_source(feedback)
    if not isinstance(space, FeedbackSpace):
        raise TypeError(f"space must be a tips_gym.FeedbackSpace, got {type(space).__name__}")
    check_observation_space(env.observation_space)
    space.validate(env.observation_space, env.observation_space.sample())
    codec = make_codec(env.action_space, candidate_bounds)
    if isinstance(error_constant, str):
        if error_constant == AUTO:
            return codec, np.full(len(space.names), np.nan)
        raise ValueError(
            f"error_constant must be a positive number, one per feedback coordinate "
            f"{space.names}, or {AUTO!r} (sized from the exploration), got {error_constant!r}"
        )
    return codec, resolve_error_constant(error_constant, space.names)


def check_auto_error(error: np.ndarray, fdm: Any) -> None:
    """Refuse ``error_constant="auto"`` with a given FDM: there is no exploration to size it.

    Raises:
        ValueError: Saying what to give instead.

    """
    if fdm is not None and np.isnan(error).any():
        raise ValueError(
            "error_constant='auto' is sized from one step's change in the model-learning "
            "phase, which a wrapper given a trained fdm skips: give error_constant as a number "
            "or one per feedback coordinate"
        )


def config_error(error: np.ndarray) -> Any:
    """The configuration's ``error_constant``: the numbers, or ``"auto"`` until sized."""
    return AUTO if np.isnan(error).any() else error.tolist()


def settle_error(wrapper: Any) -> None:
    """After the model-learning phase: record a sized ``"auto"`` error constant."""
    if wrapper.config["error_constant"] == AUTO:
        sized = wrapper.models.realiser.error.tolist()
        wrapper._settings = dataclasses.replace(wrapper._settings, error_constant=sized)
        wrapper.config["error_constant"] = sized


def _remake(feedback: Any, space: FeedbackSpace, bounds: Bounds, progress: bool) -> dict[str, Any]:
    """The constructor's arguments that the spec records besides the configuration."""
    return {"feedback": feedback, "space": space, "candidate_bounds": bounds, "progress": progress}


def check_device(device: Any) -> None:
    """Refuse a CUDA device that this torch cannot use, saying why.

    Raises:
        ValueError: ``device`` names CUDA, but CUDA is not available (a CPU-only torch
            build, or no GPU).

    """
    try:
        kind = torch.device(device).type
    except (TypeError, RuntimeError):
        return  # the configuration's rule names what a device is
    if kind == "cuda" and not torch.cuda.is_available():
        build = "a CPU-only build" if torch.version.cuda is None else "no GPU found"
        raise ValueError(
            f"device={str(device)!r} needs CUDA, but CUDA is not available to this torch "
            f"({torch.__version__}: {build}); use device='cpu'"
        )


class ActionClip:
    """The agent's action as executed: a ``Box`` action clipped into the action space.

    The action passed to ``step`` (when no feedback replaces it) is clipped to the
    ``Box``'s bounds before it is executed, stored and reported in
    ``info["tips"]["action"]``, as Stable-Baselines3 clips its policies' actions.
    Other action spaces pass unchanged.
    """

    def __init__(self, action_space: spaces.Space[Any]) -> None:
        self.box = action_space if isinstance(action_space, spaces.Box) else None

    def __call__(self, action: Any) -> Any:
        """``action`` clipped into the Box (a new array), or unchanged."""
        box = self.box
        if box is None:
            return action
        arr = np.asarray(action, dtype=box.dtype).reshape(box.shape)
        return np.minimum(np.maximum(arr, box.low), box.high)  # np.clip costs more here


class PredictInput:
    """What ``predict`` accepts: the observation ``step``/``reset`` returned, or it flattened.

    A flat vector (from ``FlattenObservation`` outside the wrapper) is taken back to the
    observation space's form. An observation of another shape is refused. During an
    episode, a ``step`` whose last ``predict`` got values other than those the wrapper
    last returned gets one warning (:meth:`stepped`): an observation wrapper outside
    TIPSWrapper (``NormalizeObservation``) hands ``predict`` values the policy was not
    trained on. Predictions that no step follows (an evaluation on another env, between
    episodes or during one) are taken silently.
    """

    def __init__(self, observation_space: spaces.Space[Any]) -> None:
        self.space = observation_space
        self.size = spaces.flatdim(observation_space)
        self.shape = observation_space.shape if isinstance(observation_space, spaces.Box) else None
        self.warned = False
        self.other = False  # whether the last prediction was of another observation

    def __call__(self, obs: Any, last: Any) -> Any:
        """``obs`` in the observation space's form (refused, or noted for :meth:`stepped`)."""
        self.other = False
        if obs is last or isinstance(obs, Mapping):
            return obs
        arr = np.asarray(obs)
        if arr.shape != self.shape:
            if arr.shape != (self.size,):
                raise ValueError(
                    f"predict() got an observation of shape {arr.shape}; this wrapper's "
                    f"observations are {self.space} (or flattened, shape ({self.size},))"
                )
            arr = spaces.unflatten(self.space, arr)
        self.other = last is not None and not self.warned and not _same(self.space, arr, last)
        return arr

    def stepped(self) -> None:
        """A step of the episode: warn once if its prediction was of another observation."""
        if not self.other:
            return
        self.other, self.warned = False, True
        warnings.warn(
            "TIPSWrapper.step() follows a predict() of an observation other than the one its "
            "last step or reset returned. A wrapper outside TIPSWrapper that changes "
            "observations (e.g. NormalizeObservation) hands predict values the policy was "
            "not trained on: put such wrappers inside, TIPSWrapper(NormalizeObservation(env), "
            "...)",
            RuntimeWarning,
            stacklevel=4,  # stepped, _act, step, its caller
        )


def _same(space: spaces.Space[Any], obs: Any, last: Any) -> bool:
    flat = np.asarray(spaces.flatten(space, obs), dtype=np.float32)
    return bool(np.array_equal(flat, np.asarray(spaces.flatten(space, last), dtype=np.float32)))


def resolved_bounds(codec: ActionCodec) -> list[list[float]] | None:
    """The candidate bounds as configuration: ``None`` (Discrete) or ``[low, high]``."""
    return None if codec.discrete else [codec.low.tolist(), codec.high.tolist()]


def spaces_spec(
    observation_space: spaces.Space[Any], codec: ActionCodec, space: FeedbackSpace
) -> dict[str, Any]:
    """The spaces a checkpoint of a wrapper with an FDM is checked against."""
    return {
        "observation": _space_spec(observation_space),
        "action": {k: v for k, v in codec.spec().items() if k != "bounds"},
        "feedback": list(space.names),
    }


def check_spaces(saved: Any, current: dict[str, Any]) -> None:
    """Refuse a checkpoint saved for other spaces.

    Raises:
        ValueError: Naming the space that differs.

    """
    for key, value in current.items():
        if plain(saved.get(key)) != plain(value):
            raise ValueError(
                f"the checkpoint was made for {key} space {saved.get(key)}, but this env has "
                f"{value}; load it on an env with the same spaces"
            )


def rebuild(
    cls: Callable[..., Any],
    path: str | os.PathLike[str],
    env: gym.Env[Any, Any],
    feedback: Any,
    space: FeedbackSpace,
    **overrides: Any,
) -> Any:
    """A wrapper with an FDM (``cls``) rebuilt from its checkpoint (see :meth:`TIPSWrapper.load`).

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
    if "feedback" in saved and list(saved["feedback"]) != list(space.names):
        raise ValueError(
            f"the checkpoint {path} was made for a feedback space with the coordinates "
            f"{saved['feedback']}, but the given feedback space has {list(space.names)}; load "
            "it with the same FeedbackSpace"
        )
    saved_action = dict(saved.get("action", {}))
    saved_action.pop("bounds", None)
    check_spaces({**saved, "action": saved_action}, current)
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


def _space_spec(space: spaces.Space[Any]) -> dict[str, Any]:
    if isinstance(space, spaces.Dict):
        return {"type": "Dict", "spaces": {k: _space_spec(v) for k, v in space.spaces.items()}}
    assert isinstance(space, spaces.Box)
    return {"type": "Box", "shape": list(space.shape)}


def _bounds(saved: Any) -> Any:
    if saved is None:
        return None
    low, high = plain(saved)
    return (np.asarray(low, dtype=np.float32), np.asarray(high, dtype=np.float32))
