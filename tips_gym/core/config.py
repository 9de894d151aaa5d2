"""The teaching wrappers' settings as typed configurations, checked by one set of rules.

Each setting is a dataclass field whose type declares its :class:`Rule`
(``batch_size: PositiveInt = 32``; :data:`PositiveInt`, :data:`NonNegativeInt`,
:data:`Sizes`, :data:`LearningRate`, :data:`NonNegativeNumber`, :data:`PositiveNumber`,
:func:`choice`, :data:`Device`, :data:`Seed`): the same rule gives the same check and the
same message in every wrapper. A configuration is frozen and holds plain JSON values;
``wrapper.config`` is its :meth:`Config.to_dict`, which run folders store.

Settings that can only be checked against the env (the error constant, the candidate
bounds, the neutral action) are resolved by the wrapper first (:func:`error_constant`,
:func:`~tips_gym.core.actions.make_codec`, ...) and declared :data:`Resolved`.

Example:
    >>> config = DCOACHConfig(error_constant=[0.5], batch_size=16, seed=0)
    >>> config.batch_size, config.to_dict()["policy_hidden"]
    (16, [32, 32])
    >>> DCOACHConfig(error_constant=[0.5], policy_hidden=(0,))
    Traceback (most recent call last):
    ...
    ValueError: policy_hidden must be a sequence of positive ints, got (0,)

"""

from __future__ import annotations

import dataclasses
import typing
from collections.abc import Callable, Sequence
from typing import Annotated, Any

import numpy as np
import torch

from tips_gym.core.exploration import BETWEEN, EXPLORATIONS
from tips_gym.core.selection import NORMS, SELECTORS

__all__ = [
    "DEVICE",
    "FLAG",
    "IDLE",
    "NAMES",
    "NON_NEGATIVE_INT",
    "NON_NEGATIVE_NUMBER",
    "POSITIVE_INT",
    "POSITIVE_NUMBER",
    "RATE",
    "REFUSED",
    "RESOLVED",
    "SEED",
    "SIZES",
    "ActionTeleopConfig",
    "Config",
    "DCOACHConfig",
    "Device",
    "Flag",
    "LearningRate",
    "Names",
    "NonNegativeInt",
    "NonNegativeNumber",
    "PositiveInt",
    "PositiveNumber",
    "Resolved",
    "Rule",
    "Seed",
    "Sizes",
    "StateTeleopConfig",
    "TIPSConfig",
    "choice",
    "error_constant",
]

#: What state-space tele-operation executes without feedback (``idle=``).
IDLE = ("state", "hold", "neutral")

# ----------------------------------------------------------------------------- the rules


class Rule:
    """How one setting is checked: what it accepts, and the plain value it is stored as.

    Args:
        accepts: What is accepted, for the message (``"an int >= 1"``).
        convert: ``value -> plain value``; raises ``TypeError`` or ``ValueError`` (or
            returns :data:`REFUSED`) for a value it does not accept.

    Example:
        >>> Rule("an int >= 1", lambda v: int(v) if v >= 1 else REFUSED)("batch_size", 0)
        Traceback (most recent call last):
        ...
        ValueError: batch_size must be an int >= 1, got 0

    """

    __slots__ = ("accepts", "convert")

    def __init__(self, accepts: str, convert: Callable[[Any], Any]) -> None:
        self.accepts = accepts
        self.convert = convert

    def __call__(self, name: str, value: Any) -> Any:
        """``value`` as stored, or a ``ValueError`` naming ``name``, the value and the rule."""
        try:
            plain = self.convert(value)
        except (TypeError, ValueError, RuntimeError, AssertionError) as exc:
            raise ValueError(f"{name} must be {self.accepts}, got {value!r}") from exc
        if plain is REFUSED:
            raise ValueError(f"{name} must be {self.accepts}, got {value!r}")
        return plain

    def __repr__(self) -> str:
        return f"Rule({self.accepts!r})"


#: What a rule's ``convert`` returns for a value it does not accept.
REFUSED: Any = object()


def _is_int(value: Any) -> bool:
    return isinstance(value, int | np.integer) and not isinstance(value, bool)


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float | np.number) and not isinstance(value, bool)


def _int_at_least(minimum: int) -> Rule:
    return Rule(
        f"an int >= {minimum}",
        lambda v: int(v) if _is_int(v) and v >= minimum else REFUSED,
    )


def _sizes(value: Any) -> Any:
    if not isinstance(value, Sequence) or isinstance(value, str):
        return REFUSED
    if not all(_is_int(v) and v > 0 for v in value):
        return REFUSED
    return [int(v) for v in value]


