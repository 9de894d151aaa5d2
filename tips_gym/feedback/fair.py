"""Fair simulated teachers: both kinds know only where the state should go.

A person teaching a robot sees where its state is and knows where it should go; they
cannot see the expert's torques. A fair pair of teachers is built on that knowledge
alone, the *intention*: a callable ``obs -> (k,)`` giving the change of the feedback
coordinates that the teacher wants from the current state (for example the change the
expert's next state would make, or the way to a target). Both teachers perceive the
intention with the same Gaussian noise, and both pass their answer through the same
:class:`~tips_gym.feedback.teachers.NoiseModel` (probability, decay, wrong sign, delay,
one key at a time):

- :class:`FairStateTeacher` gives ``h_i = sign(c_i)`` of the perceived change ``c``
  where ``|c_i|`` exceeds its threshold: the direction to move *from the current
  state*, as the wrapper reads it (``g(s) + h·e``).
- :class:`FairActionTeacher` maps the same perceived change, turned by a small random
  "mental rotation", to the action it believes realises it through an imperfect
  internal model (an :data:`ActionModel`, e.g. kinematics without dynamics), and gives
  ``sign(a_believed - a)`` where the difference exceeds its threshold, the way D-COACH
  reads feedback. Where the internal model is wrong, so is the feedback, as a person's
  would be.

:func:`expert_intention` builds the usual intention from an expert and a look-ahead:
``g(s*') - g(s)``, the change the expert's next state would make.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from gymnasium import spaces

from tips_gym.core.protocol import Control
from tips_gym.core.spaces import FeedbackSpace, batch_of_one
from tips_gym.feedback.lookahead import Lookahead
from tips_gym.feedback.teachers import NoiseModel, _NoisyTeacher

__all__ = [
    "ActionModel",
    "FairActionTeacher",
    "FairStateTeacher",
    "Intention",
    "expert_intention",
]

#: ``obs -> (k,)``: the change of the feedback coordinates wanted from the current state.
Intention = Callable[[Any], Any]
#: ``(obs, change) -> action``: the action a teacher believes realises ``change``.
ActionModel = Callable[[Any, np.ndarray], Any]


def _check_scale(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise TypeError(f"{name} must be a number >= 0, got {value!r}")
    if not (np.isfinite(value) and value >= 0):
        raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
    return float(value)


def _no_expert(obs: Any) -> None:
    """A fair teacher has no expert action to compare with."""


class _ExpertIntention:
    """``g(s*') - g(s)``: the change the expert's next state would make (picklable)."""

    def __init__(self, expert: Callable[[Any], Any], lookahead: Lookahead, space: FeedbackSpace):
        self.expert, self.lookahead, self.space = expert, lookahead, space

    def __call__(self, obs: Any) -> np.ndarray:
        ahead = self.lookahead(self.expert(obs))
        now, then = self.space(batch_of_one(obs)), self.space(batch_of_one(ahead))
        return np.asarray(then[0] - now[0], dtype=np.float64)


def expert_intention(
    expert: Callable[[Any], Any], lookahead: Lookahead, space: FeedbackSpace
) -> Intention:
    """The intention ``g(s*') - g(s)``: where the expert's action takes the coordinates.

    Args:
        expert: ``obs -> action``, an expert of the task.
        lookahead: ``action -> next observation``, leaving the env as it was.
        space: The feedback coordinates ``g``.

    """
    if not callable(expert) or not callable(lookahead):
        raise TypeError("expert and lookahead must be callables")
    if not isinstance(space, FeedbackSpace):
        raise TypeError(f"space must be a tips_gym.FeedbackSpace, got {space!r}")
    return _ExpertIntention(expert, lookahead, space)


class _IntentionTeacher(_NoisyTeacher):
    """An intention perceived with Gaussian noise, through the shared noise pipeline."""

    def __init__(
        self,
        intention: Intention,
        threshold: Any,
        noise: str | NoiseModel,
        perception: Any,
        seed: Any,
        k: int | None,
    ) -> None:
        if not callable(intention):
            raise TypeError(f"intention must be a callable obs -> (k,) array, got {intention!r}")
        super().__init__(_no_expert, threshold, noise, seed, k=k)
        self.intention = intention
        self.perception = _check_scale("perception", perception)

    def _perceive(self, obs: Any) -> np.ndarray:
        change = np.asarray(self.intention(obs), dtype=np.float64).ravel()
        if not np.all(np.isfinite(change)):
            raise ValueError(f"the intention returned non-finite values {change.tolist()}")
        if self.perception > 0:
            change = change + self._rng.normal(0.0, self.perception, change.shape)
        return change


class FairStateTeacher(_IntentionTeacher):
    """A fair simulated teacher in state space, for TIPS.

    Gives ``h_i = sign(c_i)`` of the perceived wanted change ``c`` where ``|c_i|``
    exceeds ``threshold_i``, then applies the noise model. It never looks at the
    agent's action: like a person, it says where the state should go.

    Args:
        intention: ``obs -> (k,)``, the wanted change of the feedback coordinates (see
            :func:`expert_intention`).
        threshold: Changes at most this are not asked for: a scalar or shape ``(k,)``.
        noise: A preset of :data:`~tips_gym.feedback.teachers.NOISE_PRESETS` or a
            :class:`~tips_gym.feedback.teachers.NoiseModel`.
        perception: Standard deviation of the Gaussian noise on the perceived change, in
            the coordinates' units.
        seed: Seeds the noise RNG; :meth:`reset` does not reseed.
        k: The number of feedback coordinates, if known up front.
        hold: The HOLD band (``None``: no HOLD key, the default). Where every
            ``|c_i|`` is at most ``hold`` (the state is near where it should be) and the
            perceived change grew since the last step (the agent moves away), the teacher
            presses HOLD instead of direction keys: ``h = 0`` and :meth:`control` returns
            :attr:`~tips_gym.core.protocol.Control.HOLD`, which TIPS reads as "keep the
            state here". A HOLD press passes the noise model's answer probability (not
            its delay).

    Example:
        >>> import numpy as np
        >>> teacher = FairStateTeacher(lambda obs: np.array([0.3, -0.001]), threshold=0.01,
        ...                            noise="expert")
        >>> teacher(None, 0, {}).tolist()
        [1, 0]

    """

    def __init__(
        self,
        intention: Intention,
        *,
        threshold: Any,
        noise: str | NoiseModel = "non_expert",
        perception: float = 0.0,
        seed: Any = None,
        k: int | None = None,
        hold: float | None = None,
    ) -> None:
        super().__init__(intention, threshold, noise, perception, seed, k)
        self.hold = None if hold is None else _check_scale("hold", hold)
        self._request = Control.NONE
        self._last = np.inf  # the size of the perceived change at the last step

    def reset(self, obs: Any, info: dict[str, Any]) -> None:
        """Start an episode (see the base); no HOLD is pending."""
        super().reset(obs, info)
        self._request, self._last = Control.NONE, np.inf

    def __call__(self, obs: Any, action: Any, info: dict[str, Any]) -> np.ndarray:
        """Feedback ``h`` (int8, shape ``(k,)``): the sign of the wanted change."""
        change = self._perceive(obs)
        if self.hold is None:
            return self._deliver(change)
        size, last = float(np.linalg.norm(change)), self._last
        self._last = size
        if np.all(np.abs(change) <= self.hold) and size > last:
            h = self._deliver(np.zeros_like(change))  # the pipeline's step, no direction key
            if self._rng.random() < self.noise.probability(self.steps - 1):
                self._request = Control.HOLD
            return h
        return self._deliver(change)

    def control(self) -> Control:
        """:attr:`~tips_gym.core.protocol.Control.HOLD` on a step the teacher pressed it, once."""
        request, self._request = self._request, Control.NONE
        return request


class FairActionTeacher(_IntentionTeacher):
    """A fair simulated teacher in action space, for D-COACH.

    Perceives the same wanted change as :class:`FairStateTeacher`, turns it by a random
    angle (normal, standard deviation ``rotation`` radians) in a random plane of the
    coordinates (none when ``k`` is 1), asks its internal ``model`` which action
    realises it, and gives ``h_j = sign(a_believed_j - a_j)`` where
    ``|a_believed_j - a_j| > threshold_j``, through the same noise model.

    Args:
        intention: ``obs -> (k,)``, the wanted change of the feedback coordinates.
        model: ``(obs, change) -> action``, the teacher's belief of the action that
            realises ``change``; for Discrete actions an action index (``h = +1`` asks
            for a higher index, as :class:`~tips_gym.feedback.teachers.ActionTeacher`).
        threshold: Action differences at most this are not corrected.
        noise: A noise preset or :class:`~tips_gym.feedback.teachers.NoiseModel`.
        perception: Standard deviation of the noise on the perceived change.
        rotation: Standard deviation of the mental rotation, in radians.
        seed: Seeds the noise RNG; :meth:`reset` does not reseed.
        action_space: The env's action space; a Box fixes the number of dimensions.

    Example:
        >>> import numpy as np
        >>> model = lambda obs, change: 10.0 * change   # "push the way it should go"
        >>> teacher = FairActionTeacher(lambda obs: np.array([0.05, 0.0]), model,
        ...                             threshold=0.1, noise="expert")
        >>> teacher(None, np.array([0.0, 0.0]), {}).tolist()
        [1, 0]

    """

    def __init__(
        self,
        intention: Intention,
        model: ActionModel,
        *,
        threshold: Any,
        noise: str | NoiseModel = "non_expert",
        perception: float = 0.0,
        rotation: float = 0.0,
        seed: Any = None,
        action_space: spaces.Space[Any] | None = None,
    ) -> None:
        if not callable(model):
            raise TypeError(f"model must be a callable (obs, change) -> action, got {model!r}")
        k = int(np.prod(action_space.shape)) if isinstance(action_space, spaces.Box) else None
        super().__init__(intention, threshold, noise, perception, seed, k)
        self.model = model
        self.rotation = _check_scale("rotation", rotation)
        self.action_space = action_space

    def __call__(self, obs: Any, action: Any, info: dict[str, Any]) -> np.ndarray:
        """Feedback ``h`` (int8, one per action dimension) on the proposed ``action``."""
        change = self._turn(self._perceive(obs))
        believed = np.asarray(self.model(obs, change), dtype=np.float64).ravel()
        agent = np.asarray(action, dtype=np.float64).ravel()
        if believed.shape != agent.shape:
            raise ValueError(
                f"the internal model's action has {believed.size} dimensions but the "
                f"agent's has {agent.size}; both must have the action space's shape"
            )
        return self._deliver(believed - agent)

    def _turn(self, change: np.ndarray) -> np.ndarray:
        if self.rotation == 0 or change.size < 2:
            return change
        i, j = self._rng.choice(change.size, size=2, replace=False)
        angle = self._rng.normal(0.0, self.rotation)
        turned = change.copy()
        turned[i] = np.cos(angle) * change[i] - np.sin(angle) * change[j]
        turned[j] = np.sin(angle) * change[i] + np.cos(angle) * change[j]
        return turned
