"""A Gymnasium adapter for the TIPS robosuite tasks, with an exact one-step look-ahead.

robosuite's own ``GymWrapper`` does not fit (``metadata = None``, the horizon reported as
``terminated``, the global numpy RNG seeded), so a task's Gymnasium class subclasses
:class:`RobosuiteEnv` and names its robosuite task::

    class IiwaLaserDrawingEnv(RobosuiteEnv):
        def __init__(self, render_mode=None, character="S", **kwargs):
            super().__init__(IiwaLaserDrawing, {"character": character, **kwargs},
                             render_mode=render_mode)

The robosuite task (e.g. a subclass of :class:`tips_gym.tasks.iiwa.IiwaPlanarJointEnv`)
provides what the adapter reads:

- ``action_spec``: the action bounds (robosuite's usual property);
- ``gym_observation() -> np.ndarray`` and ``gym_observation_bounds() -> (low, high)``;
- ``gym_info() -> dict`` (optional): extra ``info`` entries after every reset and step;
- ``python_state() -> dict`` and ``set_python_state(state)``: everything on the Python
  side that a step changes (counters, the controller goal, a drawn trail), so that
  :meth:`RobosuiteEnv.lookahead` restores the env exactly;
- ``decorate_scene(scene)`` (optional): adds visual-only geoms to a rendered frame;
- ``render_camera_spec()`` (optional): a ``mujoco.MjvCamera`` or a camera name;
- ``terminate_on_success`` (optional attribute, default ``False``): whether
  ``_check_success()`` ends an episode with ``terminated``.

The horizon (``task.horizon`` steps) is reported as ``truncated``. ``reset(seed=...)``
hands ``self.np_random`` to the task as its ``rng``, so every random draw at reset comes
from the Gymnasium env's generator. Frames (``render_mode="rgb_array"``) are rendered
offscreen with ``mujoco.Renderer`` on the task's raw ``MjModel``/``MjData``
(``sim.model._model``, ``sim.data._data``) through the OpenGL backend that
:mod:`tips_gym.tasks.rendering` chose (headless: EGL or OSMesa).

:meth:`RobosuiteEnv.lookahead` returns the observation one step ahead and restores the
env: MuJoCo's integration state (``mj_getState``/``mj_setState``; MuJoCo 3.3's Python
bindings have no ``mj_copyData``), the task's Python state and the RNG. It keeps what
it reached: a ``step`` with the same action from the same state (a simulated teacher
looks ahead at the agent's action, which is then executed when it gives no feedback)
puts the env there instead of simulating the step again, with the same result.
"""

from __future__ import annotations

import copy
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces

from tips_gym.tasks import rendering

__all__ = ["RobosuiteEnv", "lookahead_of"]

#: What a look-ahead saves and restores: everything that mj_step integrates from.
_STATE = mujoco.mjtState.mjSTATE_INTEGRATION


