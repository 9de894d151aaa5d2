from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium import spaces
from testing_env import FakeEnv, ScriptedFeedback, linear_env

from tips_gym import presets
from tips_gym.feedback import ActionTeacher, Control, NoFeedback
from tips_gym.methods.dcoach import DCOACHWrapper


def wrap(env: gym.Env, feedback, **kwargs) -> DCOACHWrapper:
    kwargs.setdefault("n_normalisation_steps", 20)
    kwargs.setdefault("seed", 0)
    return DCOACHWrapper(env, feedback, **kwargs)


def test_feedback_executes_and_stores_the_corrected_action() -> None:
    env = wrap(linear_env(np.eye(2)), ScriptedFeedback([[1, -1], [0, 0]]), error_constant=0.5)
    obs, _ = env.reset(seed=0)
    proposed = np.array([0.8, 0.2], dtype=np.float32)
    _, _, _, _, info = env.step(proposed)
    assert info["tips"]["substituted"]
    np.testing.assert_allclose(info["tips"]["action"], [1.0, -0.3], atol=1e-6)  # clipped at 1
    assert len(env.demonstrations) == 1
    np.testing.assert_allclose(env.demonstrations.sample(1, np.random.default_rng(0)).actions,
                               [[1.0, -0.3]], atol=1e-6)  # fmt: skip
    _, _, _, _, info = env.step(proposed)
    assert not info["tips"]["substituted"]
    np.testing.assert_array_equal(info["tips"]["action"], proposed)


def test_discrete_feedback_moves_to_the_neighbouring_action() -> None:
    base = FakeEnv(
        spaces.Box(-1.0, 1.0, (2,), np.float32),
        spaces.Discrete(3),
        lambda s, a: s,
        lambda rng: rng.uniform(-1, 1, 2).astype(np.float32),
    )
    env = wrap(base, ScriptedFeedback([[1], [-1], [1]]))
    env.reset(seed=0)
    assert env.step(0)[4]["tips"]["action"] == 1
    assert env.step(0)[4]["tips"]["action"] == 0  # already the lowest
    assert env.step(2)[4]["tips"]["action"] == 2  # already the highest


def test_the_policy_learns_the_teachers_actions() -> None:
    """A noise-free action teacher on a linear task: the policy ends up near the expert."""
    target = np.array([0.6, -0.4], dtype=np.float32)
    teacher = ActionTeacher(lambda obs: target, threshold=0.05, noise="expert", seed=1)
    base = FakeEnv(
        spaces.Box(-1.0, 1.0, (2,), np.float32),
        spaces.Box(-1.0, 1.0, (2,), np.float32),
        lambda s, a: np.clip(0.9 * s + 0.05 * np.asarray(a), -1, 1).astype(np.float32),
        lambda rng: rng.uniform(-1, 1, 2).astype(np.float32),
        horizon=50,
    )
    env = wrap(base, teacher, error_constant=0.2, n_normalisation_steps=200)
    obs, _ = env.reset(seed=0)
    for _ in range(600):
        obs, _, terminated, truncated, _ = env.step(env.predict(obs)[0])
        if terminated or truncated:
            obs, _ = env.reset()
    np.testing.assert_allclose(env.predict(obs)[0], target, atol=0.1)
    assert env.episodes == 12
    assert env.last_episode["feedback_rate"] < 0.5


def test_updates_come_immediately_and_every_t_update_steps() -> None:
    env = wrap(linear_env(np.eye(2)), ScriptedFeedback([[1, 0]] + [[0, 0]] * 9), t_update=5)
    obs, _ = env.reset(seed=0)
    before = [p.detach().clone() for p in env.policy.parameters()]
    env.step(np.zeros(2, np.float32))
    after_feedback = [p.detach().clone() for p in env.policy.parameters()]
    assert any(not torch.equal(a, b) for a, b in zip(before, after_feedback, strict=True))
    for _ in range(3):
        env.step(np.zeros(2, np.float32))
    still = [p.detach().clone() for p in env.policy.parameters()]
    assert all(torch.equal(a, b) for a, b in zip(after_feedback, still, strict=True))
    env.step(np.zeros(2, np.float32))  # step 5: a batch update
    moved = [p.detach().clone() for p in env.policy.parameters()]
    assert any(not torch.equal(a, b) for a, b in zip(still, moved, strict=True))


