"""tips_gym: Teaching Imitative Policies in State-space, as a Gymnasium wrapper."""

from __future__ import annotations

from tips_gym import envs as _envs  # noqa: F401  (registers the TIPS/... ids)
from tips_gym.spaces import FeedbackSpace
from tips_gym.wrapper import TIPSWrapper

__all__ = ["FeedbackSpace", "TIPSWrapper"]
__version__ = "0.1.0"
