"""Intention teachers: one intention, two interfaces, the same inputs and the same noise.

A person teaching a robot knows where its state should go next; to correct it in
action space they must also know which action gets it there. The teachers here are
built on that split:

- an :class:`Intention` says, at a step, where the feedback coordinates should go next
  (the *target*) and where the agent's proposed action would take them (the
  *outcome*), as one :class:`Moment`; it may also tell the true one-step outcome of
  other actions (:meth:`Intention.outcomes`), for a mental model that knows the
  dynamics;
- :class:`IntentionStateTeacher` (for TIPS) answers ``sign(target - outcome)`` on the
  coordinates where the outcome is off by more than the threshold: it is silent
  where the agent already does the right thing (with an intention that looks
  ``horizon`` steps ahead, on those coordinates it points from the outcome to where
  the intention has them then, ``sign(ahead - outcome)``);
- :class:`IntentionActionTeacher` (for D-COACH) answers on the same steps (the
  outcome is off), with ``sign(a_believed - a)``, where ``a_believed`` is the action its
  declared :class:`MentalModel` says realises the target: at competence 1 the exact
  inverse of the true one-step dynamics over the model's candidate actions, at 0 the
  inverse of a naive model that knows only the actions' labels, in between the action
  that minimises ``c`` times the true model's miss plus ``1 - c`` times the naive one's.

Neither teacher holds an expert: all they know of the task comes through the
intention (and, for the action teacher, its declared model). Both share the threshold
rule, the answer probability, the wrong-sign rate, the one-key rule and the reaction
time of a :class:`~tips_gym.feedback.teachers.NoiseModel`, drawn from random numbers
keyed by ``(seed, episode, step)``: two runs with the same seed meet the same noise at
the same step of the same episode, whatever the other steps did.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np
from gymnasium import spaces

from tips_gym.core.spaces import FeedbackSpace, batch_of_one
from tips_gym.feedback.lookahead import Lookahead
from tips_gym.feedback.teachers import NoiseModel, _NoisyTeacher

__all__ = [
    "ExpertIntention",
    "Intention",
    "IntentionActionTeacher",
    "IntentionStateTeacher",
    "MentalModel",
    "Moment",
    "NaiveModel",
]

#: Random numbers drawn for the sign flips at every step (the first ``k`` are used), so
#: that the reaction time drawn after them is the same for teachers of different ``k``.
_FLIPS = 16


@dataclass(frozen=True)
class Moment:
    """What both interfaces receive at a step: nothing else reaches them.

    Attributes:
        obs: The true state, as the agent observes it.
        action: The agent's proposed action.
        now: The feedback coordinates ``g(s)`` now, shape ``(k,)``.
        target: Where they should go next (the intention), shape ``(k,)``.
        outcome: Where the agent's action takes them, ``g(s')``, shape ``(k,)``.
        ahead: Where the intention has them ``horizon`` steps ahead, shape ``(k,)``;
            ``None`` for an intention of one step (``target``), or until
            :meth:`looked_ahead` has computed it with ``look``.
        look: ``() -> ahead``, for an intention that computes ``ahead`` only where an
            interface reads it (a rollout of ``horizon`` steps costs ``horizon``
            look-aheads; the action interface never reads it).

    """

    obs: Any
    action: Any
    now: np.ndarray
    target: np.ndarray
    outcome: np.ndarray
    ahead: np.ndarray | None = None
    look: Callable[[], np.ndarray] | None = field(default=None, repr=False, compare=False)

    def looked_ahead(self) -> np.ndarray | None:
        """:attr:`ahead`, computed by :attr:`look` the first time it is asked for."""
        if self.ahead is None and self.look is not None:
            object.__setattr__(self, "ahead", np.asarray(self.look(), dtype=np.float64))
            object.__setattr__(self, "look", None)
        return self.ahead

    @property
    def error(self) -> np.ndarray:
        """``target - outcome``: how far the agent's outcome is from the intention."""
        return self.target - self.outcome


@runtime_checkable
class Intention(Protocol):
    """Where the feedback coordinates should go next, and where actions take them."""

    def moment(self, obs: Any, action: Any) -> Moment:
        """The step's :class:`Moment` for the agent's proposed ``action`` at ``obs``."""

    def outcomes(self, actions: Sequence[Any]) -> np.ndarray:
        """The true ``g(s')`` after each of ``actions`` from the current state, ``(n, k)``."""


