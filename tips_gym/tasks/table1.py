"""Table 1 settings shared by the paper's continuous-action tasks."""

from __future__ import annotations

__all__ = ["TABLE_1_CONTINUOUS"]

#: T_update, network sizes, learning rate and batch size of Reacher and LunarLander.
TABLE_1_CONTINUOUS = {
    "t_update": 10,
    "fdm_hidden": (64, 64),
    "policy_hidden": (32, 32),
    "learning_rate": 0.005,
    "batch_size": 32,
}
