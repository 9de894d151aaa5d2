"""tips_gym: Teaching Imitative Policies in State-space, as a Gymnasium wrapper."""

from __future__ import annotations

from tips_gym.spaces import FeedbackSpace
from tips_gym.wrapper import TIPSWrapper

__all__ = ["FeedbackSpace", "TIPSWrapper"]
__version__ = "0.1.0"
