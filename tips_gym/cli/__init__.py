"""The ``tips-gym`` command."""

from __future__ import annotations

from tips_gym.cli.main import main

__all__ = ["main"]
