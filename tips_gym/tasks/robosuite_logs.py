"""robosuite's start-up messages that say nothing about these tasks, kept off the console.

At its import and whenever a controller is loaded, robosuite logs that it has no private
macro file (and how to make one), that its optional robot models and whole-body IK are
missing, and which controller file it read. The iiwa tasks use none of them. :func:`quiet`
drops exactly those messages from robosuite's logger (``robosuite_logs``); its other
warnings and errors go through as before.
"""

from __future__ import annotations

import logging

__all__ = ["LOGGER", "UNRELATED", "quiet"]

#: robosuite's logger.
LOGGER = "robosuite_logs"
#: The beginnings of the messages dropped.
UNRELATED = (
    "No private macro file found",
    "It is recommended to use a private macro file",
    "To setup, run: python",
    "Could not import robosuite_models",
    "Could not load the mink-based whole-body IK",
    "Loading controller configuration from",
)


class _Unrelated(logging.Filter):
    """Drops the records whose message begins with one of :data:`UNRELATED`."""

    def filter(self, record: logging.LogRecord) -> bool:
        return not str(record.getMessage()).startswith(UNRELATED)


def quiet() -> None:
    """Filter :data:`UNRELATED` out of robosuite's logger (once; robosuite need not be loaded)."""
    logger = logging.getLogger(LOGGER)
    if not any(isinstance(f, _Unrelated) for f in logger.filters):
        logger.addFilter(_Unrelated())
