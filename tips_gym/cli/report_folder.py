"""The options a ``tips-gym reproduce`` suite was given, and the folder ``--report`` reads."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

__all__ = ["given", "report_folder"]


def given(args: Any, names: Sequence[str]) -> list[str]:
    """The options among ``names`` (argparse destinations) that were given, as flags."""
    return ["--" + n.replace("_", "-") for n in names if getattr(args, n, None) is not None]


def report_folder(args: Any, running: Sequence[str], more: Sequence[str] = ()) -> Path:
    """``--report DIR``, refused with any option that chooses what runs.

    Args:
        args: The parsed ``reproduce`` arguments (``args.report`` is set).
        running: The destinations of the options that choose what runs.
        more: Flags already found given that also choose what runs.

    Raises:
        ValueError: Naming the running options given beside ``--report``.

    """
    found = given(args, running) + (["--quick"] if args.quick else []) + list(more)
    if found:
        raise ValueError(f"--report DIR runs nothing; drop {', '.join(found)}")
    return Path(args.report)
