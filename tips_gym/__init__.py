"""tips_gym: Teaching Imitative Policies in State-space, as a Gymnasium wrapper."""

from __future__ import annotations

from tips_gym import _deprecated
from tips_gym import tasks as _tasks  # noqa: F401  (registers the TIPS/... ids and presets)
from tips_gym.core.spaces import FeedbackSpace
from tips_gym.core.version import __version__
from tips_gym.core.wrapper import TIPSWrapper

__all__ = ["FeedbackSpace", "TIPSWrapper", "__version__"]

_deprecated.install()  # the 0.1 module paths, with a warning, until 0.3
