"""The forward dynamics model at work: learnt from experience, realising desired coordinates."""

from __future__ import annotations

import copy
import warnings
from collections.abc import Callable, Sequence
from concurrent.futures import Future
from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces

from tips_gym.core.actions import ActionCodec
from tips_gym.core.buffers import ExperienceBatch, ExperienceBuffer
from tips_gym.core.config import TIPSConfig
from tips_gym.core.ensemble import (
    DynamicsModel,
    EnsembleDynamicsModel,
    build_dynamics_model,
    members_of,
)
from tips_gym.core.exploration import DisagreementExplorer
from tips_gym.core.learners import DynamicsLearner, tail_loss
from tips_gym.core.model_check import (
    AUTO_ERROR_SCALE,
    TOO_LARGE,
    ModelReport,
    coordinate_change,
    coordinate_error,
)
from tips_gym.core.models import ForwardDynamicsModel
from tips_gym.core.progress import bar as progress_bar
from tips_gym.core.selection import (
    Predictions,
    Selection,
    UniformSelector,
    make_selector,
    torch_coordinates,
    unrealisable,
)
from tips_gym.core.spaces import FeedbackSpace, batch_unflatten
from tips_gym.core.worker import Lane, resolve, torch_threads

__all__ = ["POLICY_SHARE", "Realiser", "check_fdm", "fixed_actions", "make_fdm", "zero_mask"]

#: Between episodes, the share of exploration steps that take the policy's action (the
#: others the exploration action): the policy goes where teaching went, the exploration
#: actions try the other actions there.
POLICY_SHARE = 0.5

#: How far up the stack the realiser's warnings point: at the caller of the wrapper's
#: ``step`` or ``reset`` (step -> the method's hook -> the realiser's method -> its check).
_STEP_STACKLEVEL = 5


def zero_mask(space: FeedbackSpace, names: Any) -> np.ndarray | None:
    """Which coordinates target 0 without feedback (``zero_targets``); ``None``: none.

    Raises:
        ValueError: A name that is not one of the feedback space's coordinates.

    """
    unknown = [name for name in names if name not in space.names]
    if unknown:
        raise ValueError(
            f"zero_targets names {unknown}, which are not feedback coordinates; accepted "
            f"are names from {list(space.names)}"
        )
    return np.array([name in names for name in space.names]) if names else None


def fixed_actions(
    space: FeedbackSpace, codec: ActionCodec, pairs: Any
) -> dict[tuple[float, ...], np.ndarray]:
    """The raw action of each feedback ``h`` that takes a fixed action (``fixed_actions``).

    Raises:
        ValueError: An ``h`` without one entry per feedback coordinate, or an action
            outside the action space.

    """
    out = {}
    for h, action in pairs:
        if len(h) != space.k:
            raise ValueError(
                f"fixed_actions: h={h} has {len(h)} entries; the feedback space has {space.k} "
                f"coordinates ({list(space.names)})"
            )
        value = _fixed_action(codec, action)
        if value is None:
            raise ValueError(
                f"fixed_actions: the action {action} for h={h} is not in the action space "
                f"{codec.action_space}"
            )
        out[tuple(float(v) for v in h)] = codec.to_raw(value)
    return out


def _fixed_action(codec: ActionCodec, action: Sequence[float]) -> Any:
    """``action`` (a list of numbers) as an env action of the codec's space; ``None``: not one."""
    space = codec.action_space
    if codec.discrete:
        ok = len(action) == 1 and float(action[0]).is_integer() and space.contains(int(action[0]))
        return int(action[0]) if ok else None
    value = np.asarray(action, dtype=space.dtype)
    if value.size != codec.raw_dim or not space.contains(value.reshape(codec.shape)):
        return None
    return value.reshape(codec.shape)


