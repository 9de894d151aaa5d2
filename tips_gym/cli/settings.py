"""``tips-gym teach --set KEY=VALUE`` and ``--config FILE``: settings from the command line."""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from typing import Any

from tips_gym.runs.rerun import read_run_config, teach_arguments

__all__ = ["parse_sets", "rerun_arguments"]


def parse_sets(values: Sequence[str] | None) -> dict[str, Any]:
    """``KEY=VALUE`` pairs as wrapper settings.

    VALUE is read as JSON where it is JSON (``0.1``, ``[64, 64]``, ``true``, ``null``,
    ``"text"``), else kept as text (``gradient``, ``auto``). The settings themselves are
    checked by the method's configuration class when the wrapper is made.

    Raises:
        ValueError: A pair without ``=`` or without a key, or a key given twice.

    """
    settings: dict[str, Any] = {}
    for pair in values or ():
        key, sep, text = pair.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ValueError(f"--set takes KEY=VALUE (e.g. batch_size=16), got {pair!r}")
        if key in settings:
            raise ValueError(f"--set {key} is given twice ({settings[key]!r} and {text!r})")
        try:
            settings[key] = json.loads(text)
        except json.JSONDecodeError:
            settings[key] = text
    return settings


def rerun_arguments(parser: argparse.ArgumentParser, args: argparse.Namespace) -> dict[str, Any]:
    """The ``teach`` arguments of ``--config FILE`` (``{}`` without), ``--set`` merged in.

    The command's own flags (ENV_ID, ``--method``, ``--teacher``, ``--episodes``, ...)
    replace the recorded values; ``--set`` replaces or adds to the recorded ``overrides``.
    A recorded preset entry point is loaded only when ``--preset`` names it.
    """
    base: dict[str, Any] = {}
    if args.config is not None:
        config = read_run_config(args.config)
        entry = config.get("preset")
        if entry is not None and args.preset is None:
            parser.error(
                f"{args.config} was taught with --preset {entry}; give --preset {entry} to load "
                "that module again"
            )
        base = teach_arguments(config)
    sets = parse_sets(args.set)
    if sets:
        base["overrides"] = {**base.get("overrides", {}), **sets}
    return base
