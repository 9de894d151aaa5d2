"""A user study's protocol: a TOML file, read and checked before anyone sits down.

A protocol names the study, its task(s), its conditions (any registered method with
its preset or overrides), how many episodes each condition teaches (or a stop rule),
the practice episodes, the counterbalancing of the conditions' order, the evaluation of
what each condition produced, the questionnaire, the consent text and, for simulated
participants, how their noise varies. :func:`load` reads one; every problem is a
``ValueError`` that names the entry, what it holds and what is accepted. The reference
with every key is on the docs page "Running a user study".

>>> protocol = parse('''
... name = "pilot"
... tasks = ["CartPole-v1"]
... [[conditions]]
... name = "tips"
... method = "tips"
... episodes = 5
... [[conditions]]
... name = "dcoach"
... method = "dcoach"
... episodes = 5
... ''')
>>> [c.name for c in protocol.conditions], protocol.order.scheme
(['tips', 'dcoach'], 'latin-square')
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
import sys
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tips_gym import presets
from tips_gym.core.config import RESOLVED, error_constant
from tips_gym.feedback.teachers import NoiseModel
from tips_gym.methods import registry as methods
from tips_gym.runs.person import MODES
from tips_gym.runs.tlx import LikertItem
from tips_gym.study.counterbalance import SCHEMES

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

__all__ = [
    "Condition",
    "Order",
    "Protocol",
    "ProtocolError",
    "Questionnaire",
    "Simulated",
    "StopRule",
    "condition_names",
    "load",
    "parse",
]

#: What a study's and a condition's name may hold (they name folders).
NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_-]{0,63}")
#: The noise parameters a simulated participant may have, and their kinds.
NOISE_FIELDS = {
    "feedback_probability": float,
    "decay": float,
    "wrong_sign_probability": float,
    "delay": int,
    "one_key": bool,
    "reaction_time": float,
    "reaction_spread": float,
    "step_seconds": float,
}


class ProtocolError(ValueError):
    """A protocol that cannot be run (the message names the entry and what is accepted)."""


@dataclass(frozen=True)
class StopRule:
    """Teach until the episode's normalised return stops improving.

    Teaching stops after ``patience`` episodes in a row without a new best return
    (better than the best so far by more than ``min_delta``), and at ``max_episodes``.
    """

    patience: int = 3
    min_delta: float = 0.02
    max_episodes: int = 20


@dataclass(frozen=True)
class Condition:
    """One condition: a method, its settings and how long it is taught."""

    name: str
    method: str
    episodes: int
    stop: StopRule | None = None
    practice_episodes: int = 0
    overrides: dict[str, Any] = field(default_factory=dict)
    instructions: str = ""
    fps: float | None = None

    @property
    def most_episodes(self) -> int:
        """The episodes the condition's run is given (the stop rule may end it sooner)."""
        return self.stop.max_episodes if self.stop is not None else self.episodes


@dataclass(frozen=True)
class Order:
    """How each participant's order of conditions is chosen (:mod:`.counterbalance`)."""

    scheme: str = "latin-square"
    seed: int = 0


@dataclass(frozen=True)
class Questionnaire:
    """What is asked after every condition."""

    tlx: bool = True
    weighting: bool = True
    likert: tuple[LikertItem, ...] = ()

    @property
    def asks(self) -> bool:
        """Whether anything is asked at all."""
        return self.tlx or bool(self.likert)


@dataclass(frozen=True)
class Simulated:
    """Simulated participants: the teacher model and the range of each noise parameter.

    ``noise`` maps a :class:`~tips_gym.feedback.teachers.NoiseModel` field to a value
    or a ``[low, high]`` range; each participant draws a value from every range
    (uniformly, seeded by the participant's index).
    """

    teacher_model: str = "fair"
    noise: dict[str, Any] = field(
        default_factory=lambda: {
            "feedback_probability": [0.3, 0.8],
            "wrong_sign_probability": [0.0, 0.2],
            "one_key": True,
        }
    )