def _names(value: Any) -> Any:
    if not isinstance(value, Sequence) or isinstance(value, str):
        return REFUSED
    if not all(isinstance(v, str) and v for v in value) or len(set(value)) != len(value):
        return REFUSED
    return [str(v) for v in value]


def _fixed_actions(value: Any) -> Any:
    if not isinstance(value, Sequence) or isinstance(value, str):
        return REFUSED
    out: list[Any] = []
    for pair in value:
        if not isinstance(pair, Sequence) or isinstance(pair, str) or len(pair) != 2:
            return REFUSED
        h, action = pair
        if not isinstance(h, Sequence) or isinstance(h, str) or not any(h):
            return REFUSED
        if not all(_is_int(v) and v in (-1, 0, 1) for v in h):
            return REFUSED
        raw = [action] if _is_number(action) else action
        if not isinstance(raw, Sequence) or not raw or not all(_is_number(v) for v in raw):
            return REFUSED
        out.append([[int(v) for v in h], [float(v) for v in raw]])
    if len({tuple(h) for h, _ in out}) != len(out):
        return REFUSED
    return out


def _number(*, strictly_positive: bool) -> Rule:
    def convert(value: Any) -> Any:
        if not _is_number(value) or not np.isfinite(value):
            return REFUSED
        ok = value > 0 if strictly_positive else value >= 0
        return float(value) if ok else REFUSED

    return Rule(f"a finite number {'> 0' if strictly_positive else '>= 0'}", convert)


def _choice(choices: Sequence[str]) -> Rule:
    options = tuple(choices)
    return Rule(
        f"one of {list(options)}",
        lambda v: str(v) if isinstance(v, str) and v in options else REFUSED,
    )


def _device(value: Any) -> str:
    name = str(torch.device(value))
    torch.empty(1, device=value)
    return name


def _seed(value: Any) -> Any:
    if value is None:
        return int(np.random.default_rng().integers(2**31))
    return int(value) if _is_int(value) and 0 <= value <= MAX_SEED else REFUSED


#: The largest seed (torch's generators take 64-bit seeds; offsets are added to it).
MAX_SEED = 2**63 - 1
#: An int >= 1: a count, a size, an interval.
POSITIVE_INT = _int_at_least(1)
#: An int >= 0: steps or updates that may be none.
NON_NEGATIVE_INT = _int_at_least(0)
#: A sequence of positive ints (hidden layer sizes), stored as a list.
SIZES = Rule("a sequence of positive ints", _sizes)
#: A learning rate: a number in (0, 1).
RATE = Rule("a number in (0, 1)", lambda v: float(v) if _is_number(v) and 0 < v < 1 else REFUSED)
#: A finite number >= 0 (a weight).
NON_NEGATIVE_NUMBER = _number(strictly_positive=False)
#: A finite number > 0 (a step size).
POSITIVE_NUMBER = _number(strictly_positive=True)
#: A torch device (``"cpu"``, ``"cuda:0"``, a ``torch.device``), stored as its name.
DEVICE = Rule("a torch device such as 'cpu'", _device)
#: A seed: an int >= 0, or ``None`` for a random one (drawn once, then stored).
SEED = Rule("an int in [0, 2**63) (or None for a random one)", _seed)
#: A sequence of distinct non-empty names (of feedback coordinates), stored as a list.
NAMES = Rule("a sequence of distinct coordinate names", _names)
#: ``[h, action]`` pairs: feedback ``h`` (-1, 0 or 1 per coordinate, not all 0) that
#: takes a fixed action (a number or a list of numbers), each ``h`` once; stored as lists.
FIXED_ACTIONS = Rule(
    "a sequence of [h, action] pairs, h a list of -1, 0 and 1 (not all 0, each h once) "
    "and action a number or a list of numbers",
    _fixed_actions,
)
#: True or False.
FLAG = Rule("True or False", lambda v: v if isinstance(v, bool) else REFUSED)
#: Checked against the env by the wrapper before the configuration is made; kept as given.
RESOLVED = Rule("checked by the wrapper", lambda v: v)


def choice(*choices: str) -> Rule:
    """The rule of a setting that takes one of ``choices``."""
    return _choice(choices)


