"""The teaching wrappers' base: one skeleton of episodes and steps for every method."""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from collections.abc import Mapping, Sequence
from concurrent.futures import Future
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
import torch
from gymnasium.envs.registration import EnvSpec

from tips_gym.core.config import Config
from tips_gym.core.credit import CreditAssigner, control_period, declared, step_seconds
from tips_gym.core.observations import sb3_predict
from tips_gym.core.protocol import UNDO_SECONDS, Control, NoFeedback, TipsInfo, check_feedback
from tips_gym.core.worker import resolve

__all__ = ["EpisodeStats", "TeachingWrapper", "check_source"]

_NAN = float("nan")
#: Steps of history an undo may reach (``UNDO_SECONDS`` at up to 1000 steps a second).
_UNDO_REACH = 3000


class EpisodeStats:
    """The counters of the episode in progress, which ``last_episode`` summarises.

    Attributes:
        steps: Steps taken.
        reward: The sum of the env's rewards (``last_episode["return"]``).
        feedback_steps: Steps whose action feedback (or a command) chose.
        policy_loss: The sum of the policy's training losses.
        policy_updates: The policy's gradient steps (the loss is averaged over them).
        pending: The jobs still adding to ``policy_loss`` (see :meth:`settle`).

    """

    __slots__ = ("feedback_steps", "pending", "policy_loss", "policy_updates", "reward", "steps")

    def __init__(self) -> None:
        self.steps = 0
        self.reward = 0.0
        self.feedback_steps = 0
        self.policy_loss = 0.0
        self.policy_updates = 0
        self.pending: list[Future[Any]] = []

    def settle(self) -> None:
        """Wait for the :attr:`pending` jobs (raising what one raised); forget them."""
        pending, self.pending = self.pending, []
        for job in pending:
            job.result()

    def __getstate__(self) -> dict[str, Any]:
        self.settle()
        return {name: getattr(self, name) for name in self.__slots__ if name != "pending"}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.pending = []
        for name, value in state.items():
            setattr(self, name, value)


