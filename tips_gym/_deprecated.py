"""Deprecation aliases: the module paths of tips_gym 0.1 import, with a warning, until 0.3.

The package was reorganised into layers (``core``, ``feedback``, ``data``, ``methods``,
``tasks``, ``baselines``, ``runs``, ``study``, ``cli``). :data:`MOVED` maps every 0.1
module that no longer exists to its new home; :data:`SPLIT` names the few objects that
went to another module than the rest of theirs. :func:`install` (run by
``import tips_gym``) appends an :class:`AliasFinder` to :data:`sys.meta_path`, so real
modules are always found first. Importing an old path gives a module that warns once
(:class:`DeprecationWarning`, naming the new path) and hands out the new modules' objects
themselves, so ``from tips_gym.wrapper import TIPSWrapper`` is ``tips_gym.TIPSWrapper``.

The new modules are loaded with :func:`importlib.import_module`, by name: this module
imports no tips_gym module, whatever layer the old path's new home is in.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import importlib.util
import sys
import warnings
from collections.abc import Callable, Sequence
from types import ModuleType
from typing import Any

__all__ = ["MOVED", "REMOVED_IN", "SPLIT", "AliasFinder", "install", "message", "new_home"]

#: The release that removes the old paths.
REMOVED_IN = "0.3"

#: Each 0.1 module path that is gone, and the module that holds its objects now.
MOVED: dict[str, str] = {
    "tips_gym.actions": "tips_gym.core.actions",
    "tips_gym.baselines.teleoperation": "tips_gym.methods.teleoperation",
    "tips_gym.bench": "tips_gym.study.bench",
    "tips_gym.buffers": "tips_gym.core.buffers",
    "tips_gym.checkpoint": "tips_gym.core.checkpoint",
    "tips_gym.dcoach": "tips_gym.methods.dcoach",
    "tips_gym.demonstrations": "tips_gym.data.demonstrations",
    "tips_gym.ensemble": "tips_gym.core.ensemble",
    "tips_gym.env_bench": "tips_gym.study.env_bench",
    "tips_gym.envs": "tips_gym.tasks",
    "tips_gym.envs.adapter": "tips_gym.tasks.adapter",
    "tips_gym.envs.characters": "tips_gym.tasks.characters",
    "tips_gym.envs.fetch_reach": "tips_gym.tasks.fetch_reach",
    "tips_gym.envs.fishing": "tips_gym.tasks.fishing",
    "tips_gym.envs.iiwa": "tips_gym.tasks.iiwa",
    "tips_gym.envs.laser_drawing": "tips_gym.tasks.laser_drawing",
    "tips_gym.envs.reach": "tips_gym.tasks.reach",
    "tips_gym.envs.reacher": "tips_gym.tasks.reacher",
    "tips_gym.experiments": "tips_gym.study",
    "tips_gym.experiments.report": "tips_gym.study.report",
    "tips_gym.experiments.reproduce": "tips_gym.study.reproduce",
    "tips_gym.experts": "tips_gym.tasks.experts",
    "tips_gym.exploration": "tips_gym.core.exploration",
    "tips_gym.feedback.base": "tips_gym.core.protocol",
    "tips_gym.learners": "tips_gym.core.learners",
    "tips_gym.models": "tips_gym.core.models",
    "tips_gym.selection": "tips_gym.core.selection",
    "tips_gym.selection_bench": "tips_gym.study.selection_bench",
    "tips_gym.selection_studies": "tips_gym.study.selection_studies",
    "tips_gym.session": "tips_gym.runs.window",
    "tips_gym.spaces": "tips_gym.core.spaces",
    "tips_gym.wrapper": "tips_gym.core.wrapper",
}

_DEMONSTRATORS = ("Demonstrator", "ReplayDemonstrator", "SimulatedDemonstrator", "neutral_action")

#: Objects of a split 0.1 module that live in another module than :data:`MOVED` says.
SPLIT: dict[str, dict[str, str]] = {
    "tips_gym.baselines.teleoperation": dict.fromkeys(
        _DEMONSTRATORS, "tips_gym.feedback.demonstrators"
    ),
    "tips_gym.demonstrations": {
        "export_minari": "tips_gym.runs",
        "successful_episodes": "tips_gym.baselines.bc",
    },
    "tips_gym.experiments.report": {"write_page": "tips_gym.study.page"},
    "tips_gym.experiments.reproduce": {
        "add_parser": "tips_gym.cli.reproduce",
        "main": "tips_gym.cli.reproduce",
    },
}


def new_home(old: str, name: str) -> str:
    """The module that holds the object ``name`` of the 0.1 module ``old`` now.

    Args:
        old: A 0.1 module path, a key of :data:`MOVED`.
        name: An attribute of that module.

    Raises:
        KeyError: ``old`` is no moved module.

    Example:
        >>> new_home("tips_gym.wrapper", "TIPSWrapper")
        'tips_gym.core.wrapper'
        >>> new_home("tips_gym.demonstrations", "successful_episodes")
        'tips_gym.baselines.bc'

    """
    return SPLIT.get(old, {}).get(name, MOVED[old])


def message(old: str) -> str:
    """The text of the warning that importing the 0.1 module ``old`` gives.

    Example:
        >>> print(message("tips_gym.wrapper"))
        tips_gym.wrapper is deprecated; import from tips_gym.core.wrapper (the old path goes
        away in 0.3)

    """
    text = f"{old} is deprecated; import from {MOVED[old]}"
    groups: dict[str, list[str]] = {}
    for name, module in SPLIT.get(old, {}).items():
        groups.setdefault(module, []).append(name)
    if groups:
        text += ", and " + "; ".join(f"{', '.join(n)} from {m}" for m, n in groups.items())
    return f"{text} (the old path goes away in {REMOVED_IN})"


class _AliasLoader(importlib.abc.Loader):
    """Fills an old path's module: its names resolve in the new modules, on every access."""

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> ModuleType | None:
        return None  # the default module

    def exec_module(self, module: ModuleType) -> None:
        old = module.__name__
        new = importlib.import_module(MOVED[old])
        for home in sorted(set(SPLIT.get(old, {}).values())):
            importlib.import_module(home)  # one that cannot load fails the import, as in 0.1
        public = sorted({*getattr(new, "__all__", ()), *SPLIT.get(old, {})})
        module.__dict__.update(
            __doc__=f"Deprecated alias of :mod:`{MOVED[old]}` (removed in {REMOVED_IN}).",
            __all__=public,
            __getattr__=_resolver(old),
            __dir__=lambda: sorted({*module.__dict__, *public}),
        )
        warnings.warn(message(old), DeprecationWarning, stacklevel=2)