class ExpertIntention:
    """The intention ``g(s*')``: where the expert's action takes the coordinates next.

    The expert and the look-ahead stay inside: a teacher built on this intention sees
    the target and the outcomes, never the expert's action. With ``horizon = H > 1``
    the moment also holds ``ahead``, where the expert would have the coordinates ``H``
    steps from now (the expert rolled ``H`` steps through the look-ahead): where one
    step barely moves them (a fingertip carried by the arm's momentum), the way to go
    shows over a longer stretch, as a person watching the task sees it.

    Args:
        expert: ``obs -> action``, an expert of the task.
        lookahead: ``action -> next observation``, leaving the env as it was; with
            ``horizon > 1`` it also needs ``rollout(policy, obs, steps)``.
        space: The feedback coordinates ``g``.
        horizon: The steps ``ahead`` looks; 1: no ``ahead``.

    Example:
        >>> import gymnasium as gym
        >>> from tips_gym.feedback.lookahead import SimulatorLookahead
        >>> from tips_gym.tasks.experts import CartPoleExpert
        >>> env = gym.make("CartPole-v1")
        >>> obs, _ = env.reset(seed=0)
        >>> space = FeedbackSpace.from_indices([3], names=["pole_angular_velocity"])
        >>> intention = ExpertIntention(CartPoleExpert(env), SimulatorLookahead(env), space)
        >>> moment = intention.moment(obs, 0)  # the expert pushes left here too
        >>> bool((moment.target == moment.outcome).all())
        True

    """

    def __init__(
        self,
        expert: Callable[[Any], Any],
        lookahead: Lookahead,
        space: FeedbackSpace,
        horizon: int = 1,
    ) -> None:
        if not callable(expert) or not callable(lookahead):
            raise TypeError("expert and lookahead must be callables")
        if not isinstance(space, FeedbackSpace):
            raise TypeError(f"space must be a tips_gym.FeedbackSpace, got {space!r}")
        if isinstance(horizon, bool) or not isinstance(horizon, int | np.integer) or horizon < 1:
            raise ValueError(f"horizon must be an int >= 1, got {horizon!r}")
        if horizon > 1 and not callable(getattr(lookahead, "rollout", None)):
            raise TypeError(
                f"horizon={horizon} needs a look-ahead with rollout(policy, obs, steps), "
                f"got {type(lookahead).__name__}"
            )
        self._expert, self._lookahead, self.space = expert, lookahead, space
        self.horizon = int(horizon)

    def moment(self, obs: Any, action: Any) -> Moment:
        """Target and outcome at ``obs``; one look-ahead when the agent acts as the expert."""
        best = self._expert(obs)
        target = self._coordinates(self._lookahead(best))
        if np.array_equal(np.asarray(best), np.asarray(action)):
            outcome = target.copy()
        else:
            outcome = self._coordinates(self._lookahead(action))
        look = None
        if self.horizon > 1:
            look = functools.partial(self._ahead, obs)
        return Moment(obs, action, self._coordinates(obs), target, outcome, look=look)

    def _ahead(self, obs: Any) -> np.ndarray:
        """``g`` after ``horizon`` expert steps from ``obs`` (the env as it is now)."""
        rolled = self._lookahead.rollout(self._expert, obs, self.horizon)  # type: ignore[attr-defined]
        return self._coordinates(rolled)

    def outcomes(self, actions: Sequence[Any]) -> np.ndarray:
        """The true ``g(s')`` after each action, by the look-ahead."""
        return np.stack([self._coordinates(self._lookahead(a)) for a in actions])

    def _coordinates(self, obs: Any) -> np.ndarray:
        return np.asarray(self.space(batch_of_one(obs))[0], dtype=np.float64)


#: ``(moment, actions) -> (n, k)``: the outcome a naive model predicts for each action.
NaiveModel = Callable[[Moment, np.ndarray], np.ndarray]