PositiveInt = Annotated[int, POSITIVE_INT]
NonNegativeInt = Annotated[int, NON_NEGATIVE_INT]
Sizes = Annotated[Sequence[int], SIZES]
LearningRate = Annotated[float, RATE]
NonNegativeNumber = Annotated[float, NON_NEGATIVE_NUMBER]
PositiveNumber = Annotated[float, POSITIVE_NUMBER]
Device = Annotated[str, DEVICE]
Names = Annotated[Sequence[str], NAMES]
Flag = Annotated[bool, FLAG]
FixedActions = Annotated[Sequence[Any], FIXED_ACTIONS]
Seed = Annotated[int, SEED]
Resolved = Annotated[Any, RESOLVED]


def error_constant(
    value: Any, names: Sequence[str], *, dtype: type[np.floating[Any]] = np.float64
) -> np.ndarray:
    """``e``: one positive finite number per feedback coordinate (a number is broadcast).

    Args:
        value: A number or one per coordinate.
        names: The feedback coordinates' names (for the count and the messages).
        dtype: The array's type (the methods keep the one they compute with).

    Raises:
        ValueError: Not numbers (text included), the wrong count, or one not finite and
            positive.

    """
    names = tuple(names)
    if isinstance(value, str | bytes) or (
        isinstance(value, Sequence) and any(isinstance(v, str | bytes) for v in value)
    ):
        raise ValueError(
            f"error_constant must be a positive number or one per feedback coordinate "
            f"{names}, got {value!r} (text such as '0.1' is not a number)"
        )
    try:
        arr = np.asarray(value, dtype=dtype)
    except (TypeError, ValueError) as exc:
        raise ValueError(
            f"error_constant must be a positive number or one per feedback coordinate "
            f"{names}, got {value!r}"
        ) from exc
    if arr.ndim == 0:
        arr = np.full(len(names), arr, dtype=dtype)
    if arr.shape != (len(names),):
        raise ValueError(
            f"error_constant must be a number or have one entry per feedback coordinate "
            f"{names} (shape ({len(names)},)), got shape {arr.shape}"
        )
    if not np.all(np.isfinite(arr)) or not np.all(arr > 0):
        raise ValueError(f"error_constant must be finite and positive, got {arr.tolist()}")
    return arr


# ----------------------------------------------------------------------------- the configurations


@dataclasses.dataclass(frozen=True)
class Config:
    """Base of the typed configurations: every field is checked by the rule it declares.

    A field declares its rule in its type (``batch_size: PositiveInt = 32``, or
    ``Annotated[str, choice(...)]``). Fields are checked in declaration order when the
    configuration is made; the first bad one raises a ``ValueError`` that names it, the
    bad value and what is accepted. Then :meth:`check` looks at combinations.
    """

    def __post_init__(self) -> None:
        for name, rule in _rules(type(self)):
            object.__setattr__(self, name, rule(name, getattr(self, name)))
        self.check()

    def check(self) -> None:
        """Refuse settings that are valid alone but not together (none here)."""

    def to_dict(self) -> dict[str, Any]:
        """The settings as plain JSON values, in declaration order (``wrapper.config``)."""
        return {f.name: _copy(getattr(self, f.name)) for f in dataclasses.fields(self)}

    @classmethod
    def names(cls) -> tuple[str, ...]:
        """The settings' names, in declaration order."""
        return tuple(f.name for f in dataclasses.fields(cls))

    @classmethod
    def rules(cls) -> dict[str, Rule]:
        """Each setting's rule, by name."""
        return dict(_rules(cls))


_RULES: dict[type[Config], tuple[tuple[str, Rule], ...]] = {}


def _rules(cls: type[Config]) -> tuple[tuple[str, Rule], ...]:
    """The rule of each field of ``cls``, in declaration order (read once per class)."""
    if cls not in _RULES:
        hints = typing.get_type_hints(cls, include_extras=True)
        out = []
        for f in dataclasses.fields(cls):
            found = [m for m in getattr(hints[f.name], "__metadata__", ()) if isinstance(m, Rule)]
            if len(found) != 1:
                raise TypeError(f"{cls.__name__}.{f.name} must declare one Rule in its type")
            out.append((f.name, found[0]))
        _RULES[cls] = tuple(out)
    return _RULES[cls]


def _copy(value: Any) -> Any:
    """A JSON value, nested lists copied (a wrapper's ``config`` is its own)."""
    return [_copy(v) for v in value] if isinstance(value, list) else value