def _resolver(old: str) -> Callable[[str], Any]:
    """The module ``__getattr__`` (PEP 562) of the alias ``old``."""

    def __getattr__(name: str) -> Any:
        home = new_home(old, name)
        if not (name.startswith("__") and name.endswith("__")):  # no __file__, __path__, ...
            try:
                return getattr(importlib.import_module(home), name)
            except AttributeError:
                pass
        raise AttributeError(f"module {old!r} (deprecated; now {home!r}) has no attribute {name!r}")

    return __getattr__


_LOADER = _AliasLoader()


class AliasFinder(importlib.abc.MetaPathFinder):
    """Finds the 0.1 module paths of :data:`MOVED`, after every real module's finder.

    Example:
        >>> spec = AliasFinder().find_spec("tips_gym.envs", None)
        >>> spec.name, spec.submodule_search_locations
        ('tips_gym.envs', [])
        >>> AliasFinder().find_spec("tips_gym.core.wrapper", None) is None
        True

    """

    def find_spec(
        self,
        fullname: str,
        path: Sequence[str] | None,
        target: ModuleType | None = None,
    ) -> importlib.machinery.ModuleSpec | None:
        """A spec for an old path (a package where old paths lie below it), else None."""
        if fullname not in MOVED:
            return None
        return importlib.util.spec_from_loader(
            fullname,
            _LOADER,
            origin=f"deprecated alias of {MOVED[fullname]}",
            is_package=any(other.startswith(f"{fullname}.") for other in MOVED),
        )


def install() -> None:
    """Append an :class:`AliasFinder` to :data:`sys.meta_path` (once)."""
    if not any(isinstance(finder, AliasFinder) for finder in sys.meta_path):
        sys.meta_path.append(AliasFinder())