class TeachingWrapper(gym.Wrapper[Any, Any, Any, Any], gym.utils.RecordConstructorArgs):
    """What every teaching method shares: episodes, asking the source, ``info["tips"]``.

    One step: refuse without an open episode; ask the source (:meth:`_ask`) and take its
    control request; let the method choose the executed action and learn from the
    feedback (:meth:`_act`, whose learning may still run beside the env's step, see
    :mod:`tips_gym.core.worker`); step the env; count; let the method record the transition
    (:meth:`_observe`); a control request ``END_EPISODE`` or ``QUIT`` truncates the
    episode (``QUIT`` also sets :attr:`quit_requested`); report ``info["tips"]``
    (:class:`~tips_gym.core.protocol.TipsInfo`); close an ended episode. A reset closes
    the open episode (when it had a step), runs :meth:`learn_model` until
    :attr:`model_ready` (afterwards :meth:`_between_episodes`), and starts the next one
    (:meth:`_begin`, the source's ``reset``).

    :meth:`predict` has Stable-Baselines3's signature and returns ``(action, state)``;
    it checks the observation against the observation space first.

    A subclass checks its arguments, calls ``super().__init__`` and implements
    :meth:`_action`, :meth:`state_dict` and :meth:`load_state_dict`, and those hooks it
    needs: :meth:`_ask`, :meth:`_act`, :meth:`_observe`, :meth:`_begin`,
    :meth:`_learn_after_episode`, :meth:`_between_episodes`, :meth:`learn_model`,
    :meth:`_recorded`,
    :meth:`_skipped`.

    Args:
        env: The env to teach on.
        source: The feedback source (or demonstrator); its ``control()``, where it has
            one, is asked once per step after the feedback.
        feedback_names: One name per entry of ``h`` (``info["tips"]["feedback"]``).
        settings: The method's checked configuration; ``config`` is its JSON form.
        remake: The constructor's arguments that are objects, not settings (the source,
            the feedback space), by parameter name; they replace :attr:`config`'s
            entries of the same name. With :attr:`config` they make the
            wrapper's :attr:`spec`, so that ``gym.make(wrapper.spec)`` builds the same
            wrapper on a new env, sharing these objects.

    Attributes:
        config: The settings as plain JSON values (run folders store them).
        episodes: Finished episodes.
        total_steps: Steps over all episodes.
        last_episode: The summary of the last finished episode: ``episode``, ``return``,
            ``steps``, ``feedback_steps``, ``feedback_rate``, ``policy_loss`` (mean; NaN
            without updates), ``fdm_loss`` (NaN without an FDM), ``demonstrations``
            (state–action pairs recorded so far), ``skipped_nonfinite``, ``model_error``
            (the FDM's error per feedback coordinate on the episode's transitions, measured
            before it trains on them; ``None`` without an FDM).
        quit_requested: Whether the source asked to quit (``Control.QUIT``).
        model_ready: Whether the preparation before teaching (:meth:`learn_model`) is done.

    Example:
        A method that, with feedback, executes ``h`` itself:

        >>> import dataclasses
        >>> import gymnasium as gym
        >>> from tips_gym.core.config import Config
        >>> from tips_gym.feedback import NoFeedback
        >>> @dataclasses.dataclass(frozen=True)
        ... class Settings(Config):
        ...     pass
        >>> class Echo(TeachingWrapper):
        ...     def _action(self, obs):
        ...         return 0
        ...     def _act(self, tips, h):
        ...         if h is not None and h.any():
        ...             tips["action"], tips["substituted"] = int(h[0] > 0), True
        >>> env = Echo(gym.make("CartPole-v1"), NoFeedback(1), ["push"], Settings())
        >>> obs, info = env.reset(seed=0)
        >>> action, _ = env.predict(obs)
        >>> obs, *_, info = env.step(action)
        >>> info["tips"]["substituted"], env.total_steps, env.feedback_names
        (False, 1, ('push',))

    """

    #: Whether ``step``'s action is the agent's proposal that the source judges; the
    #: tele-operations ignore it (the demonstrator acts), so it may be ``None`` there.
    takes_agent_action = True
    #: Whether the method labels past states with feedback that came late (credit
    #: assignment, :mod:`tips_gym.core.credit`): it then implements :meth:`_credited`.
    credits_late_feedback = False

    def __init__(
        self,
        env: gym.Env[Any, Any],
        source: Any,
        feedback_names: Sequence[str],
        settings: Config,
        *,
        remake: Mapping[str, Any] | None = None,
    ) -> None:
        gym.Wrapper.__init__(self, env)
        self._settings = settings
        self.config: dict[str, Any] = settings.to_dict()
        # Not deep-copied: the spec shares the source and space (a teacher holds its env).
        gym.utils.RecordConstructorArgs.__init__(
            self, _disable_deepcopy=True, **{**self.config, **(remake or {})}
        )
        self._source = source
        self._control = getattr(source, "control", None)
        self._names = tuple(feedback_names)
        self._k = len(self._names)
        self._zero = np.zeros(self._k, dtype=np.int8)
        self.episodes = 0
        self.total_steps = 0
        self._last_episode: dict[str, Any] = {}
        self._closing: tuple[Any, ...] | None = None
        self.quit_requested = False
        self.model_ready = True
        self._episode_open = False
        self._obs: Any = None
        self._info: dict[str, Any] = {}
        self._stats = EpisodeStats()
        self._credit: CreditAssigner[Any] | None = None
        self._given: deque[int] = deque(maxlen=_UNDO_REACH)  # demonstrations after each step
        self._pace = False  # whether the source's pace is read at every step (see reset)
        #: The signals the source gave after the last episode's end (see ``late_feedback``).
        self.late_feedback: list[np.ndarray] = []
        self._finite_actions = self.takes_agent_action and isinstance(
            env.action_space, gym.spaces.Discrete | gym.spaces.MultiDiscrete
        )
        self._tuple_actions = isinstance(env.action_space, gym.spaces.Tuple)

    # ------------------------------------------------------------------ public
    @property
    def settings(self) -> Config:
        """The typed configuration (frozen); :attr:`config` is its JSON form."""
        return self._settings

    @property
    def feedback(self) -> Any:
        """The feedback source (or demonstrator)."""
        return self._source

    @property
    def feedback_names(self) -> tuple[str, ...]:
        """One name per entry of ``h``, ``info["tips"]["feedback"]``."""
        return self._names

    @property
    def spec(self) -> EnvSpec | None:  # type: ignore[override]  # Wrapper.spec is a property
        """The env's spec with this wrapper added: ``gym.make(wrapper.spec)`` re-makes it.

        The re-made wrapper has the same settings on a new env and shares the feedback
        source and space objects (a source that watches its own env, such as a
        simulated teacher with look-ahead, keeps watching the old one: build such a
        wrapper anew, e.g. with :func:`tips_gym.presets.make_wrapper`). With any source
        but :class:`~tips_gym.core.protocol.NoFeedback` the spec is ``nondeterministic``:
        the source's answers, and the models learning from them, change what a step
        executes, so a seeded reset does not repeat a step.
        """
        spec = super().spec
        if spec is None or spec.nondeterministic or isinstance(self._source, NoFeedback):
            return spec
        self._cached_spec = dataclasses.replace(spec, nondeterministic=True)
        return self._cached_spec

    @property
    def last_episode(self) -> dict[str, Any]:
        """The summary of the last finished episode (see the class's attributes).

        Reading it waits for that episode's learning still running beside the env.
        """
        if self._closing is not None:
            self._last_episode = _summary(*self._closing)
            self._closing = None
        return self._last_episode

    @last_episode.setter
    def last_episode(self, value: dict[str, Any]) -> None:
        self._last_episode, self._closing = value, None

    def learn_model(self) -> None:
        """Prepare for teaching (the first :meth:`reset` calls it); here, nothing."""

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[Any, Any]:
        """The action the agent proposes, Stable-Baselines3's way: ``(action, state)``.

        ``observation`` is one observation of the env's observation space (then the
        action is the env's: an ``int`` for ``Discrete``, an array for ``Box``) or a
        batch of them (an array of actions), so
        ``stable_baselines3.common.evaluation.evaluate_policy(wrapper, env)`` works. The
        policies are deterministic and not recurrent: ``deterministic`` and
        ``episode_start`` change nothing, and ``state`` comes back as given.

        Raises:
            TypeError: ``observation`` is not numbers (e.g. ``None``) or not a dict for
                ``Dict`` observations.
            ValueError: Its shape is neither the space's nor a batch of it, or it holds
                NaN or inf.

        """
        return sb3_predict(self._action, self.observation_space, observation, state)

    def _action(self, obs: Any) -> Any:
        """The action the agent proposes for one checked observation (the env's action)."""
        raise NotImplementedError

    def action_policy(self) -> torch.nn.Module:
        """The learnt policy as one torch module: flat observations in, env actions out.

        A copy (:class:`~tips_gym.core.action_policy.ActionPolicy`) with the input
        standardisation and the action decoding inside; it matches :meth:`predict`, and
        compiles with ``torch.jit.script`` and exports to ONNX.

        Raises:
            TypeError: The method learns no policy (tele-operation).

        """
        raise TypeError(f"{type(self).__name__} learns no policy; there is none to export")

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to continue teaching."""
        raise NotImplementedError

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what :meth:`state_dict` saved."""
        raise NotImplementedError

    # ------------------------------------------------------------------ gymnasium API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Close the open episode, prepare when needed (:meth:`learn_model`), start one."""
        if self._episode_open and self._stats.steps:
            self._end_episode()
        self._episode_open = False
        if not self.model_ready:
            self.learn_model()
        else:
            self._between_episodes()
        obs, info = self.env.reset(seed=seed, options=options)
        self._obs, self._info = obs, info
        self._stats = EpisodeStats()
        self._credit = self._credit_assigner()
        self._begin(obs)
        self._episode_open = True
        reset = getattr(self._source, "reset", None)
        if callable(reset):
            reset(obs, info)
        return obs, info

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """Ask the source about ``action``, execute the method's choice, learn, report.

        Beside ``info["tips"]``, ``info`` has the keys gym-hil and LeRobot's
        human-in-the-loop tools read: ``"is_intervention"`` (``info["tips"]["substituted"]``:
        the teacher's correction or the demonstrator replaced the agent's action) and
        ``"teleop_action"`` (the action executed, ``info["tips"]["action"]``).
        """
        if not self._episode_open:
            raise RuntimeError("call reset() before step(), and after an episode ends")
        if type(action) is tuple and not self._tuple_actions:
            _refuse_prediction(action)
        if self._finite_actions and not self.action_space.contains(action):
            raise ValueError(f"action {action!r} is not in the env's {self.action_space}")
        h = self._ask(action)
        control = _control(self._control()) if self._control is not None else Control.NONE
        tips: TipsInfo = {
            "feedback": self._zero.copy() if h is None else h,  # each info owns its array
            "substituted": False,
            "action": action,
            "desired": None,
            "control": control.value,
            "disagreement": 0.0,
        }
        self._act(tips, h)
        obs, reward, terminated, truncated, info = self.env.step(tips["action"])
        if control is Control.END_EPISODE or control is Control.QUIT:
            truncated = True
            self.quit_requested = control is Control.QUIT
        done = terminated or truncated
        self.total_steps += 1
        stats = self._stats
        stats.steps += 1
        stats.reward += float(reward)
        stats.feedback_steps += tips["substituted"]
        self._observe(obs, h, done)
        if control is Control.UNDO:
            self._take_back()
        self._given.append(self._added())
        info["tips"] = tips
        info["is_intervention"] = tips["substituted"]  # gym-hil's keys, for LeRobot's tools
        info["teleop_action"] = tips["action"]
        self._obs, self._info = obs, info
        if done:
            self._end_episode()
        return obs, reward, terminated, truncated, info

    def close(self) -> None:
        """Close the source (when it can be) and the env."""
        close = getattr(self._source, "close", None)
        if callable(close):
            close()
        super().close()

    # ------------------------------------------------------------------ hooks
    def _ask(self, action: Any) -> np.ndarray | None:
        """The feedback ``h`` on this step (``None``: NaN or inf, skipped).

        By default the source's answer about ``action``, checked
        (:func:`~tips_gym.core.protocol.check_feedback`).
        """
        return check_feedback(self._source(self._obs, action, self._info), self._k)

    def _act(self, tips: TipsInfo, h: np.ndarray | None) -> None:
        """Choose the executed action and learn from ``h``, filling in ``tips``.

        ``tips`` arrives with the agent's ``action`` and no substitution; a method that
        substitutes sets ``action``, ``substituted`` (and ``desired``, ``disagreement``
        where it has them). By default the agent's action is executed.
        """

    def _observe(self, obs: Any, h: np.ndarray | None, done: bool) -> None:
        """After the env's step (counters updated): record the transition, learn.

        ``done``: the episode ends with this step.
        """

    def _begin(self, obs: Any) -> None:
        """An episode starts with ``obs`` (before the source's ``reset``)."""

    def _between_episodes(self) -> None:
        """What a method does between episodes, before the next reset (nothing here)."""

    def _learn_after_episode(self) -> float | Future[float]:
        """Learn at an episode's end; returns the FDM's loss (NaN: none), or its job."""
        return _NAN

    def _model_error(self) -> Any:
        """The FDM's held-out error per feedback coordinate on the episode just ended.

        A list, its job, or ``None`` (by default: no FDM).
        """
        return None

    def _recorded(self) -> int:
        """State–action pairs recorded so far (by default every step)."""
        return self.total_steps

    def _skipped(self) -> int:
        """Steps not trained on for NaN or inf so far (by default none)."""
        return 0

    # ------------------------------------------------------------------ checkpoints
    def _counters(self) -> dict[str, Any]:
        """The counters a checkpoint keeps: ``episodes``, ``total_steps``, ``model_ready``."""
        return {
            "episodes": self.episodes,
            "total_steps": self.total_steps,
            "model_ready": self.model_ready,
        }

    def _restore_counters(self, counters: dict[str, Any]) -> None:
        self.episodes = int(counters["episodes"])
        self.total_steps = int(counters["total_steps"])
        self.model_ready = bool(counters["model_ready"])

    # ------------------------------------------------------------------ credit assignment
    @property
    def crediting(self) -> bool:
        """Whether this episode's feedback is credited to the past states it answers.

        True for a method that credits late feedback, with ``credit_assignment`` on, when
        the source declares a reaction time (``source.reaction_time``, a
        :class:`~tips_gym.core.credit.ReactionTime` other than none); then a step's
        feedback still chooses the step's executed action, but the demonstrations are
        the credited past states' (see :mod:`tips_gym.core.credit`).
        """
        return self._credit is not None

    def _credit_assigner(self) -> CreditAssigner[Any] | None:
        if not (self.credits_late_feedback and getattr(self._settings, "credit_assignment", False)):
            return None
        reaction = declared(self._source)
        if reaction.none:
            return None
        # A window paces its source once it is built: whether to follow it, per episode.
        self._pace = getattr(self._source, "step_seconds", None) is not None
        return CreditAssigner(reaction, step_seconds(self._source, self.env), self._k)

    def _credit_step(self, record: Any, h: np.ndarray | None) -> None:
        """Push this step's record and signal; label the past steps decided now."""
        assert self._credit is not None
        seconds = self._source.step_seconds if self._pace else None
        for past, credited in self._credit.push(record, h, seconds):
            self._credited(past, credited)

    def _credit_rest(self) -> None:
        """The episode ended: credit the source's late signals, label what is left."""
        late = getattr(self._source, "late_feedback", None)
        checked = [check_feedback(h, self._k) for h in late()] if callable(late) else []
        signals = [h.copy() for h in checked if h is not None]  # NaN or inf: skipped
        self.late_feedback = signals
        if self._credit is None:
            return
        self._credit.late(signals)
        for past, credited in self._credit.flush():
            self._credited(past, credited)
        self._credit = None

    def _credited(self, record: Any, h: np.ndarray) -> None:
        """Learn from the credited feedback ``h`` of a past step, given its record."""
        raise NotImplementedError

    # ------------------------------------------------------------------ undo
    def _take_back(self) -> None:
        """``Control.UNDO``: remove the demonstrations of the last ``UNDO_SECONDS``.

        Counted in steps of the source's pace (else the env's control period); the
        credit still waiting for past states is dropped too. What was executed stays.
        """
        seconds = getattr(self._source, "step_seconds", None) or control_period(self.env)
        steps = min(math.ceil(UNDO_SECONDS / (seconds or 1 / 30)), len(self._given))
        before = self._given[-steps] if steps else self._added()
        if self._credit is not None:
            self._credit.forget()
        self._remove_newest(self._added() - before)
        self._given = deque((min(g, before) for g in self._given), maxlen=_UNDO_REACH)

    def _added(self) -> int:
        """Demonstrations given so far (a method that keeps none: 0)."""
        return 0

    def _remove_newest(self, n: int) -> None:
        """Take the ``n`` newest demonstrations back out of the method's buffer."""

    # ------------------------------------------------------------------ episodes
    def _end_episode(self) -> None:
        self._episode_open = False
        self._credit_rest()
        fdm_loss = self._learn_after_episode()
        self._closing = (
            self.episodes, self._stats, fdm_loss, self._recorded(), self._skipped(),
            self._model_error(),
        )  # fmt: skip
        self.episodes += 1

    def __getstate__(self) -> dict[str, Any]:
        self.last_episode  # noqa: B018  # settles the learning still running
        return self.__dict__.copy()


