"""The TIPS/... environments, registered with Gymnasium, and their presets.

``import tips_gym`` registers them (Gymnasium 1.x has no plugin loading), so
``gym.make("TIPS/IiwaFishing-v0")`` works afterwards; so does
``gym.make("tips_gym:TIPS/IiwaFishing-v0")`` without the import. Simulators are imported
only when an env is made.
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

from tips_gym import presets

_ENVS = [
    # (id, entry point, preset entry point)
    (
        "TIPS/IiwaFishing-v0",
        "tips_gym.envs.fishing:IiwaFishingEnv",
        "tips_gym.envs.fishing:preset",
    ),
    (
        "TIPS/IiwaLaserDrawing-v0",
        "tips_gym.envs.laser_drawing:IiwaLaserDrawingEnv",
        "tips_gym.envs.laser_drawing:preset",
    ),
    (
        "TIPS/IiwaReach-v0",
        "tips_gym.envs.reach:IiwaReachEnv",
        "tips_gym.envs.reach:preset",
    ),
]

for _id, _entry_point, _preset in _ENVS:
    if _id not in registry:
        register(id=_id, entry_point=_entry_point)
        presets.register(_id, _preset)

# Gymnasium MuJoCo tasks changed for the paper; the preset lives in tips_gym.presets.
if "TIPS/ReacherFixedTarget-v0" not in registry:
    register(
        id="TIPS/ReacherFixedTarget-v0",
        entry_point="tips_gym.envs.reacher:ReacherFixedTargetEnv",
        max_episode_steps=50,
    )

# Presets for other packages' ids (registered there, not here).
if "FetchReach-v4" not in presets._PRESETS:
    presets.register("FetchReach-v4", "tips_gym.envs.fetch_reach:preset")
