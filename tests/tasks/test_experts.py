from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from tips_gym.tasks.experts import CartPoleExpert, CartPoleParameters, _linear_model

pytestmark = pytest.mark.simulator


def _episode_return(expert: CartPoleExpert, seed: int) -> float:
    env = gym.make("CartPole-v1")
    obs, _ = env.reset(seed=seed)
    total, done = 0.0, False
    while not done:
        obs, reward, terminated, truncated, _ = env.step(expert(obs))
        total += float(reward)
        done = terminated or truncated
    env.close()
    return total


@pytest.mark.parametrize("seed", range(5))
def test_expert_alone_reaches_500(seed: int) -> None:
    env = gym.make("CartPole-v1")
    assert _episode_return(CartPoleExpert(env), seed) == 500.0


def test_default_constants_match_gymnasium() -> None:
    env = gym.make("CartPole-v1")
    assert CartPoleParameters.from_env(env) == CartPoleParameters()
    np.testing.assert_allclose(CartPoleExpert(env).gain, CartPoleExpert().gain)


@pytest.mark.parametrize("integrator", ["euler", "semi-implicit-euler"])
def test_linear_model_matches_the_simulator_near_upright(integrator: str) -> None:
    env = gym.make("CartPole-v1")
    env.reset(seed=0)
    cartpole = env.unwrapped
    cartpole.kinematics_integrator = integrator
    a, b = _linear_model(CartPoleParameters.from_env(env))

    def step(state: np.ndarray, action: int) -> np.ndarray:
        cartpole.state = state.copy()
        cartpole.step(action)
        return np.asarray(cartpole.state, dtype=np.float64)

    eps = 1e-6
    jacobian = np.column_stack(
        [(step(eps * e, 1) - step(-eps * e, 1)) / (2 * eps) for e in np.eye(4)]
    )
    np.testing.assert_allclose(jacobian, a, atol=1e-7)
    np.testing.assert_allclose(step(np.zeros(4), 1), b[:, 0], atol=1e-12)
    np.testing.assert_allclose(step(np.zeros(4), 0), -b[:, 0], atol=1e-12)


def test_closed_loop_is_stable() -> None:
    expert = CartPoleExpert()
    a, b = _linear_model(expert.parameters)
    eigenvalues = np.linalg.eigvals(a - b @ expert.gain[None])
    assert np.all(np.abs(eigenvalues) < 1.0)


def test_expert_pushes_toward_the_lean() -> None:
    expert = CartPoleExpert()
    assert expert(np.array([0.0, 0.0, 0.05, 0.0])) == 1
    assert expert(np.array([0.0, 0.0, -0.05, 0.0])) == 0
    assert isinstance(expert(np.zeros(4, dtype=np.float32)), int)


def test_constants_are_read_from_the_env() -> None:
    env = gym.make("CartPole-v1")
    env.unwrapped.masspole = 0.5
    expert = CartPoleExpert(env)
    assert expert.parameters.masspole == 0.5
    assert not np.allclose(expert.gain, CartPoleExpert().gain)


@pytest.mark.parametrize("shape", [(3,), (1, 4), (5,), ()])
def test_bad_observation_shape_raises(shape: tuple[int, ...]) -> None:
    with pytest.raises(ValueError, match="shape"):
        CartPoleExpert()(np.zeros(shape))


def test_non_cartpole_env_raises() -> None:
    with pytest.raises(TypeError, match="CartPole"):
        CartPoleExpert(gym.make("Pendulum-v1"))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"state_cost": (1.0, 1.0, 1.0)}, "state_cost"),
        ({"state_cost": (1.0, -1.0, 1.0, 1.0)}, "state_cost"),
        ({"action_cost": 0.0}, "action_cost"),
    ],
)
def test_bad_costs_raise(kwargs: dict[str, object], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        CartPoleExpert(**kwargs)  # type: ignore[arg-type]


def test_reacher_expert_puts_the_fingertip_on_the_fixed_target() -> None:
    import tips_gym  # noqa: F401  (registers TIPS/ReacherFixedTarget-v0)
    from tips_gym.tasks.experts import ReacherExpert

    env = gym.make("TIPS/ReacherFixedTarget-v0")
    expert = ReacherExpert()
    for seed in range(3):
        obs, _ = env.reset(seed=seed)
        start = np.linalg.norm(obs[8:10])
        done = False
        while not done:
            obs, _, terminated, truncated, _ = env.step(expert(obs))
            done = terminated or truncated
        assert start > 0.05
        assert np.linalg.norm(obs[8:10]) < 0.005  # within 5 mm after 50 steps


def test_reacher_expert_refuses_other_observations() -> None:
    from tips_gym.tasks.experts import ReacherExpert

    with pytest.raises(ValueError, match="shape \\(10,\\)"):
        ReacherExpert()(np.zeros(11))
    with pytest.raises(ValueError, match="kp"):
        ReacherExpert(kp=0.0)


def test_lunar_lander_expert_is_gymnasiums_heuristic() -> None:
    from gymnasium.envs.box2d.lunar_lander import heuristic

    from tips_gym.tasks.experts import LunarLanderExpert

    env = gym.make("LunarLanderContinuous-v3")
    expert = LunarLanderExpert()
    obs, _ = env.reset(seed=3)
    total, done = 0.0, False
    while not done:
        action = expert(obs)
        np.testing.assert_allclose(action, heuristic(env, obs), atol=1e-6)
        obs, reward, terminated, truncated, _ = env.step(action)
        total += float(reward)
        done = terminated or truncated
    assert total > 200  # it lands
    with pytest.raises(ValueError, match="shape \\(8,\\)"):
        expert.corrections(np.zeros(4))
