"""Tele-operation baselines: the demonstrator drives, nothing is learnt.

The paper compares TIPS with a person tele-operating the task, in action space (the
person commands the action) and in state space (the person commands how the feedback
coordinates should change and the forward dynamics model picks the action). Both
wrappers here have the shape of :class:`~tips_gym.TIPSWrapper` and
:class:`~tips_gym.methods.dcoach.DCOACHWrapper` (``predict``, ``last_episode``, ``episodes``,
``state_dict``, ``info["tips"]``, ...), so a teaching run drives them unchanged; their
episodes' returns are the demonstrator's own, and their recorded trajectories
(``<run>/demonstrations/``) are state–action demonstrations.

- :class:`ActionTeleopWrapper` (``teleop-action``): a demonstrator ``obs -> action | None``
  (:class:`~tips_gym.feedback.teleop.KeyboardTeleop`,
  :class:`~tips_gym.feedback.teleop.GamepadTeleop`, or :class:`SimulatedDemonstrator`)
  commands the action; ``None`` holds the previous command.
- :class:`StateTeleopWrapper` (``teleop-state``): a
  :class:`~tips_gym.feedback.FeedbackSource` gives ``h`` exactly as for TIPS and the
  action is selected with the FDM exactly as in TIPS; without feedback the previous
  action is held. No policy is trained.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from concurrent.futures import Future
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from tips_gym.core.actions import make_codec
from tips_gym.core.buffers import DemonstrationBuffer, ExperienceBuffer
from tips_gym.core.checkpoint import plain, save_checkpoint
from tips_gym.core.config import IDLE, ActionTeleopConfig, StateTeleopConfig
from tips_gym.core.ensemble import DynamicsModel
from tips_gym.core.model_check import exploration_cap
from tips_gym.core.models import Policy
from tips_gym.core.protocol import FeedbackSource, TipsInfo
from tips_gym.core.realiser import Realiser
from tips_gym.core.spaces import FeedbackSpace
from tips_gym.core.teaching import TeachingWrapper
from tips_gym.core.wrapper import (
    TIPSModels,
    check_arguments,
    check_auto_error,
    config_error,
    rebuild,
    resolved_bounds,
    settle_error,
)
from tips_gym.feedback.demonstrators import (
    Demonstrator,
    ReplayDemonstrator,
    SimulatedDemonstrator,
    neutral_action,
)
from tips_gym.feedback.teleop import action_names

__all__ = [
    "IDLE",
    "TELEOP_METHODS",
    "ActionTeleopWrapper",
    "Demonstrator",
    "ReplayDemonstrator",
    "SimulatedDemonstrator",
    "StateTeleopWrapper",
    "neutral_action",
]

#: The run methods of this module.
TELEOP_METHODS = ("teleop-action", "teleop-state")

_neutral_action = neutral_action  # the wrappers' argument of the same name shadows it


def _plain_action(action: Any) -> Any:
    """An action as JSON-able config (an int or a list)."""
    if isinstance(action, np.ndarray):
        return action.tolist()
    return action


def _copy_action(action: Any) -> Any:
    return action.copy() if isinstance(action, np.ndarray) else action


# ----------------------------------------------------------------------------- action space


class ActionTeleopWrapper(TeachingWrapper):
    """Tele-operation in action space: the demonstrator's command is executed.

    At every step the demonstrator (``obs -> action``, or ``None``) is asked; a command
    is executed, ``None`` holds the previous command (at an episode's start: the neutral
    action, :func:`neutral_action`). The action passed to :meth:`step` is ignored:
    :meth:`predict` returns the held command. Nothing is learnt.

    A step counts as feedback (``feedback_steps``, ``info["tips"]["substituted"]``) when
    the demonstrator commanded something other than the neutral action (a held key, a
    stick off centre, a simulated demonstrator's change); ``info["tips"]["feedback"]``
    is then ``sign(command - neutral)`` per action dimension (``Discrete``: ``[1]``), and
    zeros otherwise. ``demonstrations`` counts the recorded state–action pairs: every
    step (held commands are the demonstrator's too).

    Args:
        env: A Gymnasium env with a Discrete or Box action space.
        demonstrator: ``obs -> action | None``; ``reset(obs, info)``, ``control()`` and
            ``close()`` are called when it has them.
        neutral_action: The action held before the first command (default: zeros, or
            the middle Discrete action).

    Example:
        >>> import gymnasium as gym
        >>> env = ActionTeleopWrapper(gym.make("CartPole-v1"), lambda obs: 1)
        >>> obs, info = env.reset(seed=0)
        >>> obs, *_, info = env.step(env.predict(obs)[0])  # the passed action is ignored
        >>> info["tips"]["action"], info["tips"]["substituted"], env.predict(obs)[0]
        (1, True, 1)

    """

    takes_agent_action = False

    def __init__(
        self,
        env: gym.Env[Any, Any],
        demonstrator: Demonstrator,
        *,
        neutral_action: Any = None,
    ) -> None:
        if not callable(demonstrator):
            raise TypeError(
                f"demonstrator must be a callable obs -> action (or None), got {demonstrator!r}"
            )
        names = tuple(action_names(env.action_space))
        codec = make_codec(env.action_space)
        neutral = _neutral_action(env.action_space, neutral_action)
        settings = ActionTeleopConfig(neutral_action=_plain_action(neutral))
        super().__init__(env, demonstrator, names, settings)
        self._codec = codec
        self._neutral = neutral
        self._discrete = isinstance(env.action_space, spaces.Discrete)
        self._held: Any = neutral

    @property
    def neutral(self) -> Any:
        """The action held before the demonstrator's first command."""
        return self._neutral

    def _action(self, obs: Any) -> Any:
        """The held command (what is executed when the demonstrator gives none)."""
        return _copy_action(self._held)

    # ------------------------------------------------------------------ the step
    def _ask(self, action: Any) -> np.ndarray:
        """The demonstrator's command (held), as ``h``: its sign from the neutral action."""
        command = self._source(self._obs)
        h = self._zero.copy()
        if command is not None:
            command = self._check(command)
            if self._discrete:
                h = np.ones(1, np.int8)
            elif not np.array_equal(command, self._neutral):
                h = np.sign(np.asarray(command, np.float64) - self._neutral).astype(np.int8)
                h = h.reshape(-1)
            self._held = command
        return h

    def _act(self, tips: TipsInfo, h: np.ndarray | None) -> None:
        tips["action"] = self._held
        tips["substituted"] = h is not None and bool(h.any())

    def _begin(self, obs: Any) -> None:
        self._held = self._neutral

    def _check(self, command: Any) -> Any:
        space = self.env.action_space
        if self._discrete:
            value = command.item() if isinstance(command, np.ndarray) else command
            if isinstance(value, bool) or not isinstance(value, int | np.integer):
                raise ValueError(
                    f"the demonstrator commanded {command!r}, not an action of {space}"
                )
            if not space.contains(np.int64(value)):
                raise ValueError(
                    f"the demonstrator commanded {command!r}, not an action of {space}"
                )
            return int(value)
        assert isinstance(space, spaces.Box)
        arr = np.asarray(command, dtype=space.dtype)
        if arr.shape != space.shape:
            raise ValueError(
                f"the demonstrator commanded an action of shape {arr.shape}; the action space "
                f"has shape {space.shape}"
            )
        return np.clip(arr, space.low, space.high)

    # ------------------------------------------------------------------ checkpoints
    def state_dict(self) -> dict[str, Any]:
        """Counters (the demonstrator's own state is checkpointed by the run)."""
        return {
            "method": "teleop-action",
            "config": self.config,
            "spaces": {"action": self._codec.spec()},
            "counters": self._counters(),  # model_ready: always
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what :meth:`state_dict` saved.

        Raises:
            ValueError: A state of another method or action space.

        """
        if state.get("method") != "teleop-action":
            raise ValueError(f"not an action tele-operation state (method {state.get('method')!r})")
        if plain(state["spaces"]["action"]) != plain(self._codec.spec()):
            raise ValueError(
                f"the state was saved for action space {state['spaces']['action']}, this env "
                f"has {self._codec.spec()}"
            )
        self._restore_counters(state["counters"])


# ----------------------------------------------------------------------------- state space


class StateTeleopWrapper(TeachingWrapper):
    """Tele-operation in state space: TIPS's action selection without a policy.

    The feedback source gives ``h`` per feedback coordinate exactly as for
    :class:`~tips_gym.TIPSWrapper` (the simulated state teacher, a keyboard), and with
    feedback the action is chosen exactly as TIPS chooses it (same selector, FDM,
    model-learning phase of ``n_exploration_steps`` and FDM updates after every
    episode). Without feedback the commanded state is held: the selector chooses the
    action whose predicted feedback coordinates stay where they are (``h = 0``). No
    policy is trained: the demonstration buffer stays empty, and :meth:`predict`
    returns the action that will be executed without feedback (at an episode's start
    the neutral action, :func:`neutral_action`).

    Takes :class:`~tips_gym.TIPSWrapper`'s arguments, ``neutral_action`` and ``idle``,
    what happens without feedback: ``"state"`` (default) holds the state as above,
    ``"hold"`` holds the previous action, ``"neutral"`` executes the neutral action
    (with ``"hold"`` a torque-controlled arm keeps the last selected torque). The
    policy's settings are accepted and unused.
    ``last_episode["demonstrations"]`` counts the recorded state–action pairs (every
    step).

    TIPS's model and selection are composed, not inherited: :attr:`models` (a
    ``TIPSModels``, as TIPS's) holds the realiser and an
    untrained policy, which keeps the checkpoint in TIPS's format.

    Example:
        >>> import gymnasium as gym
        >>> from tips_gym import FeedbackSpace
        >>> from tips_gym.feedback import NoFeedback
        >>> env = StateTeleopWrapper(gym.make("CartPole-v1"), NoFeedback(1),
        ...                          FeedbackSpace.from_indices([3]), n_exploration_steps=50,
        ...                          fdm_initial_updates=10, seed=0, progress=False)
        >>> obs, info = env.reset(seed=0)  # the first reset runs the model-learning phase
        >>> obs, *_, info = env.step(None)
        >>> info["tips"]["substituted"], env.config["idle"]
        (False, 'state')

    """

    _settings: StateTeleopConfig

    takes_agent_action = False

    def __init__(
        self,
        env: gym.Env[Any, Any],
        feedback: FeedbackSource,
        space: FeedbackSpace,
        error_constant: float | Sequence[float] = 0.1,
        n_action_samples: int = 10,
        *,
        neutral_action: Any = None,
        idle: str = "state",
        **kwargs: Any,
    ) -> None:
        fdm = kwargs.pop("fdm", None)
        progress = kwargs.pop("progress", True)
        candidate_bounds = kwargs.pop("candidate_bounds", None)
        kwargs["max_exploration_steps"] = exploration_cap(
            kwargs.get("n_exploration_steps", StateTeleopConfig.n_exploration_steps),
            kwargs.get("max_exploration_steps"),
        )
        codec, error = check_arguments(env, feedback, space, error_constant, candidate_bounds)
        check_auto_error(error, fdm)
        neutral = _neutral_action(env.action_space, neutral_action)
        settings = StateTeleopConfig(
            error_constant=config_error(error),
            candidate_bounds=resolved_bounds(codec),
            n_action_samples=n_action_samples,
            **kwargs,
            neutral_action=_plain_action(neutral),
            idle=idle,
        )
        super().__init__(env, feedback, space.names, settings)
        self._space = space
        self._error = error
        self._codec = codec
        self._neutral = neutral
        self._idle = settings.idle
        self.models = TIPSModels.build(
            env.observation_space, space, error, codec, settings, fdm, progress=progress
        )
        self._realiser = self.models.realiser
        self.model_ready = fdm is not None
        self._held: Any = neutral
        self._raw = np.zeros(codec.raw_dim, dtype=np.float32)
        self._executed: Any = neutral
        self._selected = False

    # ------------------------------------------------------------------ public
    @property
    def realiser(self) -> Realiser:
        """The FDM at work, exactly TIPS's (:class:`~tips_gym.core.realiser.Realiser`)."""
        return self._realiser

    @property
    def fdm(self) -> DynamicsModel:
        """The forward dynamics model (or ensemble)."""
        return self._realiser.fdm

    @property
    def experience(self) -> ExperienceBuffer:
        """The experience buffer E of transitions ``(s, a, s')``."""
        return self._realiser.experience

    @property
    def selector(self) -> Any:
        """The action selector, TIPS's."""
        return self._realiser.selector

    @property
    def policy(self) -> Policy:
        """TIPS's policy, kept untrained for the checkpoint's format."""
        return self.models.imitator.policy

    @property
    def demonstrations(self) -> DemonstrationBuffer:
        """TIPS's demonstration buffer, kept empty (the recorded pairs are the run's)."""
        return self.models.imitator.demonstrations

    @property
    def space(self) -> FeedbackSpace:
        """The feedback space."""
        return self._space

    @property
    def error_constant(self) -> np.ndarray:
        """``e``, one entry per feedback coordinate."""
        return self._error.copy()

    @property
    def neutral(self) -> Any:
        """The action held at an episode's start."""
        return self._neutral

    def _action(self, obs: Any) -> Any:
        """The held action (teleoperation has no policy)."""
        return _copy_action(self._held)

    def learn_model(self) -> None:
        """Run the model-learning phase now (see :meth:`tips_gym.TIPSWrapper.learn_model`).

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

    # ------------------------------------------------------------------ the step
    def _ask(self, action: Any) -> np.ndarray | None:
        """The source's feedback on the held action (the action passed is ignored)."""
        return super()._ask(self._held)

    def _act(self, tips: TipsInfo, h: np.ndarray | None) -> None:
        """With feedback: TIPS's selection; without: the held (idle) action."""
        realiser, held = self._realiser, self._held
        self._selected = False
        if h is not None and h.any() and realiser.finite:
            selection, desired = realiser.realise(h, held)
            self._selected = True
            raw = selection.action
            tips["action"] = self._codec.to_env(raw)
            tips["substituted"] = True
            tips["desired"] = desired
            tips["disagreement"] = selection.disagreement
        else:
            tips["action"] = held
            raw = self._codec.to_raw(held)
        self._raw = raw
        self._executed = tips["action"]

    def _observe(self, obs: Any, h: np.ndarray | None, done: bool) -> None:
        realiser = self._realiser
        hold = self._idle == "state" and not done
        ahead = self._selected and not done and not hold  # hold() selects first
        realiser.record(self._raw, obs, skipped=h is None, ahead=ahead)
        if hold and realiser.finite:
            self._held = self._codec.to_env(realiser.hold())  # for the next step's idle
        elif self._idle != "neutral":
            self._held = self._executed

    def _begin(self, obs: Any) -> None:
        self._held = self._neutral
        self._realiser.start(obs)

    def _learn_after_episode(self) -> float | Future[float]:
        return self._realiser.end_episode(self.episodes)

    def _between_episodes(self) -> None:
        self._realiser.explore_more(self.env)  # no policy: exploration actions only

    def _model_error(self) -> Any:
        return self._realiser.episode_error

    def _skipped(self) -> int:
        return self._realiser.skipped

    # ------------------------------------------------------------------ checkpoints
    def state_dict(self) -> dict[str, Any]:
        """TIPS's state (FDM, experience, counters, RNG), marked as a tele-operation."""
        return {**self.models.state_dict(self.config, self._counters()), "method": "teleop-state"}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what :meth:`state_dict` saved.

        Raises:
            ValueError: A state of another method, spaces or network sizes.

        """
        if state.get("method") != "teleop-state":
            raise ValueError(f"not a state tele-operation state (method {state.get('method')!r})")
        self._restore_counters(self.models.load_state_dict(state))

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
    ) -> StateTeleopWrapper:
        """Rebuild a wrapper from a checkpoint (see :meth:`tips_gym.TIPSWrapper.load`)."""
        wrapper: StateTeleopWrapper = rebuild(cls, path, env, feedback, space, **overrides)
        return wrapper
