"""Simulated teachers: an expert stands in for a person, with a model of human noise.

The state-space teacher (for TIPS) gives, per feedback coordinate,
``h_i = sign(g_i(s*) - g_i(ŝ))``, where ``s*`` is the next state after the expert's
action and ``ŝ`` the next state after the agent's. The action-space teacher (for
D-COACH) gives ``sign(a* - a)`` per action dimension. Both give nothing where the
difference is at most a threshold, and both pass their feedback through the same
:class:`NoiseModel`, so that state-space and action-space methods are compared on the
same teacher.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from tips_gym.core.credit import ReactionTime
from tips_gym.core.spaces import FeedbackSpace, batch_of_one
from tips_gym.feedback.lookahead import Lookahead, SimulatorLookahead

__all__ = [
    "NOISE_PRESETS",
    "ActionTeacher",
    "NoiseModel",
    "StateTeacher",
    "TargetTeacher",
    "resolve_noise",
]

Expert = Callable[[Any], Any]


def _check_probability(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise TypeError(f"{name} must be a number in [0, 1], got {value!r}")
    if not 0.0 <= float(value) <= 1.0:
        raise ValueError(f"{name} must be a probability in [0, 1], got {value!r}")
    return float(value)


@dataclass(frozen=True)
class NoiseModel:
    """How a simulated teacher departs from a perfect one.

    Args:
        feedback_probability: ``p0``, the probability of giving feedback at a step.
        decay: ``λ`` per step: at the teacher's ``t``-th judged step (counted across
            episodes) the probability is ``p0 * exp(-λ t)``, as in D-COACH.
        wrong_sign_probability: Each non-zero coordinate flips sign with this probability.
        delay: A fixed delay in steps: the feedback given at step ``t`` is what the
            teacher judged at step ``t - delay`` of the same episode; nothing during the
            first ``delay`` steps of an episode, and what is still delayed when the
            episode ends is dropped. The teacher declares no reaction time, so the
            wrapper credits nothing (see ``reaction_time`` for a person's).
        one_key: Keep only the coordinate with the largest difference relative to its
            threshold ("one key at a time").
        reaction_time: A person's mean reaction time in seconds: each answer is drawn
            a reaction time (:class:`~tips_gym.core.credit.ReactionTime` of this mean
            and ``reaction_spread``) and arrives that many seconds, in steps of
            ``step_seconds``, after the state it judged; answers still on their way
            when an episode ends arrive after it (``late_feedback``). The teacher
            declares the distribution (``teacher.reaction_time``), so a teaching
            wrapper can credit each answer to the states it answers. 0: at once.
        reaction_spread: The reaction time's standard deviation in seconds.
        step_seconds: The seconds a step lasts as the simulated person watches it (the
            teaching window's pace); needed with a ``reaction_time``. The presets'
            teachers take the task's pace for people when it is ``None``.

    Example:
        >>> NoiseModel(feedback_probability=0.5, decay=0.01).probability(100)
        0.18393972058572117

    """

    feedback_probability: float = 1.0
    decay: float = 0.0
    wrong_sign_probability: float = 0.0
    delay: int = 0
    one_key: bool = False
    reaction_time: float = 0.0
    reaction_spread: float = 0.0
    step_seconds: float | None = None

    def __post_init__(self) -> None:
        for name in ("feedback_probability", "wrong_sign_probability"):
            object.__setattr__(self, name, _check_probability(name, getattr(self, name)))
        decay = self.decay
        if isinstance(decay, bool) or not isinstance(decay, int | float | np.integer | np.floating):
            raise TypeError(f"decay must be a number >= 0 (per step), got {decay!r}")
        if not (math.isfinite(decay) and decay >= 0):
            raise ValueError(f"decay must be a finite number >= 0 (per step), got {decay!r}")
        object.__setattr__(self, "decay", float(decay))
        delay = self.delay
        if isinstance(delay, bool) or not isinstance(delay, int | np.integer):
            raise TypeError(f"delay must be an int number of steps >= 0, got {delay!r}")
        if delay < 0:
            raise ValueError(f"delay must be an int number of steps >= 0, got {delay!r}")
        object.__setattr__(self, "delay", int(delay))
        if not isinstance(self.one_key, bool | np.bool_):
            raise TypeError(f"one_key must be a bool, got {self.one_key!r}")
        object.__setattr__(self, "one_key", bool(self.one_key))
        reaction = ReactionTime(self.reaction_time, self.reaction_spread)  # checks both
        object.__setattr__(self, "reaction_time", reaction.mean)
        object.__setattr__(self, "reaction_spread", reaction.spread)
        if self.step_seconds is not None:
            seconds = self.step_seconds
            if isinstance(seconds, bool) or not isinstance(seconds, int | float | np.number):
                raise TypeError(f"step_seconds must be None or a number > 0, got {seconds!r}")
            if not (math.isfinite(seconds) and seconds > 0):
                raise ValueError(f"step_seconds must be None or a number > 0, got {seconds!r}")
            object.__setattr__(self, "step_seconds", float(seconds))
        if self.delay and not reaction.none:
            raise ValueError(
                "give a reaction time in seconds (reaction_time) or a fixed delay in steps "
                f"(delay), not both: got delay={self.delay}, reaction_time={reaction.mean}"
            )

    @property
    def reaction(self) -> ReactionTime:
        """``reaction_time`` and ``reaction_spread`` as a distribution."""
        return ReactionTime(self.reaction_time, self.reaction_spread)

    def probability(self, t: int) -> float:
        """Return the probability of feedback at the teacher's ``t``-th step (from 0)."""
        return self.feedback_probability * math.exp(-self.decay * t)


NOISE_PRESETS: dict[str, NoiseModel] = {
    "expert": NoiseModel(),
    "non_expert": NoiseModel(feedback_probability=0.5, wrong_sign_probability=0.1, one_key=True),
}


def resolve_noise(noise: str | NoiseModel) -> NoiseModel:
    """Return ``noise`` itself, or the preset of that name in :data:`NOISE_PRESETS`.

    Raises:
        ValueError: For an unknown preset name.
        TypeError: For anything but a str or a NoiseModel.

    """
    if isinstance(noise, NoiseModel):
        return noise
    if isinstance(noise, str):
        if noise not in NOISE_PRESETS:
            raise ValueError(
                f"unknown noise preset {noise!r}; accepted are {sorted(NOISE_PRESETS)} "
                "or a NoiseModel"
            )
        return NOISE_PRESETS[noise]
    raise TypeError(f"noise must be a preset name or a NoiseModel, got {noise!r}")


def _check_threshold(threshold: Any, k: int | None) -> np.ndarray:
    """``threshold`` as a float array: shape ``(k,)`` when ``k`` is known, else as given."""
    try:
        arr = np.array(threshold, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise TypeError(
            f"threshold must be a number or an array of numbers, got {threshold!r}"
        ) from exc
    if arr.ndim > 1 or (k is not None and arr.shape not in ((), (k,))):
        expected = "(k,)" if k is None else f"({k},)"
        raise ValueError(
            f"threshold must be a scalar or have shape {expected}, one per feedback "
            f"coordinate, got shape {arr.shape}"
        )
    if not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise ValueError(f"threshold must be finite and >= 0, got {arr.tolist()}")
    return arr if k is None else np.broadcast_to(arr, (k,)).copy()


def _signs(diff: np.ndarray, threshold: np.ndarray) -> np.ndarray:
    """``sign(diff)`` where ``|diff| > threshold``, else 0, as int8."""
    return np.where(np.abs(diff) > threshold, np.sign(diff), 0.0).astype(np.int8)


def _keep_largest(h: np.ndarray, diff: np.ndarray, threshold: np.ndarray) -> np.ndarray:
    """Keep the non-zero coordinate whose difference is largest relative to its threshold."""
    if np.count_nonzero(h) <= 1:
        return h
    magnitude = np.abs(diff)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(h != 0, magnitude / threshold, -np.inf)
    best = np.lexsort((magnitude, ratio))[-1]  # ties (zero thresholds) by magnitude
    kept = np.zeros_like(h)
    kept[best] = h[best]
    return kept


class _NoisyTeacher:
    """The expert, thresholds, noise model and RNG shared by both simulated teachers.

    Subclasses compute the raw difference for a step and call :meth:`_deliver`, which
    applies the threshold and the noise pipeline: one key, wrong sign, probability
    gate, then the delay queue.
    """

    def __init__(
        self, expert: Expert, threshold: Any, noise: str | NoiseModel, seed: Any, k: int | None
    ) -> None:
        if not callable(expert):
            raise TypeError(f"expert must be a callable obs -> action, got {expert!r}")
        self.expert = expert
        self.noise = resolve_noise(noise)
        self._threshold = _check_threshold(threshold, k)
        self._k = k
        self._rng = np.random.default_rng(seed)
        self._pending: deque[np.ndarray] = deque()
        self._reaction = self.noise.reaction
        if not self._reaction.none and self.noise.step_seconds is None:
            raise ValueError(
                "a teacher with a reaction_time needs the seconds a step lasts: give the "
                "NoiseModel a step_seconds (the presets' teachers take the task's pace)"
            )
        self._arrivals: dict[int, np.ndarray] = {}  # step of the episode -> sum of answers
        self._step = 0  # the step of the episode judged next
        self.steps = 0  # steps judged so far, across episodes
        self.given = 0  # steps at which non-zero feedback was given, across episodes

    @property
    def threshold(self) -> np.ndarray:
        """The per-coordinate thresholds (as given, until the number of coordinates is known)."""
        return self._threshold.copy()

    @property
    def reaction_time(self) -> ReactionTime | None:
        """The reaction time this teacher answers with (``None``: at once, or ``delay``)."""
        return None if self._reaction.none else self._reaction

    @property
    def step_seconds(self) -> float | None:
        """The seconds a step lasts as the teacher watches it (``noise.step_seconds``)."""
        return self.noise.step_seconds

    def reset(self, obs: Any, info: dict[str, Any]) -> None:
        """Start an episode: feedback of a fixed ``delay`` still pending is dropped."""
        self._pending.clear()
        self._arrivals.clear()
        self._step = 0

    def late_feedback(self) -> list[np.ndarray]:
        """The answers still on their way at the episode's end, one per step after it.

        A teacher with a reaction time answers the episode's last states after it
        ended; the wrapper credits them (:mod:`tips_gym.core.credit`). Empty without one.
        """
        if not self._arrivals:
            return []
        last, size = max(self._arrivals), int(self._k or 0)
        late = [self._arrival(step, size) for step in range(self._step, last + 1)]
        self.given += sum(int(h.any()) for h in late)
        return late

    def state_dict(self) -> dict[str, Any]:
        """The random state and counters, so a resumed run continues as it would have."""
        return {"rng": self._rng.bit_generator.state, "steps": self.steps, "given": self.given}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what :meth:`state_dict` saved."""
        self._rng.bit_generator.state = state["rng"]
        self.steps, self.given = int(state["steps"]), int(state["given"])

    def close(self) -> None:
        """Nothing to release."""

    def _resolve_k(self, k: int) -> None:
        if self._k is None:
            self._threshold = _check_threshold(self._threshold, k)
            self._k = k
        elif k != self._k:
            raise ValueError(
                f"this teacher gives {self._k} coordinates, but got a difference of {k}"
            )

    def _draw(self, k: int) -> tuple[float, np.ndarray]:
        """The step's random numbers: the probability gate and ``k`` sign flips."""
        return self._rng.random(), self._rng.random((k,))

    def _answers(self, gate: float) -> bool:
        """Whether the gate drawn for this step lets an answer through."""
        return bool(gate < self.noise.probability(self.steps))

    def _deliver(
        self, diff: np.ndarray, drawn: tuple[float, np.ndarray] | None = None
    ) -> np.ndarray:
        """Feedback for this step from the raw difference ``diff`` (shape ``(k,)``).

        ``drawn``: this step's :meth:`_draw`, when the caller drew it first (to skip
        working out a difference the gate drops); the random numbers are the same.
        """
        self._resolve_k(diff.size)
        h = _signs(diff, self._threshold)
        if self.noise.one_key:
            h = _keep_largest(h, diff, self._threshold)
        gate, flips = self._draw(h.size) if drawn is None else drawn
        h = np.where(flips < self.noise.wrong_sign_probability, -h, h).astype(np.int8)
        if not self._answers(gate):
            h = np.zeros_like(h)
        self.steps += 1
        if self.reaction_time is not None:
            return self._react(h)
        self._pending.append(h)
        if len(self._pending) <= self.noise.delay:
            return np.zeros_like(h)
        out = self._pending.popleft()
        self.given += int(out.any())
        return out

    def _react(self, h: np.ndarray) -> np.ndarray:
        """Send ``h`` on its way (a reaction time drawn for it); what arrives now."""
        if h.any():
            seconds = self._reaction.draw(self._rng)
            assert self.noise.step_seconds is not None
            at = self._step + self._reaction.steps(seconds, self.noise.step_seconds)
            self._arrivals[at] = self._arrivals.get(at, np.zeros(h.size, np.int64)) + h
        out = self._arrival(self._step, h.size)
        self._step += 1
        self.given += int(out.any())
        return out

    def _arrival(self, step: int, size: int) -> np.ndarray:
        """The answers arriving at ``step``: the sign of their sum (opposite ones cancel)."""
        return np.sign(self._arrivals.pop(step, np.zeros(size, np.int64))).astype(np.int8)


class StateTeacher(_NoisyTeacher):
    """A simulated teacher in state space, for TIPS.

    At each step it asks the expert for ``a*``, looks ahead to ``s*`` (after ``a*``) and
    ``ŝ`` (after the agent's proposed action) and gives
    ``h_i = sign(g_i(s*) - g_i(ŝ))`` where ``|g_i(s*) - g_i(ŝ)| > threshold_i``, then
    applies the noise model. When the agent proposes the expert's action it skips the
    look-ahead (no feedback, before noise), and so it does on a step whose answer the
    noise model's probability drops (the random numbers are drawn first, in the same
    order, so the feedback is the same as with the look-ahead; ``skip_dropped=False``
    looks ahead at every step all the same, a benchmark's reference).

    With ``horizon=k`` it instead rolls the expert ``k`` steps from the current state
    ``s`` (the look-ahead's ``rollout``) and gives ``h_i = sign(g_i(s*_k) - g_i(s))``
    where ``|g_i(s*_k) - g_i(s)| > threshold_i``: the way from the current state to where
    the expert would take it, the question the wrapper asks (``g_des = g(s) + h e``). For
    coordinates that one step barely moves (a position driven by torques), one step's
    difference is mostly the velocity's; ``k`` steps show where the state should go.

    Args:
        env: The env being taught; its simulator is copied for the look-ahead. May be
            ``None`` when ``lookahead`` is given.
        expert: A callable ``obs -> action`` that solves the task.
        space: The feedback coordinates ``g``.
        threshold: Differences at most this are not corrected: a scalar or shape ``(k,)``.
        noise: A preset name from :data:`NOISE_PRESETS` or a :class:`NoiseModel`.
        lookahead: A callable ``action -> next observation`` that leaves the env as it
            was; defaults to :class:`SimulatorLookahead` on ``env``.
        seed: Seeds the noise RNG (``np.random.default_rng``); :meth:`reset` does not
            reseed, so a run is reproducible from its seed.
        horizon: ``None`` (the next states after ``a*`` and after the agent's action) or
            ``k >= 1``: the expert's state ``k`` steps ahead against the current one (the
            look-ahead must have ``rollout(policy, obs, steps)``, as
            :class:`SimulatorLookahead` has).
        skip_dropped: Skip the look-ahead (or rollout) on a step whose answer the noise
            model drops (default); the feedback is the same either way.

    Attributes:
        steps: Steps judged so far, across episodes.
        given: Steps at which non-zero feedback was given, across episodes.

    Example:
        >>> import gymnasium as gym
        >>> from tips_gym.tasks.experts import CartPoleExpert
        >>> env = gym.make("CartPole-v1")
        >>> obs, info = env.reset(seed=0)
        >>> space = FeedbackSpace.from_indices([3], names=["pole_angular_velocity"])
        >>> teacher = StateTeacher(env, CartPoleExpert(env), space, threshold=0.0,
        ...                        noise="expert")
        >>> teacher.reset(obs, info)
        >>> CartPoleExpert(env)(obs)  # the expert pushes left ...
        0
        >>> teacher(obs, 1, info).tolist()  # ... so pushing right lowers the pole's velocity
        [1]

    """

    def __init__(
        self,
        env: gym.Env[Any, Any] | None,
        expert: Expert,
        space: FeedbackSpace,
        *,
        threshold: Any,
        noise: str | NoiseModel = "non_expert",
        lookahead: Lookahead | None = None,
        seed: Any = None,
        horizon: int | None = None,
        skip_dropped: bool = True,
    ) -> None:
        if not isinstance(space, FeedbackSpace):
            raise TypeError(f"space must be a tips_gym.FeedbackSpace, got {space!r}")
        if horizon is not None and (
            isinstance(horizon, bool) or not isinstance(horizon, int | np.integer) or horizon < 1
        ):
            raise ValueError(f"horizon must be None or an int >= 1, got {horizon!r}")
        super().__init__(expert, threshold, noise, seed, k=space.k)
        if lookahead is None:
            if env is None:
                raise ValueError("StateTeacher needs an env to look ahead in, or a lookahead=")
            lookahead = SimulatorLookahead(env)
        elif not callable(lookahead):
            raise TypeError(f"lookahead must be a callable action -> next obs, got {lookahead!r}")
        if horizon is not None and not callable(getattr(lookahead, "rollout", None)):
            raise TypeError(
                f"horizon={horizon} needs a look-ahead with rollout(policy, obs, steps), "
                f"as SimulatorLookahead has; got {lookahead!r}"
            )
        self.env = env
        self.space = space
        self.lookahead = lookahead
        self.horizon = None if horizon is None else int(horizon)
        self.skip_dropped = bool(skip_dropped)

    def __call__(self, obs: Any, action: Any, info: dict[str, Any]) -> np.ndarray:
        """Feedback ``h`` (int8, shape ``(k,)``) on the agent's proposed ``action``."""
        drawn = self._draw(self.space.k)
        dropped = self.skip_dropped and not self._answers(drawn[0])
        if self.horizon is not None:
            if dropped:
                return self._deliver(np.zeros(self.space.k), drawn)
            ahead = self.lookahead.rollout(self.expert, obs, self.horizon)  # type: ignore[attr-defined]
            return self._deliver(self._coordinates(ahead) - self._coordinates(obs), drawn)
        expert_action = self.expert(obs)
        if dropped or np.array_equal(np.asarray(action), np.asarray(expert_action)):
            diff = np.zeros(self.space.k)
        else:
            diff = self._coordinates(self.lookahead(expert_action)) - self._coordinates(
                self.lookahead(action)
            )
        return self._deliver(diff, drawn)

    def _coordinates(self, obs: Any) -> np.ndarray:
        out = self.space(batch_of_one(obs))
        if out.shape != (1, self.space.k):
            raise ValueError(
                f"the FeedbackSpace returned shape {out.shape} for a batch of one look-ahead "
                f"observation; expected (1, {self.space.k}) for {self.space.names}"
            )
        return out[0]


class ActionTeacher(_NoisyTeacher):
    """A simulated teacher in action space, for D-COACH.

    It gives ``h_j = sign(a*_j - a_j)`` per action dimension where
    ``|a*_j - a_j| > threshold_j``, with the same noise pipeline as
    :class:`StateTeacher`.

    Args:
        expert: A callable ``obs -> action`` that solves the task (continuous actions).
        threshold: A scalar or one value per (flattened) action dimension.
        noise: A preset name from :data:`NOISE_PRESETS` or a :class:`NoiseModel`.
        seed: Seeds the noise RNG; :meth:`reset` does not reseed.
        action_space: The env's ``Box`` action space; fixes the number of dimensions up
            front (else it is taken from the first action).

    Attributes:
        steps: Steps judged so far, across episodes.
        given: Steps at which non-zero feedback was given, across episodes.

    Example:
        >>> import numpy as np
        >>> teacher = ActionTeacher(lambda obs: np.array([0.5, -0.5]), threshold=0.1,
        ...                         noise="expert")
        >>> teacher(None, np.array([0.0, -0.45]), {}).tolist()
        [1, 0]

    """

    def __init__(
        self,
        expert: Expert,
        *,
        threshold: Any,
        noise: str | NoiseModel = "non_expert",
        seed: Any = None,
        action_space: spaces.Space[Any] | None = None,
    ) -> None:
        k = None
        if action_space is not None:
            if not isinstance(action_space, spaces.Box):
                raise TypeError(
                    f"ActionTeacher needs a continuous action space; accepted is a Box, got "
                    f"{action_space}"
                )
            k = int(np.prod(action_space.shape))
        super().__init__(expert, threshold, noise, seed, k=k)
        self.action_space = action_space

    def __call__(self, obs: Any, action: Any, info: dict[str, Any]) -> np.ndarray:
        """Feedback ``h`` (int8, one per action dimension) on the proposed ``action``."""
        expert_action = np.asarray(self.expert(obs), dtype=np.float64).ravel()
        agent_action = np.asarray(action, dtype=np.float64).ravel()
        if expert_action.shape != agent_action.shape:
            raise ValueError(
                f"the expert's action has {expert_action.size} dimensions but the agent's "
                f"has {agent_action.size}; both must have the action space's shape"
            )
        return self._deliver(expert_action - agent_action)


class TargetTeacher(_NoisyTeacher):
    """A simulated state-space teacher whose expert says where the state should go.

    Some experts compute the change they want directly: Gymnasium's heuristic lander
    steers toward a hover height and an angle. This teacher gives
    ``h_i = sign(c_i)`` for the expert's correction ``c = corrections(obs)`` where
    ``|c_i| > threshold_i``, through the same noise pipeline as :class:`StateTeacher`;
    it needs no look-ahead.

    Args:
        corrections: A callable ``obs -> (k,)`` signed changes of the feedback
            coordinates the expert asks for.
        expert: The expert's ``obs -> action`` (kept for the action-space teacher and
            tele-operation that share it).
        threshold: Corrections at most this are not given: a scalar or shape ``(k,)``.
        noise: A preset name from :data:`NOISE_PRESETS` or a :class:`NoiseModel`.
        seed: Seeds the noise RNG.
        k: The number of feedback coordinates, if known up front.

    Example:
        >>> import numpy as np
        >>> teacher = TargetTeacher(lambda obs: np.array([0.3, -0.01]), lambda obs: 0,
        ...                         threshold=0.05, noise="expert")
        >>> teacher(None, 0, {}).tolist()
        [1, 0]

    """

    def __init__(
        self,
        corrections: Callable[[Any], Any],
        expert: Expert,
        *,
        threshold: Any,
        noise: str | NoiseModel = "non_expert",
        seed: Any = None,
        k: int | None = None,
    ) -> None:
        if not callable(corrections):
            raise TypeError(
                f"corrections must be a callable obs -> (k,) array, got {corrections!r}"
            )
        super().__init__(expert, threshold, noise, seed, k=k)
        self.corrections = corrections

    def __call__(self, obs: Any, action: Any, info: dict[str, Any]) -> np.ndarray:
        """Feedback ``h`` (int8, shape ``(k,)``) toward the expert's targets."""
        return self._deliver(np.asarray(self.corrections(obs), dtype=np.float64).ravel())