def _check_competence(value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise TypeError(f"competence must be a number in [0, 1], got {value!r}")
    if not 0.0 <= float(value) <= 1.0:
        raise ValueError(f"competence must be a number in [0, 1], got {value!r}")
    return float(value)


class MentalModel:
    """A person's belief of which action gets the state where it should go.

    Each candidate action ``a_i`` is judged by how far its outcome would land from the
    target, ``D(x) = sum_j ((x_j - target_j) / scale_j)^2``, under the true one-step
    dynamics ``f`` (:meth:`Intention.outcomes`) and under the naive model ``f0``; the
    believed action minimises the blend of the two judgements,
    ``c * D(f(s, a_i)) + (1 - c) * D(f0(s, a_i))``, ties going to the candidate nearest
    the agent's action (the model cannot tell them apart, so the person leaves the
    action as it is). At ``c = 1`` this is the exact local inverse of the dynamics over
    the candidates, at ``c = 0`` the naive model's inverse (the true dynamics are never
    asked); where both judgements are quadratic in the action, the believed action moves
    from the one to the other as ``c`` grows.

    Args:
        competence: ``c`` in ``[0, 1]``.
        naive: ``(moment, actions) -> (n, k)``, the naive model's predicted outcomes.
        candidates: The actions the person chooses among, shape ``(n,)`` (Discrete) or
            ``(n, d)``.
        scale: The coordinates' units for the distance, a scalar or shape ``(k,)``
            (the task's error constant).
        affine: The true one-step outcome is affine in the action (torques on a
            MuJoCo arm within one step): it is measured at the zero action and at each
            unit action (``d + 1`` look-aheads) and extended to the candidates, instead
            of one look-ahead per candidate.

    Example:
        >>> import numpy as np
        >>> def naive(moment, actions):  # "the tip goes 0.1 further the way it is pushed"
        ...     return moment.outcome + 0.2 * (actions - moment.action)[:, None]
        >>> model = MentalModel(0.0, naive, candidates=[0, 1], scale=0.1)
        >>> moment = Moment(None, 0, np.zeros(1), np.array([0.2]), np.array([-0.1]))
        >>> model.believe(moment, outcomes=None)  # push right: the tip should go right
        1
        >>> [round(c, 6) for c in model.costs(moment, outcomes=None)]  # misses of 3 and 1 e
        [9.0, 1.0]

    """

    def __init__(
        self,
        competence: float,
        naive: NaiveModel,
        *,
        candidates: Any,
        scale: Any,
        affine: bool = False,
    ) -> None:
        self.competence = _check_competence(competence)
        if not callable(naive):
            raise TypeError(f"naive must be a callable (moment, actions) -> (n, k), got {naive!r}")
        self.naive = naive
        self.candidates = np.asarray(candidates)
        if self.candidates.ndim not in (1, 2) or len(self.candidates) == 0:
            raise ValueError(
                f"candidates must be a non-empty array of shape (n,) or (n, d), got shape "
                f"{self.candidates.shape}"
            )
        self.scale = np.asarray(scale, dtype=np.float64)
        if np.any(self.scale <= 0) or not np.all(np.isfinite(self.scale)):
            raise ValueError(f"scale must be finite and > 0, got {self.scale.tolist()}")
        if affine and self.candidates.ndim != 2:
            raise ValueError("affine=True needs continuous candidates of shape (n, d)")
        self.affine = bool(affine)

    def costs(
        self, moment: Moment, outcomes: Callable[[Sequence[Any]], np.ndarray] | None
    ) -> np.ndarray:
        """``c * D(f) + (1 - c) * D(f0)`` for every candidate, shape ``(n,)``."""
        naive = self._distance(self.naive(moment, self.candidates), moment.target)
        if self.competence == 0.0:
            return naive
        if outcomes is None:
            raise ValueError(f"a model of competence {self.competence} needs the true outcomes")
        true = self._distance(self._true(outcomes), moment.target)
        return self.competence * true + (1.0 - self.competence) * naive

    def believe(
        self, moment: Moment, outcomes: Callable[[Sequence[Any]], np.ndarray] | None
    ) -> Any:
        """The action this model says realises ``moment.target`` (one of the candidates)."""
        cost = self.costs(moment, outcomes)
        best = np.flatnonzero(np.isclose(cost, cost.min(), rtol=1e-9, atol=1e-12))
        if best.size > 1:
            agent = np.asarray(moment.action, dtype=np.float64)
            away = np.abs(self.candidates[best].reshape(best.size, -1) - agent.ravel()).sum(axis=1)
            best = best[[int(np.argmin(away))]]
        choice = self.candidates[int(best[0])]
        return int(choice) if self.candidates.ndim == 1 else choice.copy()

    def _distance(self, predicted: Any, target: np.ndarray) -> np.ndarray:
        """``D``: the squared distance of each predicted outcome to the target, in ``scale``."""
        return (((np.asarray(predicted, dtype=np.float64) - target) / self.scale) ** 2).sum(axis=1)

    def _true(self, outcomes: Callable[[Sequence[Any]], np.ndarray]) -> np.ndarray:
        if not self.affine:
            return np.asarray(outcomes(list(self.candidates)), dtype=np.float64)
        d = self.candidates.shape[1]
        probes = np.vstack([np.zeros(d), np.eye(d)]).astype(self.candidates.dtype)
        measured = np.asarray(outcomes(list(probes)), dtype=np.float64)
        base, gains = measured[0], measured[1:] - measured[0]  # (k,), (d, k)
        return base + self.candidates.astype(np.float64) @ gains


class _IntentionInterface(_NoisyTeacher):
    """One interface on an intention: the moment, then the shared threshold and noise."""

    def __init__(
        self, intention: Intention, threshold: Any, noise: str | NoiseModel, seed: Any,
        k: int | None,
    ) -> None:  # fmt: skip
        if not isinstance(intention, Intention):
            raise TypeError(
                f"intention must have moment(obs, action) and outcomes(actions), got {intention!r}"
            )
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int | np.integer)):
            raise TypeError(f"seed must be None or an int >= 0, got {seed!r}")
        if seed is not None and seed < 0:
            raise ValueError(f"seed must be None or an int >= 0, got {seed!r}")
        super().__init__(_no_expert, threshold, noise, seed, k=k)
        self.intention = intention
        if seed is None:
            seed = int(np.random.SeedSequence().generate_state(1)[0])
        self.seed = int(seed)
        self.episode = -1  # the episode judged now (reset starts the next)
        self._t = 0  # the step of the episode judged next

    def reset(self, obs: Any, info: dict[str, Any]) -> None:
        """Start the next episode: its noise is keyed by the episode's number."""
        super().reset(obs, info)
        self.episode += 1
        self._t = 0

    def state_dict(self) -> dict[str, Any]:
        """Counters (and the episode's number), so a resumed run meets the same noise."""
        return {**super().state_dict(), "episode": self.episode, "t": self._t}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what :meth:`state_dict` saved."""
        super().load_state_dict(state)
        self.episode, self._t = int(state.get("episode", -1)), int(state.get("t", 0))

    def __call__(self, obs: Any, action: Any, info: dict[str, Any]) -> np.ndarray:
        """Feedback ``h`` (int8) on the agent's proposed ``action``."""
        rng = np.random.default_rng([self.seed, max(self.episode, 0), self._t])
        self._t += 1
        self._rng = rng  # the reaction time is drawn from the step's numbers too
        gate, flips = rng.random(), rng.random(_FLIPS)
        size = self._size()
        drawn = (gate, flips[:size] if size <= _FLIPS else rng.random(size))
        if not self._answers(gate):
            return self._deliver(np.zeros(size), drawn)
        return self._deliver(self.difference(self.intention.moment(obs, action)), drawn)

    def difference(self, moment: Moment) -> np.ndarray:
        """The raw difference whose sign (beyond the threshold) is the answer."""
        raise NotImplementedError

    def _size(self) -> int:
        if self._k is None:
            raise ValueError("this teacher needs its number of coordinates up front (k)")
        return int(self._k)


