"""tips_gym: Teaching Imitative Policies in State-space, as a Gymnasium wrapper."""

from __future__ import annotations

from tips_gym.core import numerics as _numerics

_numerics.apply()  # before torch and NumPy load: TIPS_GYM_NUMERICS=pinned fixes their kernels

from tips_gym import _deprecated  # noqa: E402
from tips_gym import tasks as _tasks  # noqa: E402, F401  (registers the TIPS/... ids and presets)
from tips_gym.core.spaces import FeedbackSpace  # noqa: E402
from tips_gym.core.version import __version__  # noqa: E402
from tips_gym.core.wrapper import TIPSWrapper  # noqa: E402

__all__ = ["FeedbackSpace", "TIPSWrapper", "__version__"]

_deprecated.install()  # the 0.1 module paths, with a warning, until 0.3
