"""Layer 3, tasks: the TIPS/... environments, registered with Gymnasium, and every preset.

``import tips_gym`` registers them (Gymnasium 1.x has no plugin loading), so
``gym.make("TIPS/IiwaFishing-v0")`` works afterwards; so does
``gym.make("tips_gym:TIPS/IiwaFishing-v0")`` without the import. Simulators and a
preset's module are imported only when an env is made or the preset is looked up.
"""

from __future__ import annotations

from gymnasium.envs import registration as gym_registration

from tips_gym.tasks import registry as presets

#: (id, entry point, max_episode_steps) of the envs this package defines.
_ENVS = [
    ("TIPS/IiwaFishing-v0", "tips_gym.tasks.fishing:IiwaFishingEnv", None),
    ("TIPS/IiwaLaserDrawing-v0", "tips_gym.tasks.laser_drawing:IiwaLaserDrawingEnv", None),
    ("TIPS/IiwaReach-v0", "tips_gym.tasks.reach:IiwaReachEnv", None),
    ("TIPS/ReacherFixedTarget-v0", "tips_gym.tasks.reacher:ReacherFixedTargetEnv", 50),
]

#: (id, preset entry point): this package's envs and other packages' ids.
_PRESETS = [
    ("CartPole-v1", "tips_gym.tasks.cartpole:preset"),
    ("TIPS/ReacherFixedTarget-v0", "tips_gym.tasks.reacher:preset"),
    ("LunarLanderContinuous-v3", "tips_gym.tasks.lunar_lander:preset"),
    ("TIPS/IiwaFishing-v0", "tips_gym.tasks.fishing:preset"),
    ("TIPS/IiwaLaserDrawing-v0", "tips_gym.tasks.laser_drawing:preset"),
    ("TIPS/IiwaReach-v0", "tips_gym.tasks.reach:preset"),
    ("FetchReach-v4", "tips_gym.tasks.fetch_reach:preset"),
]

for _id, _entry_point, _steps in _ENVS:
    if _id not in gym_registration.registry:
        gym_registration.register(id=_id, entry_point=_entry_point, max_episode_steps=_steps)

for _id, _preset in _PRESETS:
    if _id not in presets.names():
        presets.register(_id, _preset)