@dataclasses.dataclass(frozen=True)
class TIPSConfig(Config):
    """:class:`~tips_gym.TIPSWrapper`'s settings (see its arguments for their meaning).

    ``error_constant`` (one per feedback coordinate, :func:`error_constant`) and
    ``candidate_bounds`` (``None`` for Discrete actions, else ``[low, high]``) are
    resolved by the wrapper.
    """

    error_constant: Resolved
    candidate_bounds: Resolved
    n_action_samples: PositiveInt = 10
    n_exploration_steps: NonNegativeInt = 500
    max_exploration_steps: NonNegativeInt = 4000  # the wrapper: 8 x n_exploration_steps
    keep_exploring: Flag = False
    batch_size: PositiveInt = 32
    fdm_batch_size: PositiveInt = 64
    t_update: PositiveInt = 10
    fdm_initial_updates: NonNegativeInt = 2000
    fdm_updates_per_episode: NonNegativeInt = 200
    fdm_updates_per_step: NonNegativeInt = 0
    experience_capacity: PositiveInt = 100_000
    demonstration_capacity: PositiveInt = 20_000
    fdm_hidden: Sizes = (64, 64)
    policy_hidden: Sizes = (32, 32)
    learning_rate: LearningRate = 5e-3
    fdm_learning_rate: LearningRate = 1e-3
    seed: Seed = None  # type: ignore[assignment]  # None: a random seed, drawn once
    device: Device = "cpu"
    selector: Annotated[str, choice(*SELECTORS)] = "uniform"
    horizon: PositiveInt = 1
    fdm_members: PositiveInt = 1
    uncertainty_weight: NonNegativeNumber = 0.0
    proximity_weight: NonNegativeNumber = 0.0
    exploration: Annotated[str, choice(*EXPLORATIONS)] = "random"
    exploration_interval: PositiveInt = 100
    cem_population: PositiveInt = 100
    cem_iterations: PositiveInt = 10
    cem_elites: PositiveInt = 10
    gradient_starts: PositiveInt = 16
    gradient_steps: PositiveInt = 10
    gradient_step_size: PositiveNumber = 0.1
    zero_targets: Names = ()
    fixed_actions: FixedActions = ()
    policy_updates: PositiveInt = 1
    policy_init_scale: PositiveNumber = 1.0
    full_batches: Flag = False
    exploration_period: PositiveInt = 1
    exploration_between: Annotated[str, choice(*BETWEEN)] = "hold"
    selection_norm: Annotated[str, choice(*NORMS)] = "l2"
    normalise: Flag = True
    credit_assignment: Flag = True

    def check(self) -> None:
        """Refuse settings that are valid alone but not together."""
        if self.exploration_period > 1 and self.exploration != "random":
            raise ValueError(
                "exploration_period spaces out random exploration actions: it needs "
                f"exploration='random' (got exploration={self.exploration!r}, "
                f"exploration_period={self.exploration_period})"
            )
        if self.exploration == "disagreement" and self.fdm_members < 2:
            raise ValueError(
                "exploration='disagreement' needs an FDM ensemble: set fdm_members >= 2 "
                f"(got {self.fdm_members})"
            )
        if self.cem_elites > self.cem_population:
            raise ValueError(
                f"cem_elites ({self.cem_elites}) must not exceed cem_population "
                f"({self.cem_population})"
            )


@dataclasses.dataclass(frozen=True)
class StateTeleopConfig(TIPSConfig):
    """:class:`~tips_gym.methods.teleoperation.StateTeleopWrapper`'s: TIPS's, and two more.

    ``neutral_action`` is resolved by the wrapper (an int, or a list for Box actions);
    ``idle`` is one of :data:`IDLE`.
    """

    neutral_action: Resolved = None
    idle: Annotated[str, choice(*IDLE)] = "state"


@dataclasses.dataclass(frozen=True)
class DCOACHConfig(Config):
    """:class:`~tips_gym.methods.dcoach.DCOACHWrapper`'s settings (see its arguments).

    ``error_constant`` (one per action dimension, :func:`error_constant`) is resolved by
    the wrapper.
    """

    error_constant: Resolved
    policy_hidden: Sizes = (32, 32)
    learning_rate: LearningRate = 5e-3
    batch_size: PositiveInt = 32
    t_update: PositiveInt = 10
    buffer_capacity: PositiveInt = 5_000
    n_normalisation_steps: NonNegativeInt = 500
    credit_assignment: Flag = True
    seed: Seed = None  # type: ignore[assignment]  # None: a random seed, drawn once


@dataclasses.dataclass(frozen=True)
class ActionTeleopConfig(Config):
    """:class:`~tips_gym.methods.teleoperation.ActionTeleopWrapper`'s settings.

    ``neutral_action`` is resolved by the wrapper (an int, or a list for Box actions).
    """

    neutral_action: Resolved