def test_the_first_reset_standardises_the_policy_inputs() -> None:
    env = wrap(gym.make("Pendulum-v1"), NoFeedback(1), n_normalisation_steps=200)
    assert torch.equal(env.policy.normaliser.std, torch.ones(3))
    env.reset(seed=0)
    assert env.normalised
    assert not torch.equal(env.policy.normaliser.std, torch.ones(3))


def test_control_requests_end_the_episode() -> None:
    class Quitter(ScriptedFeedback):
        def control(self) -> Control:
            return Control.QUIT

    env = wrap(linear_env(np.eye(2)), Quitter([[0, 0]]))
    env.reset(seed=0)
    *_, truncated, _ = env.step(np.zeros(2, np.float32))
    assert truncated and env.quit_requested
    assert env.episodes == 1


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"error_constant": -1.0}, "error_constant"),
        ({"error_constant": [0.1, 0.1, 0.1]}, "error_constant"),
        ({"batch_size": 0}, "batch_size"),
        ({"learning_rate": 2.0}, "learning_rate"),
    ],
)
def test_bad_settings_are_refused(kwargs, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        wrap(linear_env(np.eye(2)), NoFeedback(2), **kwargs)


def test_wrong_feedback_shape_is_refused() -> None:
    env = wrap(linear_env(np.eye(2)), ScriptedFeedback([[1, 0, 0]]))
    env.reset(seed=0)
    with pytest.raises(ValueError):
        env.step(np.zeros(2, np.float32))


def test_cartpole_action_teacher_maps_the_two_pushes() -> None:
    env = gym.make("CartPole-v1")
    teacher = presets.make_action_teacher(env, "CartPole-v1", "expert", seed=0)
    wrapper = wrap(env, teacher, n_normalisation_steps=50)
    obs, _ = wrapper.reset(seed=0)
    expert = presets.get("CartPole-v1").expert(env)
    for _ in range(20):
        proposed = wrapper.predict(obs)[0]
        obs_before = obs
        obs, _, terminated, truncated, info = wrapper.step(proposed)
        assert info["tips"]["action"] == expert(obs_before)  # the correction is the expert's
        if terminated or truncated:
            break


def test_a_dcoach_run_writes_resumes_evaluates_and_replays(tmp_path) -> None:
    from tips_gym import runs

    run = runs.teach(
        "CartPole-v1", method="dcoach", episodes=2, seed=5, out=tmp_path / "run", quiet=True
    )
    config = runs.read_config(run)
    assert config["method"] == "dcoach"
    assert config["feedback_space"] == ["action"]
    rows = (run / runs.METRICS_FILE).read_text().splitlines()
    assert len(rows) == 3
    runs.resume(run, episodes=3, quiet=True)
    assert len((run / runs.METRICS_FILE).read_text().splitlines()) == 4
    wrapper, info = runs.load_run(run)
    assert isinstance(wrapper, DCOACHWrapper) and wrapper.episodes == 3
    assert runs.evaluate(run, episodes=1)["teaching_episodes"] == 3
    _, differences = runs.replay(run, quiet=True)
    assert differences == []


def test_an_interrupted_dcoach_run_resumes_as_if_uninterrupted(tmp_path) -> None:
    from tips_gym import runs

    whole = runs.teach(
        "CartPole-v1", method="dcoach", episodes=3, seed=6, out=tmp_path / "a", quiet=True
    )
    part = runs.teach(
        "CartPole-v1", method="dcoach", episodes=1, seed=6, out=tmp_path / "b", quiet=True
    )
    runs.resume(part, episodes=3, quiet=True)

    def columns(run):
        lines = (run / runs.METRICS_FILE).read_text().splitlines()
        keep = [i for i, name in enumerate(lines[0].split(",")) if name != "seconds"]
        return [[line.split(",")[i] for i in keep] for line in lines]

    assert columns(whole) == columns(part)


def test_unknown_methods_are_refused(tmp_path) -> None:
    from tips_gym import runs

    with pytest.raises(ValueError, match="method must be one of"):
        runs.teach("CartPole-v1", method="coach", out=tmp_path / "x", quiet=True)