def _no_expert(obs: Any) -> None:
    """An intention teacher has no expert action to compare with."""


class IntentionStateTeacher(_IntentionInterface):
    """The state interface, for TIPS: ``sign(target - outcome)`` where the outcome is off.

    Args:
        intention: The task's :class:`Intention`.
        threshold: An outcome off by at most this (per coordinate) is not corrected.
        noise: A preset of :data:`~tips_gym.feedback.teachers.NOISE_PRESETS` or a
            :class:`~tips_gym.feedback.teachers.NoiseModel`.
        seed: Keys the random numbers with the episode and the step.
        k: The number of feedback coordinates.

    Example:
        >>> import numpy as np
        >>> class Fixed:
        ...     def moment(self, obs, action):
        ...         outcome = np.array([0.0 if action == 1 else -0.2])
        ...         return Moment(obs, action, np.zeros(1), np.array([0.0]), outcome)
        ...     def outcomes(self, actions):
        ...         raise AssertionError("the state interface needs no dynamics")
        >>> teacher = IntentionStateTeacher(Fixed(), threshold=0.01, noise="expert", k=1)
        >>> teacher.reset(None, {})
        >>> teacher(None, 0, {}).tolist(), teacher(None, 1, {}).tolist()
        ([1], [0])

    """

    def __init__(
        self,
        intention: Intention,
        *,
        threshold: Any,
        noise: str | NoiseModel = "non_expert",
        seed: int | None = None,
        k: int,
    ) -> None:
        super().__init__(intention, threshold, noise, seed, k)

    def difference(self, moment: Moment) -> np.ndarray:
        """``target - outcome``; with ``ahead``, ``ahead - outcome`` where that is off.

        With a horizon the outcome is judged as before (off where ``target - outcome``
        exceeds the threshold), and the answer points where the coordinates should be
        ``horizon`` steps from now, from where the agent's action takes them.
        """
        error = np.asarray(moment.error, dtype=np.float64).ravel()
        off = np.abs(error) > self._threshold
        if not off.any():
            return np.zeros_like(error)  # silent: no need to look ahead
        ahead = moment.looked_ahead()
        if ahead is None:
            return error
        toward = np.asarray(ahead, dtype=np.float64).ravel() - moment.outcome.ravel()
        return np.where(off, toward, 0.0)