class Realiser:
    """Turns desired feedback coordinates into actions with a learnt forward dynamics model.

    What TIPS and state-space tele-operation share: the FDM (:attr:`fdm`), the
    experience buffer E (:attr:`experience`) and the FDM's learner (:attr:`learner`),
    the action selector (:attr:`selector`), the model-learning phase
    (:meth:`learn_model`), the FDM update after an episode (:meth:`end_episode`), and the
    flat observation the current step starts from (:attr:`flat`, advanced by
    :meth:`record`). :meth:`realise` chooses the action for ``g(s) + h * e``,
    :meth:`hold` the one that keeps ``g(s)`` where it is.

    Args:
        observation_space: The env's observations (``Box``, or ``Dict`` of ``Box``).
        space: The feedback space.
        error: ``e``, one entry per feedback coordinate.
        codec: The action codec (candidate bounds), on ``device``.
        fdm: The FDM or ensemble, on ``device`` (see :func:`make_fdm`).
        settings: The selection, FDM-training and exploration settings.
        rng: The numpy generator of exploration and FDM batches (:attr:`rng`, shared with
            the policy's batches).
        generator: The torch generator of candidate actions (:attr:`generator`).
        device: The networks' torch device.
        progress: Progress bars in the model-learning phase.
        lane: Where the FDM update after an episode runs (default: a new overlapping
            ``Lane``).

    Attributes:
        flatten: One observation to its flat float32 vector.
        coordinates: ``g`` on a batch of flat observations, ``(n, D) -> (n, k)``.
        flat: The flat observation of the step in progress.
        finite: Whether :attr:`flat` is finite (no selection from NaN or inf).
        skipped: Steps not trained on for NaN or inf, so far.
        warned: The warnings given once already (``"unrealisable"``, ``"nonfinite"``).
        prepared_ahead: Selections whose predictions :meth:`look_ahead` made beside the
            caller.
        rng: The numpy generator it draws with.
        generator: The torch generator it draws candidates with.

    Example:
        >>> import gymnasium as gym, numpy as np, torch
        >>> from tips_gym.core.actions import make_codec
        >>> from tips_gym.core.config import TIPSConfig
        >>> env = gym.make("CartPole-v1")
        >>> settings = TIPSConfig([0.1], None, n_exploration_steps=200, fdm_initial_updates=300,
        ...                       fdm_hidden=(8,), seed=0)
        >>> codec = make_codec(env.action_space)
        >>> fdm = make_fdm(4, codec, settings)
        >>> realiser = Realiser(env.observation_space, FeedbackSpace.from_indices([3]),
        ...                     np.array([0.1]), codec, fdm, settings,
        ...                     rng=np.random.default_rng(0), generator=torch.Generator(),
        ...                     device=torch.device("cpu"), progress=False)
        >>> loss = realiser.learn_model(env)
        >>> realiser.start(env.reset(seed=0)[0])
        >>> selection, desired = realiser.realise(np.array([1]))
        >>> int(codec.to_env(selection.action)) in (0, 1)
        True

    """

    def __init__(
        self,
        observation_space: spaces.Space[Any],
        space: FeedbackSpace,
        error: np.ndarray,
        codec: ActionCodec,
        fdm: DynamicsModel,
        settings: TIPSConfig,
        *,
        rng: np.random.Generator,
        generator: torch.Generator,
        device: torch.device,
        progress: bool = True,
        lane: Lane | None = None,
    ) -> None:
        if codec.discrete and settings.exploration_between == "neutral":
            raise ValueError(
                "exploration_between='neutral' takes the middle of a Box action space; "
                "this env's actions are Discrete: use exploration_between='hold'"
            )
        obs_dim = spaces.flatdim(observation_space)
        self.lane = Lane("fdm") if lane is None else lane
        self.space = space
        self.error = error
        self.codec = codec
        self._fdm = fdm
        self.settings = settings
        self.device = device
        self.flatten = _flattener(observation_space)
        self.coordinates = _coordinates(observation_space, space)
        self.experience = ExperienceBuffer(settings.experience_capacity, obs_dim, codec.raw_dim)
        self.learner = DynamicsLearner(
            fdm, codec, settings.fdm_learning_rate, settings.fdm_batch_size
        )
        self.selector = make_selector(
            settings.selector,
            codec,
            self.coordinates,
            generator,
            n_samples=settings.n_action_samples,
            horizon=settings.horizon,
            uncertainty_weight=settings.uncertainty_weight,
            proximity_weight=settings.proximity_weight,
            norm=settings.selection_norm,
            differentiable=torch_coordinates(observation_space, space)
            if settings.selector == "gradient"
            else None,
            cem={
                "population": settings.cem_population,
                "iterations": settings.cem_iterations,
                "elites": settings.cem_elites,
            },
            gradient={
                "starts": settings.gradient_starts,
                "steps": settings.gradient_steps,
                "step_size": settings.gradient_step_size,
            },
        )
        self.flat = np.zeros(obs_dim, dtype=np.float32)
        self.finite = True
        self.skipped = 0
        self.warned: set[str] = set()
        self.rng = rng
        self.generator = generator
        self._proximity = settings.proximity_weight > 0
        self._progress = progress
        self._spread: _Spread | None = None
        self._zero = zero_mask(space, settings.zero_targets)
        self._fixed = fixed_actions(space, codec, settings.fixed_actions)
        self.report = ModelReport(space.names)
        self.episode_transitions = 0
        self.episode_error: Future[list[float]] | list[float] | None = None
        self.prepared_ahead = 0
        self._ahead: _Ahead | None = None

    @property
    def fdm(self) -> DynamicsModel:
        """The FDM (or ensemble), its pending update done.

        Predictions made ahead from it are dropped: whoever takes it may change it.
        """
        self.lane.join()
        self._ahead = None
        return self._fdm

    # ------------------------------------------------------------------ a step
    def start(self, obs: Any) -> None:
        """An episode starts at ``obs``."""
        self.flat = self.flatten(obs)
        self.finite = bool(np.isfinite(self.flat).all())
        self.episode_transitions = 0

    def realise(
        self, h: np.ndarray, action: Any = None, flat: np.ndarray | None = None
    ) -> tuple[Selection, np.ndarray]:
        """The selection that best realises ``g(s) + h * e`` from :attr:`flat`, and that goal.

        ``action`` (the agent's) is the proximity term's reference, when that is on. The
        first time the candidates' predictions of a coordinate with feedback do not
        differ, a warning says so. ``flat``: another (past) state to realise from, as
        credit assignment labels one; predictions made ahead are for :attr:`flat` only.
        An ``h`` of ``fixed_actions`` takes its fixed action (its selection's ``error``
        is NaN: no model chose it).
        """
        ahead = flat is None
        flat = self.flat if flat is None else flat
        obs = torch.as_tensor(flat, device=self.device)[None]
        desired = self.coordinates(flat[None])[0] + h * self.error
        if self._zero is not None:
            desired[self._zero & (h == 0)] = 0.0
        fixed = self._fixed.get(tuple(float(v) for v in np.ravel(h))) if self._fixed else None
        if fixed is not None:
            if ahead:
                self._ahead = None  # predictions made ahead are not needed
            return Selection(fixed.copy(), float("nan"), np.zeros(len(desired))), desired
        reference = None
        if self._proximity and action is not None:
            raw = torch.as_tensor(self.codec.to_raw(action), device=self.device)
            reference = self.codec.encode(raw[None])[0]
        self.lane.join()
        predictions = self._take_ahead() if ahead else None
        with torch_threads(self.lane.threads):
            if predictions is None:
                selection = self.selector(self._fdm, obs, desired, reference)
            else:
                assert isinstance(self.selector, UniformSelector)
                selection = self.selector.finish(predictions, desired, reference)
        self._check_realisable(h, selection.spread)
        return selection, desired

    def hold(self) -> np.ndarray:
        """The raw action whose predicted feedback coordinates stay where they are now."""
        obs = torch.as_tensor(self.flat, device=self.device)[None]
        desired = self.coordinates(self.flat[None])[0]
        self.lane.join()
        with torch_threads(self.lane.threads):
            action: np.ndarray = self.selector(self._fdm, obs, desired).action
        return action

    def record(
        self, raw: np.ndarray, obs: Any, *, skipped: bool = False, ahead: bool = False
    ) -> None:
        """Store the transition from :attr:`flat` with ``raw`` to ``obs`` in E; advance.

        A transition with NaN or inf (or ``skipped``, e.g. NaN feedback) is counted in
        :attr:`skipped` instead of stored. ``ahead``: the next step is expected to
        select (feedback tends to come in runs of steps), so its predictions are made
        now, beside the caller (:meth:`look_ahead`).
        """
        flat = self.flatten(obs)
        finite = bool(np.isfinite(flat).all())
        if finite and self.finite and np.isfinite(raw).all():
            self.experience.add(self.flat, raw, flat)
            self.episode_transitions += 1
        else:
            skipped = True
        self.skipped += skipped
        self.flat, self.finite = flat, finite
        if self._spread is not None and self._spread.owed:
            self._give(self.settings.fdm_updates_per_step)
        if ahead:
            self.look_ahead()

    def look_ahead(self) -> None:
        """Start the next selection's predictions from :attr:`flat` on :attr:`lane`.

        The candidates and the FDM's predictions for them do not depend on the
        feedback, so a step with feedback then only scores them (when the lane overlaps
        and the selector is the uniform one; otherwise nothing). The
        candidates are drawn with a copy of :attr:`generator`; :meth:`realise` takes
        them only if nothing has changed since (the observation, the FDM, the
        generator), and then advances the generator as its own draw would have, so the
        selection is the one made at once, bit for bit. :attr:`prepared_ahead` counts
        the selections that took them.
        """
        self._ahead = None
        if not (self.lane.overlap and self.finite and isinstance(self.selector, UniformSelector)):
            return
        state = self.generator.get_state()
        generator = torch.Generator()
        generator.set_state(state)
        obs = torch.as_tensor(self.flat, device=self.device)[None]
        job = self.lane.submit(self._prepare, obs, generator)
        self._ahead = _Ahead(self.flat, state, generator, job)

    def _prepare(self, obs: torch.Tensor, generator: torch.Generator) -> Predictions:
        assert isinstance(self.selector, UniformSelector)
        return self.selector.prepare(self._fdm, obs, generator)

    def _take_ahead(self) -> Predictions | None:
        """The predictions made ahead, if they are this step's (the lane joined).

        Every FDM update is given before a step's look-ahead (:meth:`_give`) or between
        episodes (a new :attr:`flat` at :meth:`start`), so the same :attr:`flat`
        means the same FDM, unless it was handed out (:attr:`fdm` drops them).
        """
        ahead, self._ahead = self._ahead, None
        if ahead is None or ahead.flat is not self.flat:
            return None
        if not torch.equal(self.generator.get_state(), ahead.state):
            return None
        self.generator.set_state(ahead.generator.get_state())
        self.prepared_ahead += 1
        return ahead.job.result()

    # ------------------------------------------------------------------ learning
    def learn_model(self, env: gym.Env[Any, Any]) -> float:
        """The model-learning phase: explore ``env`` into E, fit the FDM; its final loss.

        Raises:
            RuntimeError: When exploration gave no finite transition.

        """
        self.lane.join()
        with torch_threads(self.lane.threads):
            loss = self._learn_model(env)
        if np.isnan(self.error).any():
            self._size_error()
        self._warn_model()
        return loss

    def _size_error(self) -> None:
        """``error_constant="auto"``: :data:`AUTO_ERROR_SCALE` times one step's change."""
        change = np.asarray(self.report.change, dtype=np.float64)
        still = [n for n, c in zip(self.space.names, change, strict=True) if not c > 0]
        if still:
            raise RuntimeError(
                f"error_constant='auto' cannot be sized: the feedback coordinates {still} did "
                f"not change in {self.report.explored} exploration steps; give error_constant "
                "as a number per coordinate, or feedback coordinates that the actions move"
            )
        self.error[:] = AUTO_ERROR_SCALE * change

    def _warn_model(self) -> None:
        """Warn once when the held-out error is too large for ``e`` to be realised."""
        large = self.report.too_large(self.error, last=2)
        if not large or "model_error" in self.warned:
            return
        self.warned.add("model_error")
        warnings.warn(
            f"the forward dynamics model's held-out error on {large} exceeded "
            f"{TOO_LARGE:g} x the error constant twice in a row ({self.report.line(self.error)}): "
            "an action chosen to move a coordinate by e moves it by chance as much as by "
            "design. Raise error_constant for these coordinates, or explore longer "
            "(max_exploration_steps; keep_exploring=True explores between episodes "
            "while the error stays so).",
            RuntimeWarning,
            stacklevel=_STEP_STACKLEVEL + 1,  # called from end_episode or learn_model
        )

    def _learn_model(self, env: gym.Env[Any, Any]) -> float:
        cfg = self.settings
        cap = max(cfg.max_exploration_steps, cfg.n_exploration_steps)
        walk = _Walk(self, env, env.reset(seed=cfg.seed + 1_000_003)[0])
        with progress_bar(
            total=cap, desc="model learning: exploring", unit="step", enabled=self._progress,
            leave=False,
        ) as bar:  # fmt: skip
            walk.run(cfg.n_exploration_steps, bar)
            if not len(self.experience):
                raise RuntimeError(
                    "the exploration phase produced no finite transition to learn from"
                )
            loss = self._fit_initial()
            while walk.steps < cap and self.report.improving():
                added = walk.run(min(cfg.n_exploration_steps, cap - walk.steps), bar)
                if added:  # measured before the FDM trains on them
                    self._measure_round(walk.steps, self.experience.latest(added))
                    bar.set_postfix_str(self.report.line(self.error), refresh=False)
                loss = self._fit_initial()
        self.report.explored = walk.steps
        self.report.change = coordinate_change(self.coordinates, self.experience.all()).tolist()
        return loss

    def explore_more(
        self, env: gym.Env[Any, Any], policy: Callable[[np.ndarray], Any] | None = None
    ) -> int:
        """Between episodes: a round of exploration when the model needs it; its steps.

        Only with ``keep_exploring``. Needed when the held-out error on a feedback
        coordinate exceeded :data:`~tips_gym.core.model_check.TOO_LARGE` × ``e`` in the two latest
        measurements, the latest a teaching episode no round has answered yet, and fewer
        than ``max_exploration_steps`` steps were explored. The round (``N_e`` steps, fewer
        at the cap) resets ``env`` (seeded from the run's seed and the episode, so that a
        resumed run explores the same) and explores from its start, taking ``policy``'s action
        (flat observation to env action) at a :data:`POLICY_SHARE` of the steps, so that
        it reaches the states teaching reached; it is measured into :attr:`report` before
        the FDM trains ``fdm_initial_updates`` steps on E (normalisers kept).
        """
        if not self.settings.keep_exploring:
            return 0  # the FDM's update after the episode goes on beside the reset
        self.lane.join()
        n = self._more_needed()
        if n:
            with torch_threads(self.lane.threads):
                self._explore_round(env, n, policy)
        return n

    def _more_needed(self) -> int:
        """The steps of the round :meth:`explore_more` takes now (0: none needed)."""
        report, cfg = self.report, self.settings
        if not report.episodes:
            return 0
        answered = report.rounds[-1].get("episode") if report.rounds else None
        if answered == report.episodes[-1]["episode"]:
            return 0
        if not report.too_large(self.error, last=2):
            return 0
        return max(0, min(cfg.n_exploration_steps, cfg.max_exploration_steps - report.explored))

    def _explore_round(
        self, env: gym.Env[Any, Any], n: int, policy: Callable[[np.ndarray], Any] | None
    ) -> None:
        report, rng = self.report, self.rng
        episode = report.episodes[-1]["episode"]
        walk = _Walk(self, env, env.reset(seed=self.settings.seed + 2_000_003 + episode)[0])
        if policy is not None:
            explore = walk.explore
            walk.explore = lambda step, flat: (
                policy(flat) if rng.random() < POLICY_SHARE else explore(step, flat)
            )
        with progress_bar(
            total=n, desc="model learning: exploring between episodes", unit="step",
            enabled=self._progress, leave=False,
        ) as bar:  # fmt: skip
            added = walk.run(n, bar)
        report.explored += n
        if added:  # measured before the FDM trains on them
            self._measure_round(report.explored, self.experience.latest(added), episode)
        self.learner.train(
            self.experience,
            self.settings.fdm_initial_updates,
            rng,
            progress=self._progress,
            description="model learning: training the forward dynamics model",
        )

    def _fit_initial(self) -> float:
        """Fit the normalisers to E and train the FDM ``fdm_initial_updates`` steps."""
        cfg = self.settings
        if cfg.normalise:
            self.learner.fit_normalisers(self.experience)
        return self.learner.train(
            self.experience,
            cfg.fdm_initial_updates,
            self.rng,
            progress=self._progress,
            description="model learning: training the forward dynamics model",
        )

    def _measure_round(
        self, steps: int, fresh: ExperienceBatch, episode: int | None = None
    ) -> None:
        error = coordinate_error(self._fdm, self.codec, self.coordinates, fresh, self.device)
        change = coordinate_change(self.coordinates, fresh)
        self.report.add_round(steps, error, change, episode=episode)

    def _measure_episode(self, episode: int, batch: ExperienceBatch) -> list[float]:
        error = coordinate_error(self._fdm, self.codec, self.coordinates, batch, self.device)
        return self.report.add_episode(episode, error)

    def end_episode(self, episode: int = 0) -> float | Future[float]:
        """Update the FDM on E after an episode; its loss (NaN without updates) or its job.

        First the FDM's error on the episode's transitions, which it has not trained on
        yet, is measured into :attr:`report` as episode ``episode`` (on :attr:`lane`;
        :attr:`episode_error` is its job, or ``None`` without transitions). The batches
        are drawn now; the update runs on :attr:`lane`. With
        ``fdm_updates_per_step = m > 0`` the update is owed instead: :meth:`record` gives
        ``m`` of its gradient steps at each step of the next episode (drawing their
        batches then), so no step waits for more than ``m`` of them; an episode shorter
        than ``fdm_updates_per_episode / m`` steps cuts the owed update short at its end.
        The loss returned is then that of the update given during the episode now
        ending (NaN after the first). The first time steps were skipped for NaN or inf,
        a warning says so.
        """
        loss: float | Future[float] = float("nan")
        measured = self.episode_error
        if not isinstance(measured, Future) or measured.done():
            self._warn_model()  # the previous episode's measurement, when it is in
        n = min(self.episode_transitions, len(self.experience))
        self.episode_error = (
            self.lane.submit(self._measure_episode, episode, self.experience.latest(n))
            if n
            else None
        )
        updates = self.settings.fdm_updates_per_episode
        if self.settings.fdm_updates_per_step:
            loss = self._finish_spread()
            if updates and len(self.experience):
                self._spread = _Spread(updates)
        elif updates and len(self.experience):
            batches = self.learner.draw(self.experience, updates, self.rng)
            loss = self.lane.submit(self.learner.fit, batches, updates)
        if self.skipped and "nonfinite" not in self.warned:
            self.warned.add("nonfinite")
            warnings.warn(
                f"TIPSWrapper skipped {self.skipped} steps with NaN or inf in the observation, "
                "the feedback or the desired feedback coordinates; they were not trained on "
                "(running count in last_episode['skipped_nonfinite'])",
                RuntimeWarning,
                stacklevel=_STEP_STACKLEVEL,
            )
        return loss

    def owe_update(self) -> None:
        """Owe a whole FDM update, as after an episode's end (a checkpoint resumed there)."""
        updates = self.settings.fdm_updates_per_episode
        if self.settings.fdm_updates_per_step and updates and len(self.experience):
            self._spread = _Spread(updates)

    def _give(self, n: int) -> None:
        """Draw the batches of ``n`` owed gradient steps now and run them on :attr:`lane`.

        The lane is joined first: the steps given at the previous env step finish before
        these are queued, so at most ``n`` are ever waiting and a step that needs the
        FDM waits for no more than them (queued without bound, fast steps without
        feedback would pile up updates for the next feedback step to wait for).
        """
        spread = self._spread
        assert spread is not None
        self.lane.join()
        n = min(n, spread.owed)
        batches = self.learner.draw(self.experience, n, self.rng)
        self.lane.submit(self.learner.steps, batches, spread.losses)
        spread.owed -= n
        if not spread.owed:
            spread.loss = self.lane.submit(tail_loss, spread.losses, spread.updates)

    def _finish_spread(self) -> float | Future[float]:
        """End the owed update (cut short if steps are left); its loss (NaN: none given)."""
        spread, self._spread = self._spread, None
        if spread is None:
            return float("nan")
        given = spread.updates - spread.owed
        if spread.owed and given:  # cut short: the loss of the steps it had
            return self.lane.submit(tail_loss, spread.losses, given)
        return spread.loss

    def _explorer(self) -> Callable[[int, np.ndarray], Any]:
        """The exploration policy ``(step, flat obs) -> env action`` (``exploration=``)."""
        cfg, codec, rng = self.settings, self.codec, self.rng
        if cfg.exploration == "random":
            return lambda step, flat: codec.random(rng)
        chooser = DisagreementExplorer(codec, cfg.n_action_samples, self.generator)
        interval = cfg.exploration_interval

        def explore(step: int, flat: np.ndarray) -> Any:
            if step < interval or not len(self.experience):
                return codec.random(rng)
            if step % interval == 0:
                if cfg.normalise:
                    self.learner.fit_normalisers(self.experience)
                self.learner.train(self.experience, cfg.fdm_updates_per_episode, rng)
            assert isinstance(self.fdm, EnsembleDynamicsModel)
            return chooser(self.fdm, torch.as_tensor(flat, device=self.device)[None])

        return explore

    # ------------------------------------------------------------------ checkpoints
    def __getstate__(self) -> dict[str, Any]:
        self.lane.join()
        measured = self.episode_error  # a finished job holds a lock: keep its result
        return {
            **self.__dict__,
            "_ahead": None,  # a copy selects at once, the same
            "episode_error": measured.result() if isinstance(measured, Future) else measured,
        }

    def state_dict(self) -> dict[str, Any]:
        """The checkpoint entries ``fdm``, ``fdm_optimizer`` and ``experience``."""
        self.lane.join()
        return {
            "fdm": {"config": self.fdm.config, "state": self.fdm.state_dict()},
            "fdm_optimizer": self.learner.optimizer.state_dict(),
            "experience": self.experience.state_dict(),
        }

    def check(self, state: dict[str, Any]) -> None:
        """Refuse the entries of an FDM with another configuration.

        Raises:
            ValueError: Naming both configurations.

        """
        self.lane.join()
        if state["fdm"]["config"] != self.fdm.config:
            raise ValueError(
                f"the checkpoint's fdm has configuration {state['fdm']['config']}, "
                f"this wrapper's has {self.fdm.config}"
            )

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore the FDM, its optimiser (copied: never shared) and E.

        Raises:
            ValueError: An FDM of another configuration (see :meth:`check`).

        """
        self.check(state)
        self.fdm.load_state_dict(state["fdm"]["state"])
        self.learner.optimizer.load_state_dict(copy.deepcopy(state["fdm_optimizer"]))
        self.experience.load_state_dict(state["experience"])

    # ------------------------------------------------------------------ warnings
    def _check_realisable(self, h: np.ndarray, spread: np.ndarray) -> None:
        if "unrealisable" in self.warned:
            return
        active = h != 0
        names = tuple(n for n, a in zip(self.space.names, active, strict=True) if a)
        stuck = unrealisable(names, spread[active], self.error[active])
        if stuck:
            self.warned.add("unrealisable")
            warnings.warn(
                f"the feedback on {stuck} cannot be realised: over all candidate actions the "
                f"forward dynamics model's predictions of these coordinates differ by "
                f"{spread[active].tolist()}, less than a tenth of the error constant "
                f"{self.error[active].tolist()}. Give feedback on coordinates that respond to "
                "the action within one step (e.g. a velocity instead of a position).",
                RuntimeWarning,
                stacklevel=_STEP_STACKLEVEL,
            )


def make_fdm(
    obs_dim: int, codec: ActionCodec, settings: TIPSConfig, given: Any = None
) -> DynamicsModel:
    """The FDM a realiser starts from: a checked copy of ``given``, or a new one.

    A new one is built for the settings (``fdm_hidden``, ``fdm_members``) from torch's
    current random state: seed it first (the wrappers do, in a forked random state).

    Raises:
        TypeError, ValueError: A ``given`` model that is not a tips_gym FDM or does not
            fit the env (see :func:`check_fdm`).

    """
    if given is None:
        return build_dynamics_model(
            {
                "obs_dim": obs_dim,
                "action_dim": codec.encoded_dim,
                "hidden": settings.fdm_hidden,
                "members": settings.fdm_members,
            }
        )
    check_fdm(given, obs_dim, codec.encoded_dim, settings.fdm_members)
    model: DynamicsModel = copy.deepcopy(given)
    return model


def check_fdm(fdm: Any, obs_dim: int, action_dim: int, members: int) -> None:
    """Refuse an FDM of another kind, member count or size.

    Raises:
        TypeError: Not a :class:`ForwardDynamicsModel` or :class:`EnsembleDynamicsModel`.
        ValueError: Another member count, observation or action size.

    """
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


class _Ahead(NamedTuple):
    """A selection's predictions in the making: from where, with which draw, the job."""

    flat: np.ndarray
    state: torch.Tensor
    generator: torch.Generator
    job: Future[Predictions]


