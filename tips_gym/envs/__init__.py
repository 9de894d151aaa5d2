"""The TIPS/... environments, registered with Gymnasium, and their presets.

``import tips_gym`` registers them (Gymnasium 1.x has no plugin loading), so
``gym.make("TIPS/IiwaFishing-v0")`` works afterwards; so does
``gym.make("tips_gym:TIPS/IiwaFishing-v0")`` without the import. Simulators are imported
only when an env is made.
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

from tips_gym import presets

_ENVS: list[tuple[str, str, str]] = [
    # (id, entry point, preset entry point)
]

for _id, _entry_point, _preset in _ENVS:
    if _id not in registry:
        register(id=_id, entry_point=_entry_point)
        presets.register(_id, _preset)