class IntentionActionTeacher(_IntentionInterface):
    """The action interface, for D-COACH: the same intention through a declared model.

    On a step where the agent's outcome is off by more than ``outcome_threshold`` on
    some coordinate (the state interface's rule), it gives
    ``h_j = sign(a_believed_j - a_j)`` where ``|a_believed_j - a_j|`` exceeds
    ``threshold_j``; ``a_believed`` is ``model.believe`` of the moment. For Discrete
    actions ``h = +1`` asks for a higher index.

    Args:
        intention: The task's :class:`Intention` (the state teacher's).
        model: The declared :class:`MentalModel`.
        outcome_threshold: The state interface's threshold: where the outcome is off by
            at most this on every coordinate, no answer.
        threshold: Action differences at most this are not corrected.
        noise: A noise preset or :class:`~tips_gym.feedback.teachers.NoiseModel`.
        seed: Keys the random numbers with the episode and the step.
        action_space: The env's action space (fixes the number of dimensions).

    """

    def __init__(
        self,
        intention: Intention,
        model: MentalModel,
        *,
        outcome_threshold: Any,
        threshold: Any,
        noise: str | NoiseModel = "non_expert",
        seed: int | None = None,
        action_space: spaces.Space[Any],
    ) -> None:
        if not isinstance(model, MentalModel):
            raise TypeError(f"model must be a MentalModel, got {model!r}")
        if isinstance(action_space, spaces.Box):
            k = int(np.prod(action_space.shape))
        elif isinstance(action_space, spaces.Discrete):
            k = 1
        else:
            raise TypeError(f"accepted action spaces are Box and Discrete, got {action_space}")
        super().__init__(intention, threshold, noise, seed, k)
        self.model = model
        self.outcome_threshold = np.asarray(outcome_threshold, dtype=np.float64)
        self.action_space = action_space

    def believe(self, moment: Moment) -> Any:
        """The action the model believes realises the moment's target."""
        return self.model.believe(moment, self.intention.outcomes)

    def difference(self, moment: Moment) -> np.ndarray:
        """``a_believed - a`` where the outcome is off, else zeros."""
        agent = np.asarray(moment.action, dtype=np.float64).ravel()
        if not np.any(np.abs(moment.error) > self.outcome_threshold):
            return np.zeros_like(agent)
        believed = np.asarray(self.believe(moment), dtype=np.float64).ravel()
        if believed.shape != agent.shape:
            raise ValueError(
                f"the model's action has {believed.size} dimensions but the agent's has "
                f"{agent.size}; both must have the action space's shape"
            )
        return believed - agent