class _Spread:
    """An FDM update owed over an episode's steps: gradient steps left, losses so far."""

    def __init__(self, updates: int) -> None:
        self.updates = self.owed = updates
        self.losses: list[float] = []
        self.loss: float | Future[float] = float("nan")

    def __getstate__(self) -> dict[str, Any]:
        return {**self.__dict__, "loss": resolve(self.loss)}


class _Walk:
    """The exploration walk of the model-learning phase, continued round after round.

    Keeps the observation, the steps taken and the age of the held random action, so
    that rounds of :meth:`run` make one walk: the same steps as one run of their total.
    """

    def __init__(self, realiser: Realiser, env: gym.Env[Any, Any], obs: Any) -> None:
        self.realiser, self.env = realiser, env
        self.flat = realiser.flatten(obs)
        self.explore = realiser._explorer()
        self.steps = self.age = 0
        self.action: Any = None

    def run(self, n: int, bar: Any) -> int:
        """Take ``n`` exploration steps into E (counted on ``bar``); how many were stored."""
        r, env, added = self.realiser, self.env, 0
        period = r.settings.exploration_period
        neutral = r.settings.exploration_between == "neutral"
        for _ in range(n):
            if self.age % period == 0:  # a new action (every step unless the period > 1)
                self.action = self.explore(self.steps, self.flat)
            elif neutral:
                self.action = r.codec.neutral()
            self.age += 1
            obs, _, terminated, truncated, _ = env.step(self.action)
            nxt = r.flatten(obs)
            if np.isfinite(self.flat).all() and np.isfinite(nxt).all():
                r.experience.add(self.flat, r.codec.to_raw(self.action), nxt)
                added += 1
            else:
                r.skipped += 1
            if terminated or truncated:
                obs, _ = env.reset()
                nxt, self.age = r.flatten(obs), 0
            self.flat = nxt
            self.steps += 1
            bar.update()
        return min(added, r.experience.capacity)