class RobosuiteEnv(gym.Env[np.ndarray, np.ndarray]):
    """A robosuite task as a Gymnasium env: float32 Box spaces, seeded resets, frames.

    Args:
        task_class: The robosuite environment class (see the module docstring for what
            it provides).
        task_kwargs: Its keyword arguments.
        render_mode: ``None`` or ``"rgb_array"``.
        width: Frame width in pixels.
        height: Frame height in pixels.

    Attributes:
        task: The robosuite environment.
        width: Frame width in pixels.
        height: Frame height in pixels.
        model: Its raw ``mujoco.MjModel``.
        data: Its raw ``mujoco.MjData``.

    Example:
        >>> from tips_gym.tasks.laser_drawing import IiwaLaserDrawingEnv
        >>> env = IiwaLaserDrawingEnv(character="L")
        >>> obs, info = env.reset(seed=0)
        >>> action = np.array([0.5, -0.5], dtype=np.float32)
        >>> ahead = env.lookahead(action)  # the env is left as it was
        >>> bool((env.step(action)[0] == ahead).all())
        True

    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        task_class: type,
        task_kwargs: dict[str, Any] | None = None,
        *,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 480,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be None or one of {self.metadata['render_modes']}, "
                f"got {render_mode!r}"
            )
        for name, value in (("width", width), ("height", height)):
            if isinstance(value, bool) or not isinstance(value, int) or value < 16:
                raise ValueError(f"{name} must be an int number of pixels >= 16, got {value!r}")
        self.render_mode = render_mode
        self.task = task_class(**(task_kwargs or {}))
        self.metadata = {**self.metadata, "render_fps": self.task.control_freq}
        self.width, self.height = width, height
        self._renderer: mujoco.Renderer | None = None
        low, high = self.task.action_spec
        self._action_box = spaces.Box(
            np.asarray(low, np.float32), np.asarray(high, np.float32), dtype=np.float32
        )
        self.action_space = self._action_box
        self.task.reset()
        self._bind()
        obs_low, obs_high = self.task.gym_observation_bounds()
        self._observation_box = spaces.Box(
            np.asarray(obs_low, np.float32), np.asarray(obs_high, np.float32), dtype=np.float32
        )
        self.observation_space = self._observation_box
        self._state_size = mujoco.mj_stateSize(self.model, _STATE)
        self._ahead: dict[bytes, tuple[Any, ...]] = {}

    def _bind(self) -> None:
        self.model: mujoco.MjModel = self.task.sim.model._model
        self.data: mujoco.MjData = self.task.sim.data._data

    # ------------------------------------------------------------------ gymnasium API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset the task; its random draws come from ``self.np_random``."""
        self._check_open()
        super().reset(seed=seed)
        self._ahead = {}
        self.task.rng = self.np_random
        self.task.reset()
        self._bind()
        return self._observation(), self._info()

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """One control step: the horizon is ``truncated``; success ``terminated`` if asked."""
        self._check_open()
        action = self._check_action(action)
        ahead = self._ahead.get(action.tobytes())
        if ahead is not None and np.array_equal(ahead[0], self._physics()):
            self.restore_state(ahead[1])  # where the look-ahead with this action arrived
            obs, reward, terminated, truncated, info = ahead[2]
            return obs.copy(), reward, terminated, truncated, copy.deepcopy(info)
        self._ahead = {}
        return self._simulate(action)

    def _physics(self) -> np.ndarray:
        state = np.empty(self._state_size)
        mujoco.mj_getState(self.model, self.data, state, _STATE)
        return state

    def _simulate(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        _, reward, _, _ = self.task.step(action)
        terminated = bool(getattr(self.task, "terminate_on_success", False)) and bool(
            self.task._check_success()
        )
        truncated = self.task.timestep >= self.task.horizon
        return self._observation(), float(reward), terminated, bool(truncated), self._info()

    def render(self) -> np.ndarray | None:
        """An RGB frame (``height x width x 3``, uint8) when ``render_mode="rgb_array"``."""
        if self.render_mode is None:
            gym.logger.warn("render() was called without a render_mode; nothing is rendered")
            return None
        return self.frame()

    def frame(self) -> np.ndarray:
        """Render an RGB frame now, whatever the render mode."""
        if self._renderer is None or self._renderer.model is not self.model:
            self._close_renderer()
            rendering.require_offscreen()
            self._renderer = mujoco.Renderer(self.model, self.height, self.width)
            rendering.track(self, "_close_renderer")
            # Shadows, reflections and the skybox cost more than half of a frame in
            # OSMesa's software rasteriser; a teaching window at 10 Hz needs the time.
            for flag in ("mjRND_SHADOW", "mjRND_REFLECTION", "mjRND_SKYBOX"):
                self._renderer.scene.flags[getattr(mujoco.mjtRndFlag, flag)] = False
        camera_spec = getattr(self.task, "render_camera_spec", None)
        camera = camera_spec() if callable(camera_spec) else -1
        self._renderer.update_scene(self.data, camera=camera)
        decorate = getattr(self.task, "decorate_scene", None)
        if callable(decorate):
            decorate(self._renderer.scene)
        return self._renderer.render().copy()

    def rendered_scene(self) -> tuple[Any, tuple[int, int]] | None:
        """The ``MjvScene`` of the latest frame and its ``(width, height)``; ``None``: none yet.

        A teaching window projects points of the world into the frame with it
        (:func:`tips_gym.tasks.scene.project`).
        """
        if self._renderer is None:
            return None
        return self._renderer.scene, (self.width, self.height)

    def close(self) -> None:
        """Free the renderer and the simulation."""
        self._close_renderer()
        task = getattr(self, "task", None)
        if task is not None:
            task.close()
            self.task = None

    def _check_open(self) -> None:
        if getattr(self, "task", None) is None:
            raise gym.error.ClosedEnvironmentError(
                f"{type(self).__name__} was closed; make a new env to reset or step it again"
            )

    # ------------------------------------------------------------------ look-ahead
    def save_state(self) -> tuple[Any, ...]:
        """A snapshot of everything a step changes: MuJoCo's state, the task's Python state, RNG."""
        self._check_open()
        return self._physics(), copy.deepcopy(self.task.python_state()), self._rng_state()

    def restore_state(self, state: tuple[Any, ...]) -> None:
        """Put the env back to a :meth:`save_state` snapshot."""
        self._ahead = {}
        physics, python_state, rng = state
        mujoco.mj_setState(self.model, self.data, physics, _STATE)
        mujoco.mj_kinematics(self.model, self.data)
        self.task.set_python_state(copy.deepcopy(python_state))
        self._set_rng_state(rng)

    def lookahead(self, action: np.ndarray) -> np.ndarray:
        """The observation after one step with ``action``; the env is left as it was.

        The step runs the task's own ``step`` (controller, physics, the task's Python
        state) and restores afterwards MuJoCo's whole integration state
        (``mj_getState``/``mj_setState`` with ``mjSTATE_INTEGRATION``: positions,
        velocities, activations, controls, applied forces, the solver's warm start,
        time), the task's ``python_state()`` and the RNG. The next step is then bit for
        bit the step without the look-ahead. Position-derived quantities (body, geom and
        site poses) are recomputed with ``mj_kinematics``, as the iiwa base does after
        every step; velocity- and contact-derived ones are the look-ahead's until the
        next step recomputes them, so read those inside the task's step.

        The state reached is kept: a :meth:`step` with the same action from the same
        MuJoCo state (checked) restores it and returns what this step returned, instead
        of simulating again; a reset, a step or :meth:`restore_state` forgets it.
        """
        action = self._check_action(action)
        saved, kept = self.save_state(), self._ahead
        try:
            out = self._simulate(action)
            reached = self.save_state()
        finally:
            self.restore_state(saved)
        kept[action.tobytes()] = (saved[0], reached, out)
        self._ahead = kept
        return out[0].copy()

    # ------------------------------------------------------------------ internals
    def _check_action(self, action: Any) -> np.ndarray:
        arr = np.asarray(action, dtype=np.float64)
        if arr.shape != self.action_space.shape:
            raise ValueError(
                f"the action must have shape {self.action_space.shape}, got {arr.shape}"
            )
        return np.clip(arr, self._action_box.low, self._action_box.high)

    def _observation(self) -> np.ndarray:
        obs = np.asarray(self.task.gym_observation(), dtype=np.float32)
        return np.clip(obs, self._observation_box.low, self._observation_box.high)

    def _info(self) -> dict[str, Any]:
        gym_info = getattr(self.task, "gym_info", None)
        return dict(gym_info()) if callable(gym_info) else {}

    def _rng_state(self) -> dict[str, Any] | None:
        rng = getattr(self.task, "rng", None)
        return None if rng is None else copy.deepcopy(rng.bit_generator.state)

    def _set_rng_state(self, state: dict[str, Any] | None) -> None:
        if state is not None:
            self.task.rng.bit_generator.state = state

    def _close_renderer(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def lookahead_of(env: gym.Env[Any, Any]) -> Any:
    """The exact look-ahead of a (wrapped) :class:`RobosuiteEnv`, for a preset's teacher.

    Raises:
        TypeError: When ``env`` is not a robosuite task behind this adapter.

    """
    unwrapped = env.unwrapped
    if not isinstance(unwrapped, RobosuiteEnv):
        raise TypeError(f"a robosuite look-ahead needs a RobosuiteEnv, got {env!r}")
    return unwrapped.lookahead
