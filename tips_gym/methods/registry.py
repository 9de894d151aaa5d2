"""The method registry: one record per teaching method, read by runs, the CLI and studies."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from tips_gym.core.config import (
    ActionTeleopConfig,
    Config,
    DCOACHConfig,
    StateTeleopConfig,
    TIPSConfig,
)
from tips_gym.core.wrapper import TIPSWrapper
from tips_gym.methods.dcoach import DCOACHWrapper
from tips_gym.methods.teleoperation import ActionTeleopWrapper, StateTeleopWrapper

__all__ = ["METHODS", "RESERVED", "Method", "get", "names"]

#: Wrapper arguments a run sets itself, which a run's ``overrides`` cannot replace.
RESERVED = frozenset(
    {"self", "env", "feedback", "demonstrator", "space", "seed", "fdm", "progress", "kwargs"}
)


@dataclass(frozen=True)
class Method:
    """What a run needs to know about one teaching method.

    Attributes:
        name: The name runs and the command line use (``tips-gym teach --method``).
        wrapper: The wrapper class.
        config: Its settings' typed configuration (``wrapper.config`` is its JSON form).
        feedback: What its source gives: ``"state"`` (h per feedback coordinate),
            ``"action"`` (h per action dimension) or ``"demonstrator"`` (an action).
        learns_policy: Whether a policy is trained (and so can be evaluated or exported).
        has_model: Whether it learns a forward dynamics model (its checkpoint then
            rebuilds the wrapper with :meth:`TIPSWrapper.load`).
        summary: One line for help texts.

    """

    name: str
    wrapper: type[Any]
    config: type[Config]
    feedback: str
    learns_policy: bool
    has_model: bool
    summary: str

    @property
    def replays_actions(self) -> bool:
        """Whether a run of it replays recorded actions (not recorded feedback)."""
        return self.feedback == "demonstrator"

    def settings(self) -> frozenset[str]:
        """The wrapper settings a run's ``overrides`` may set: the configuration's fields."""
        return frozenset(self.config.names()) - RESERVED


#: Every method, by name, in the order the command line lists them.
METHODS: dict[str, Method] = {
    m.name: m
    for m in (
        Method(
            "tips", TIPSWrapper, TIPSConfig, "state", True, True, "feedback in state space (TIPS)"
        ),
        Method(
            "dcoach", DCOACHWrapper, DCOACHConfig, "action", True, False, "feedback in action space"
        ),
        Method(
            "teleop-action",
            ActionTeleopWrapper,
            ActionTeleopConfig,
            "demonstrator",
            False,
            False,
            "the demonstrator commands the action; nothing is learnt",
        ),
        Method(
            "teleop-state",
            StateTeleopWrapper,
            StateTeleopConfig,
            "state",
            False,
            True,
            "the demonstrator commands the change of state, the model picks the action",
        ),
    )
}


def names() -> list[str]:
    """The registered method names."""
    return list(METHODS)


def get(name: str) -> Method:
    """The method called ``name``.

    Raises:
        ValueError: An unknown name; the message lists the known ones.

    """
    try:
        return METHODS[name]
    except (KeyError, TypeError):
        raise ValueError(f"method must be one of {names()}, got {name!r}") from None