# The maps below are small classes, not closures, so that a wrapper pickles.


class _Flatten:
    """One observation to its flat float32 vector (Gymnasium's order for Dicts)."""

    def __init__(self, space: spaces.Space[Any]) -> None:
        self.space = space if not isinstance(space, spaces.Box) else None

    def __call__(self, obs: Any) -> np.ndarray:
        if self.space is None:
            return np.asarray(obs, dtype=np.float32).reshape(-1)
        return np.asarray(spaces.flatten(self.space, obs), dtype=np.float32)


class _Columns:
    """``g`` of raw state dimensions on a batch of flat observations."""

    def __init__(self, indices: Any) -> None:
        self.columns = np.asarray(indices, dtype=np.intp)

    def __call__(self, flat: np.ndarray) -> np.ndarray:
        return flat[:, self.columns].astype(np.float64)


class _Mapped:
    """``g`` of a feedback space's own map on a batch of flat observations."""

    def __init__(self, obs_space: spaces.Space[Any], space: FeedbackSpace) -> None:
        self.obs_space, self.space = obs_space, space

    def __call__(self, flat: np.ndarray) -> np.ndarray:
        return self.space(batch_unflatten(self.obs_space, flat))


def _flattener(space: spaces.Space[Any]) -> Callable[[Any], np.ndarray]:
    return _Flatten(space)


def _coordinates(
    obs_space: spaces.Space[Any], space: FeedbackSpace
) -> Callable[[np.ndarray], np.ndarray]:
    """``g`` on a batch of flat observations."""
    if space.indices is not None:
        return _Columns(space.indices)
    return _Mapped(obs_space, space)