@dataclass(frozen=True)
class Protocol:
    """A checked protocol (see the module's docstring)."""

    name: str
    tasks: tuple[str, ...]
    conditions: tuple[Condition, ...]
    order: Order = Order()
    evaluation_episodes: int = 5
    questionnaire: Questionnaire = Questionnaire()
    consent: str = ""
    seed: int = 0
    countdown: float = 3.0
    device: str = "keyboard"
    simulated: Simulated = Simulated()
    text: str = ""

    def condition(self, name: str) -> Condition:
        """The condition called ``name``."""
        for condition in self.conditions:
            if condition.name == name:
                return condition
        raise ValueError(f"{name!r} is not a condition of {self.name}")


def condition_names(text: str) -> list[str]:
    """The condition names of a protocol's TOML text, in its order, without checking it.

    Raises:
        ValueError: Not TOML, or no ``[[conditions]]`` with names.

    """
    try:
        return [str(c["name"]) for c in tomllib.loads(text)["conditions"]]
    except (tomllib.TOMLDecodeError, KeyError, TypeError) as exc:
        raise ValueError(f"no condition names in the protocol: {exc!r}") from None


def load(path: str | os.PathLike[str]) -> Protocol:
    """Read and check the protocol file ``path``.

    Raises:
        ProtocolError: Not readable, not TOML, or an entry that cannot be run.

    """
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ProtocolError(f"cannot read the protocol {path}: {exc.strerror or exc}") from exc
    try:
        return parse(text)
    except ProtocolError as exc:
        raise ProtocolError(f"{path}: {exc}") from None


