"""Layer 3, tasks: the TIPS/... environments, registered with Gymnasium, and every preset.

``import tips_gym`` registers them (Gymnasium 1.x has no plugin loading), so
``gym.make("TIPS/IiwaFishing-v0")`` works afterwards; so does
``gym.make("tips_gym:TIPS/IiwaFishing-v0")`` without the import. Simulators and a
preset's module are imported only when an env is made or the preset is looked up.
Before any of them, :func:`tips_gym.tasks.rendering.configure` chooses MuJoCo's OpenGL
backend on a machine without a display, and :func:`tips_gym.tasks.robosuite_logs.quiet`
keeps robosuite's start-up messages, which concern other robots, off the console.
"""

from __future__ import annotations

from tips_gym.tasks import rendering, robosuite_logs

rendering.configure()  # before anything imports MuJoCo: it reads MUJOCO_GL once
robosuite_logs.quiet()  # before robosuite logs its start-up messages

from gymnasium.envs import registration as gym_registration  # noqa: E402

from tips_gym.tasks import registry as presets  # noqa: E402

#: (id, entry point, max_episode_steps) of the envs this package defines. The robot
#: tasks' steps are their default horizons at 10 Hz (fishing 30 s, laser drawing 5 s,
#: reach 10 s); a ``gym.make(..., horizon=n)`` needs ``max_episode_steps=n`` as well.
_ENVS = [
    ("TIPS/IiwaFishing-v0", "tips_gym.tasks.fishing:IiwaFishingEnv", 300),
    ("TIPS/IiwaLaserDrawing-v0", "tips_gym.tasks.laser_drawing:IiwaLaserDrawingEnv", 50),
    ("TIPS/IiwaReach-v0", "tips_gym.tasks.reach:IiwaReachEnv", 100),
    ("TIPS/ReacherFixedTarget-v0", "tips_gym.tasks.reacher:ReacherFixedTargetEnv", 50),
    ("TIPS/ReacherFixedTargetVelocity-v0", "tips_gym.tasks.reacher:ReacherFixedTargetEnv", 50),
]

#: (id, preset entry point): this package's envs and other packages' ids.
_PRESETS = [
    ("CartPole-v1", "tips_gym.tasks.cartpole:preset"),
    ("TIPS/ReacherFixedTarget-v0", "tips_gym.tasks.reacher:preset"),
    ("TIPS/ReacherFixedTargetVelocity-v0", "tips_gym.tasks.reacher:velocity_preset"),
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
