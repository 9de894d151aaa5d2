"""Look-ahead: where one action would take the simulator, leaving it as it was.

A simulated teacher asks where the expert's action and where the agent's action would
take the state. :class:`SimulatorLookahead` answers by stepping the simulator from a
snapshot and restoring it afterwards.
"""

from __future__ import annotations

import copy
import warnings
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any, Protocol, runtime_checkable

import gymnasium as gym
import numpy as np
from gymnasium.envs.classic_control import (
    AcrobotEnv,
    CartPoleEnv,
    Continuous_MountainCarEnv,
    MountainCarEnv,
    PendulumEnv,
)

__all__ = ["Lookahead", "SimulatorLookahead", "array_fields"]

#: Classic-control envs whose stepping changes only these attributes (and the RNG).
_CLASSIC_CONTROL = (AcrobotEnv, CartPoleEnv, Continuous_MountainCarEnv, MountainCarEnv, PendulumEnv)
_CLASSIC_ATTRIBUTES = ("state", "steps_beyond_terminated", "last_u")

#: Observation wrappers that keep state or render: applying them would change the env.
_STATEFUL_OBSERVATION_WRAPPERS = tuple(
    getattr(gym.wrappers, name)
    for name in ("AddRenderObservation", "FrameStackObservation", "MaxAndSkipObservation")
    if hasattr(gym.wrappers, name)
)

_STEP_AFTER_TERMINATED = r".*already returned terminated = True"


@runtime_checkable
class Lookahead(Protocol):
    """The observation the env would reach from its current state with ``action``.

    A look-ahead must leave the env exactly as it was.
    """

    def __call__(self, action: Any) -> Any:
        """Return the next observation after ``action``, leaving the env unchanged."""


class _Snapshot(Protocol):
    def save(self) -> Any: ...

    def restore(self, saved: Any) -> None: ...


class _AttributeSnapshot:
    """Copies the attributes a classic-control step changes, and the env's RNG."""

    def __init__(self, env: gym.Env[Any, Any]) -> None:
        self._env = env
        self._names = tuple(name for name in _CLASSIC_ATTRIBUTES if hasattr(env, name))

    def save(self) -> Any:
        if getattr(self._env, "state", None) is None:
            raise RuntimeError("the env has no state yet; call env.reset() before a look-ahead")
        values = {name: copy.deepcopy(getattr(self._env, name)) for name in self._names}
        return values, _rng_state(self._env)

    def restore(self, saved: Any) -> None:
        values, rng = saved
        for name, value in values.items():
            setattr(self._env, name, value)
        _set_rng_state(self._env, rng)


class _MujocoSnapshot:
    """Copies ``MjData`` (the state and the derived quantities) and the env's RNG.

    ``mj_getState``/``mj_setState`` followed by ``mj_forward`` is not exact here:
    Gymnasium's MuJoCo step leaves the derived quantities (body positions, which some
    observations read) from the last sub-step's forward pass, before integration, and a
    fresh ``mj_forward`` recomputes them for the integrated state. So the snapshot
    restores the integration state with ``mj_setState`` (everything the next
    ``mj_step`` starts from, warm start included) and then every array of ``MjData``
    as it was, field by field (MuJoCo 3.3's Python bindings have no ``mj_copyData``).
    Arrays whose size changed during the look-ahead (constraint rows, contacts) and the
    island solver's scratch (arena memory the bindings hand out as copies) are the next
    step's to recompute, and it does: ``mj_step`` starts with a forward pass.
    """

    def __init__(self, env: gym.Env[Any, Any]) -> None:
        import mujoco

        self._mujoco = mujoco
        self._env = env
        data = env.data  # type: ignore[attr-defined]
        self._spec = mujoco.mjtState.mjSTATE_INTEGRATION
        self._state = np.empty(mujoco.mj_stateSize(env.model, self._spec))  # type: ignore[attr-defined]
        self._fields = array_fields(data)

    def save(self) -> Any:
        env = self._env
        data = env.data  # type: ignore[attr-defined]
        self._mujoco.mj_getState(env.model, data, self._state, self._spec)  # type: ignore[attr-defined]
        arrays = {name: getattr(data, name).copy() for name in self._fields}
        return self._state.copy(), arrays, _rng_state(env)

    def restore(self, saved: Any) -> None:
        env = self._env
        state, arrays, rng = saved
        data = env.data  # type: ignore[attr-defined]
        self._mujoco.mj_setState(env.model, data, state, self._spec)  # type: ignore[attr-defined]
        for name, value in arrays.items():
            target = getattr(data, name)
            if target.shape == value.shape:
                target[...] = value
        _set_rng_state(env, rng)


def array_fields(data: Any) -> list[str]:
    """The names of ``data``'s writable numpy arrays (the fields of an ``MjData``)."""
    return [name for name in dir(data) if _is_array_field(data, name)]


def _is_array_field(data: Any, name: str) -> bool:
    """Whether ``data.name`` is a writable numpy array (a field of ``MjData``)."""
    if name.startswith("_"):
        return False
    try:
        value = getattr(data, name)
    except Exception:  # some properties raise for models without the feature
        return False
    return isinstance(value, np.ndarray) and value.flags.writeable


def _rng_state(env: gym.Env[Any, Any]) -> dict[str, Any] | None:
    rng = getattr(env, "_np_random", None)
    return None if rng is None else copy.deepcopy(rng.bit_generator.state)


def _set_rng_state(env: gym.Env[Any, Any], state: dict[str, Any] | None) -> None:
    if state is not None:
        env._np_random.bit_generator.state = state  # type: ignore[union-attr]