def _summary(
    episode: int,
    stats: EpisodeStats,
    fdm_loss: float | Future[float],
    recorded: int,
    skipped: int,
    model_error: Any = None,
) -> dict[str, Any]:
    """``last_episode`` of a finished episode, once its learning is done."""
    stats.settle()
    return {
        "episode": episode,
        "return": stats.reward,
        "steps": stats.steps,
        "feedback_steps": stats.feedback_steps,
        "feedback_rate": stats.feedback_steps / max(stats.steps, 1),
        "policy_loss": stats.policy_loss / stats.policy_updates if stats.policy_updates else _NAN,
        "fdm_loss": resolve(fdm_loss),
        "demonstrations": recorded,
        "skipped_nonfinite": skipped,
        "model_error": model_error.result() if isinstance(model_error, Future) else model_error,
    }


def _control(value: Any) -> Control:
    if not isinstance(value, Control):
        raise TypeError(
            f"a feedback source's control() must return a tips_gym.feedback.Control (such as "
            f"Control.NONE or Control.END_EPISODE), got {value!r}"
        )
    return value


def check_source(feedback: Any) -> None:
    """Refuse what is not a :class:`~tips_gym.feedback.FeedbackSource`.

    Raises:
        TypeError: Naming the methods it lacks.

    """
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


def _refuse_prediction(action: tuple[Any, ...]) -> None:
    """Refuse the ``(action, state)`` pair that ``predict`` returns, given as an action."""
    kinds = ", ".join(type(part).__name__ for part in action)
    raise TypeError(
        f"step() was given a tuple ({kinds}), not an action: predict(obs) returns "
        "(action, state) as Stable-Baselines3 does; step with the action alone: "
        "env.step(env.predict(obs)[0])"
    )