def parse(text: str) -> Protocol:
    """Check a protocol's TOML text (see :func:`load`)."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ProtocolError(f"not valid TOML: {exc}") from None
    _keys(data, "the protocol", {"name", "tasks", "conditions", "order", "evaluation",
                                 "questionnaire", "consent", "seed", "window", "simulated"},
          required={"name", "tasks", "conditions"})  # fmt: skip
    window = _table(data, "window", {"countdown", "input"})
    return Protocol(
        name=_name(data["name"], "name"),
        tasks=_tasks(data["tasks"]),
        conditions=_conditions(data["conditions"]),
        order=_order(_table(data, "order", {"scheme", "seed"})),
        evaluation_episodes=_int(
            _table(data, "evaluation", {"episodes"}).get("episodes", 5), "evaluation.episodes", 0
        ),
        questionnaire=_questionnaire(_table(data, "questionnaire", {"tlx", "weighting", "likert"})),
        consent=_text(data.get("consent", ""), "consent"),
        seed=_int(data.get("seed", 0), "seed", 0),
        countdown=_number(window.get("countdown", 3.0), "window.countdown", 0.0, 30.0),
        device=_device(window.get("input", "keyboard")),
        simulated=_simulated(_table(data, "simulated", {"teacher_model", "noise"})),
        text=text,
    )


def _keys(
    data: Mapping[str, Any], where: str, known: set[str], required: Collection[str] = ()
) -> None:
    unknown = sorted(set(data) - known)
    if unknown:
        raise ProtocolError(f"unknown key(s) {unknown} in {where}; accepted are {sorted(known)}")
    missing = sorted(set(required) - set(data))
    if missing:
        raise ProtocolError(f"{where} needs {missing}")


def _table(data: Mapping[str, Any], key: str, known: set[str]) -> dict[str, Any]:
    value = data.get(key, {})
    if not isinstance(value, dict):
        raise ProtocolError(f"{key} must be a table ([{key}]), got {value!r}")
    _keys(value, f"[{key}]", known)
    return value


def _name(value: Any, where: str) -> str:
    if not isinstance(value, str) or not NAME.fullmatch(value):
        raise ProtocolError(
            f"{where} must be 1-64 letters, digits, '-' or '_' (it names a folder), got {value!r}"
        )
    return value


def _text(value: Any, where: str) -> str:
    if not isinstance(value, str):
        raise ProtocolError(f"{where} must be a string, got {value!r}")
    return value


def _int(value: Any, where: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ProtocolError(f"{where} must be an integer >= {minimum}, got {value!r}")
    return value


def _number(value: Any, where: str, low: float, high: float) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ProtocolError(f"{where} must be a number in [{low:g}, {high:g}], got {value!r}")
    if not (math.isfinite(value) and low <= value <= high):
        raise ProtocolError(f"{where} must be a number in [{low:g}, {high:g}], got {value!r}")
    return float(value)


def _device(value: Any) -> str:
    if value not in MODES:
        raise ProtocolError(f"window.input must be one of {list(MODES)}, got {value!r}")
    return str(value)


def _tasks(value: Any) -> tuple[str, ...]:
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, list) or not value or not all(isinstance(v, str) for v in value):
        raise ProtocolError(f"tasks must be a list of env ids, got {value!r}")
    if len(set(value)) != len(value):
        raise ProtocolError(f"tasks must not repeat an env id, got {value!r}")
    for env_id in value:
        if env_id not in presets.names():
            raise ProtocolError(f"task {env_id!r} has no preset; accepted are {presets.names()}")
    return tuple(value)


def _conditions(value: Any) -> tuple[Condition, ...]:
    if not isinstance(value, list) or not value:
        raise ProtocolError("conditions must be one or more [[conditions]] tables")
    conditions = tuple(_condition(entry, i) for i, entry in enumerate(value))
    names = [c.name for c in conditions]
    if len(set(names)) != len(names):
        raise ProtocolError(f"condition names must differ, got {names}")
    return conditions


def _condition(entry: Any, index: int) -> Condition:
    where = f"conditions[{index}]"
    if not isinstance(entry, dict):
        raise ProtocolError(f"{where} must be a table, got {entry!r}")
    known = {"name", "method", "episodes", "stop", "practice_episodes", "overrides",
             "instructions", "fps"}  # fmt: skip
    _keys(entry, where, known, required={"name", "method"})
    name = _name(entry["name"], f"{where}.name")
    try:
        spec = methods.get(entry["method"])
    except ValueError as exc:
        raise ProtocolError(f"{where}.method: {exc}") from None
    if ("episodes" in entry) == ("stop" in entry):
        raise ProtocolError(
            f"{where} ({name}) needs either episodes = N or a stop rule "
            "(stop = {patience = 3, min_delta = 0.02, max_episodes = 20}), not both or neither"
        )
    overrides = entry.get("overrides", {})
    if not isinstance(overrides, dict):
        raise ProtocolError(f"{where}.overrides must be a table of wrapper settings")
    unknown = sorted(set(overrides) - spec.settings())
    if unknown:
        raise ProtocolError(
            f"{where}.overrides: unknown setting(s) {unknown} for method {spec.name!r}; "
            f"accepted are {sorted(spec.settings())}"
        )
    _override_values(spec, overrides, f"{where}.overrides")
    stop = _stop(entry["stop"], f"{where}.stop") if "stop" in entry else None
    fps = entry.get("fps")
    return Condition(
        name=name,
        method=spec.name,
        episodes=_int(
            entry.get("episodes", stop.max_episodes if stop else 1), f"{where}.episodes", 1
        ),
        stop=stop,
        practice_episodes=_int(entry.get("practice_episodes", 0), f"{where}.practice_episodes", 0),
        overrides=dict(overrides),
        instructions=_text(entry.get("instructions", ""), f"{where}.instructions"),
        fps=None if fps is None else _number(fps, f"{where}.fps", 1.0, 240.0),
    )


def _override_values(spec: methods.Method, overrides: dict[str, Any], where: str) -> None:
    """Every override's value through the rule of the method's configuration.

    The settings the wrapper resolves against the env are checked as far as they can be
    without it (``error_constant``: finite and positive); combinations are checked by
    making the configuration.
    """
    rules = spec.config.rules()
    try:
        for key, value in overrides.items():
            if rules[key] is not RESOLVED:
                rules[key](key, value)
            elif key == "error_constant":
                count = len(value) if isinstance(value, list) else 1
                error_constant(value, [f"coordinate {i}" for i in range(count)])
        needed = {
            f.name: None for f in dataclasses.fields(spec.config)
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
        }  # fmt: skip
        spec.config(**{**needed, **overrides})
    except (TypeError, ValueError) as exc:
        raise ProtocolError(f"{where}: {exc}") from None


def _stop(value: Any, where: str) -> StopRule:
    if not isinstance(value, dict):
        raise ProtocolError(f"{where} must be a table such as {{patience = 3}}, got {value!r}")
    _keys(value, where, {"patience", "min_delta", "max_episodes"})
    rule = StopRule(
        patience=_int(value.get("patience", 3), f"{where}.patience", 1),
        min_delta=_number(value.get("min_delta", 0.02), f"{where}.min_delta", 0.0, 1.0),
        max_episodes=_int(value.get("max_episodes", 20), f"{where}.max_episodes", 1),
    )
    if rule.max_episodes <= rule.patience:
        raise ProtocolError(f"{where}.max_episodes must exceed patience, got {value!r}")
    return rule


def _order(value: dict[str, Any]) -> Order:
    scheme = value.get("scheme", "latin-square")
    if scheme not in SCHEMES:
        raise ProtocolError(f"order.scheme must be one of {list(SCHEMES)}, got {scheme!r}")
    return Order(scheme=scheme, seed=_int(value.get("seed", 0), "order.seed", 0))


def _questionnaire(value: dict[str, Any]) -> Questionnaire:
    flags = {}
    for key in ("tlx", "weighting"):
        flag = value.get(key, True)
        if not isinstance(flag, bool):
            raise ProtocolError(f"questionnaire.{key} must be true or false, got {flag!r}")
        flags[key] = flag
    items = value.get("likert", [])
    if not isinstance(items, list):
        raise ProtocolError("questionnaire.likert must be [[questionnaire.likert]] tables")
    likert = []
    for i, item in enumerate(items):
        try:
            likert.append(LikertItem.from_dict(item))
        except (TypeError, ValueError) as exc:
            raise ProtocolError(f"questionnaire.likert[{i}]: {exc}") from None
    ids = [item.id for item in likert]
    if len(set(ids)) != len(ids):
        raise ProtocolError(f"questionnaire.likert ids must differ, got {ids}")
    return Questionnaire(tlx=flags["tlx"], weighting=flags["weighting"], likert=tuple(likert))


def _simulated(value: dict[str, Any]) -> Simulated:
    model = value.get("teacher_model", "fair")
    try:
        presets.check_teacher_model(model)
    except ValueError:
        raise ProtocolError(
            f"simulated.teacher_model must be one of {list(presets.TEACHER_MODELS)} or "
            f"intention-<c> with c in [0, 1], got {model!r}"
        ) from None
    noise = value.get("noise", Simulated().noise)
    if not isinstance(noise, dict):
        raise ProtocolError("simulated.noise must be a table of NoiseModel fields")
    for key, spec in noise.items():
        _noise_entry(key, spec)
    for end in (0, 1):  # both ends of every range
        try:
            NoiseModel(**{k: (v[end] if isinstance(v, list) else v) for k, v in noise.items()})
        except (TypeError, ValueError) as exc:
            raise ProtocolError(f"simulated.noise: {exc}") from None
    return Simulated(teacher_model=model, noise=dict(noise))


def _noise_entry(key: str, spec: Any) -> None:
    if key not in NOISE_FIELDS:
        raise ProtocolError(
            f"simulated.noise: unknown field {key!r}; accepted are {sorted(NOISE_FIELDS)}"
        )
    kind = NOISE_FIELDS[key]
    values: Sequence[Any] = spec if isinstance(spec, list) else [spec]
    ranged = isinstance(spec, list)
    good = all(
        isinstance(v, kind)
        if kind is bool
        else isinstance(v, int | float) and not isinstance(v, bool)
        for v in values
    )
    if kind is int:
        good = good and all(isinstance(v, int) for v in values)
    if not good or (ranged and (kind is bool or len(values) != 2 or values[0] > values[1])):
        form = "true or false" if kind is bool else f"a {kind.__name__} or a [low, high] range"
        raise ProtocolError(f"simulated.noise.{key} must be {form}, got {spec!r}")