def _is_mujoco_env(env: gym.Env[Any, Any]) -> bool:
    try:
        from gymnasium.envs.mujoco import MujocoEnv
    except ImportError:  # mujoco not installed
        return False
    return isinstance(env, MujocoEnv)


def _snapshot_for(env: gym.Env[Any, Any]) -> _Snapshot:
    if isinstance(env, _CLASSIC_CONTROL):
        return _AttributeSnapshot(env)
    if _is_mujoco_env(env):
        return _MujocoSnapshot(env)
    raise TypeError(
        f"SimulatorLookahead cannot snapshot {type(env).__name__}: accepted are Gymnasium's "
        "classic-control envs (CartPole, Pendulum, MountainCar, MountainCarContinuous, "
        "Acrobot) and MuJoCo envs (gymnasium.envs.mujoco.MujocoEnv). For other envs "
        "(e.g. Box2D) pass a custom lookahead= callable (action -> next observation); "
        "for LunarLander, tips_gym.tasks.lunar_lander.LunarLanderLookahead"
    )


def _observation_transforms(env: gym.Env[Any, Any]) -> list[Callable[[Any], Any]]:
    """Collect the observation maps of ``env``'s wrappers, innermost first.

    Raises:
        TypeError: When a wrapper changes observations in a way that depends on its
            own state (it cannot be replayed on a look-ahead without changing it).

    """
    transforms: list[Callable[[Any], Any]] = []
    layer: Any = env
    while isinstance(layer, gym.Wrapper):
        if isinstance(layer, _STATEFUL_OBSERVATION_WRAPPERS) or (
            isinstance(layer, gym.ObservationWrapper)
            and not isinstance(layer, gym.wrappers.TransformObservation)
        ):
            raise TypeError(
                f"SimulatorLookahead cannot replay the observation wrapper "
                f"{type(layer).__name__} (it keeps state or renders); accepted are "
                "stateless TransformObservation wrappers. Pass a custom lookahead= "
                "callable instead"
            )
        if isinstance(layer, gym.ObservationWrapper):
            transforms.append(layer.observation)
        layer = layer.env
    return transforms[::-1]


@contextmanager
def _quiet(env: gym.Env[Any, Any]) -> Iterator[None]:
    """No rendering and no "step after terminated" warning while looking ahead."""
    render_mode = env.render_mode
    if render_mode == "human":
        env.render_mode = None
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=_STEP_AFTER_TERMINATED)
            yield
    finally:
        env.render_mode = render_mode


class SimulatorLookahead:
    """Look ahead by stepping ``env.unwrapped`` from a snapshot, then restoring it.

    Classic-control envs are snapshot by copying the attributes a step changes
    (``state``, ``steps_beyond_terminated``, ``last_u`` where present); MuJoCo envs by
    copying their ``MjData``. The env's RNG is restored too. The step bypasses the
    wrappers (``TimeLimit`` does not count it), never renders, and the stateless
    observation wrappers around the env are applied to its observation, so that it has
    the form the agent sees.

    Args:
        env: The env to look ahead in (wrapped or not).

    Raises:
        TypeError: For envs that cannot be snapshot (e.g. Box2D), or observation
            wrappers that cannot be replayed; pass a custom ``lookahead=`` instead.

    Example:
        >>> import gymnasium as gym
        >>> env = gym.make("CartPole-v1")
        >>> obs, _ = env.reset(seed=0)
        >>> lookahead = SimulatorLookahead(env)
        >>> bool(lookahead(1)[3] < lookahead(0)[3])  # pushing right turns the pole left
        True
        >>> state = env.unwrapped.state.copy()
        >>> _ = lookahead(0)
        >>> bool((env.unwrapped.state == state).all())
        True

    """

    def __init__(self, env: gym.Env[Any, Any]) -> None:
        if not isinstance(env, gym.Env):
            raise TypeError(f"SimulatorLookahead needs a gymnasium.Env, got {env!r}")
        self._env = env.unwrapped
        self._snapshot = _snapshot_for(self._env)
        self._transforms = _observation_transforms(env)

    def __call__(self, action: Any) -> Any:
        """Return the observation ``env`` would reach with ``action``; ``env`` is unchanged."""
        saved = self._snapshot.save()
        try:
            with _quiet(self._env):
                obs = self._env.step(action)[0]
        finally:
            self._snapshot.restore(saved)
        return copy.deepcopy(self._observe(obs))

    def rollout(self, policy: Callable[[Any], Any], obs: Any, steps: int) -> Any:
        """The observation after ``steps`` steps of ``policy`` from ``obs``; ``env`` is unchanged.

        ``obs`` is the env's current observation (the form the agent sees); ``policy``
        maps such an observation to an action. The rollout stops early where the env
        terminates.
        """
        if isinstance(steps, bool) or not isinstance(steps, int | np.integer) or steps < 1:
            raise ValueError(f"steps must be an int >= 1, got {steps!r}")
        saved = self._snapshot.save()
        try:
            with _quiet(self._env):
                for _ in range(int(steps)):
                    raw, _, terminated, _, _ = self._env.step(policy(obs))
                    obs = self._observe(raw)
                    if terminated:
                        break
        finally:
            self._snapshot.restore(saved)
        return copy.deepcopy(obs)

    def _observe(self, obs: Any) -> Any:
        """The unwrapped env's observation in the form the agent sees."""
        for transform in self._transforms:
            obs = transform(obs)
        return obs
