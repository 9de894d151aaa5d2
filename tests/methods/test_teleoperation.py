"""Tele-operation baselines: the demonstrators, both wrappers, their runs and the CLI."""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pygame
import pytest
import torch
from gymnasium import spaces
from testing_env import FakeEnv, ScriptedFeedback, linear_env
from windows import ScheduledWindow, key

from tips_gym import cli, presets, runs
from tips_gym.core.spaces import FeedbackSpace
from tips_gym.core.wrapper import TIPSWrapper
from tips_gym.data.demonstrations import read_episodes
from tips_gym.feedback import Control, NoFeedback, NoiseModel
from tips_gym.feedback.keyboard import KeyboardFeedback
from tips_gym.feedback.teleop import KeyboardTeleop
from tips_gym.methods.teleoperation import (
    ActionTeleopWrapper,
    SimulatedDemonstrator,
    StateTeleopWrapper,
    neutral_action,
)

pytestmark = pytest.mark.window

BOX = spaces.Box(-1.0, 1.0, (2,), np.float32)


def metrics(run: Path) -> list[dict[str, str]]:
    with (run / runs.METRICS_FILE).open(newline="") as handle:
        return list(csv.DictReader(handle))


def without_seconds(rows: list[dict[str, str]]) -> list[dict[str, str]]:
    return [{k: v for k, v in row.items() if k != "seconds"} for row in rows]


class Script:
    """A demonstrator that commands from a list (cycled), None meaning 'hold'."""

    def __init__(self, commands: list[Any]) -> None:
        self.commands, self.calls, self.resets = commands, 0, 0

    def reset(self, obs: Any, info: Any) -> None:
        self.resets += 1

    def __call__(self, obs: Any) -> Any:
        i, self.calls = self.calls, self.calls + 1
        return self.commands[i % len(self.commands)]

    def close(self) -> None:
        pass


# ----------------------------------------------------------------------------- neutral


def test_the_neutral_action_is_zero_or_the_middle_action() -> None:
    np.testing.assert_array_equal(neutral_action(BOX), [0.0, 0.0])
    np.testing.assert_array_equal(neutral_action(spaces.Box(0.5, 1.0, (1,))), [0.5])  # clipped
    assert neutral_action(spaces.Discrete(2)) == 0
    assert neutral_action(spaces.Discrete(3)) == 1
    assert neutral_action(spaces.Discrete(3, start=-1)) == 0
    assert neutral_action(spaces.Discrete(3), 2) == 2
    with pytest.raises(ValueError, match="not an action"):
        neutral_action(spaces.Discrete(2), 5)
    with pytest.raises(ValueError, match="outside"):
        neutral_action(BOX, [2.0, 0.0])
    with pytest.raises(ValueError, match="shape"):
        neutral_action(BOX, [0.0, 0.0, 0.0])


# ----------------------------------------------------------------------------- demonstrator


def demo(target: Any, noise: Any = "expert", space: Any = BOX, **kwargs: Any):
    d = SimulatedDemonstrator(lambda obs: target, space, noise=noise, seed=0, **kwargs)
    d.reset(None, {})
    return d


def test_a_noise_free_demonstrator_commands_the_expert_action_and_then_holds() -> None:
    d = demo(np.array([0.5, -0.2]), threshold=0.1)
    np.testing.assert_allclose(d(None), [0.5, -0.2], atol=1e-6)
    assert d(None) is None  # nothing to change
    d = demo(np.array([0.5, -0.05]), threshold=0.1)
    np.testing.assert_allclose(d(None), [0.5, 0.0], atol=1e-6)  # within the threshold: kept
    assert d.given == 1 and d.steps == 1


def test_one_key_moves_only_the_largest_change() -> None:
    d = demo(np.array([0.3, -0.8]), NoiseModel(one_key=True), threshold=0.1)
    np.testing.assert_allclose(d(None), [0.0, -0.8], atol=1e-6)
    np.testing.assert_allclose(d(None), [0.3, -0.8], atol=1e-6)  # then the other one


def test_a_wrong_sign_mirrors_the_change_about_the_command() -> None:
    d = demo(np.array([0.4, -0.6]), NoiseModel(wrong_sign_probability=1.0), threshold=0.1)
    np.testing.assert_allclose(d(None), [-0.4, 0.6], atol=1e-6)
    # from there the (mirrored) change is 0.8 and 1.2: clipped into the box
    np.testing.assert_allclose(d(None), [-1.0, 1.0], atol=1e-6)


def test_without_probability_the_command_is_always_held() -> None:
    d = demo(np.array([0.5, 0.5]), NoiseModel(feedback_probability=0.0), threshold=0.1)
    assert all(d(None) is None for _ in range(50))
    assert d.steps == 50 and d.given == 0


def test_the_reaction_delay_commands_what_was_decided_earlier() -> None:
    targets = iter([np.array([0.5, 0.0]), np.array([-0.5, 0.0])] + [np.array([-0.5, 0.0])] * 10)
    d = SimulatedDemonstrator(lambda obs: next(targets), BOX, noise=NoiseModel(delay=2), seed=0)
    d.reset(None, {})
    assert d(None) is None and d(None) is None  # the first two steps
    np.testing.assert_allclose(d(None), [0.5, 0.0])  # decided at step 0
    np.testing.assert_allclose(d(None), [-0.5, 0.0])  # decided at step 1 (from neutral)
    d.reset(None, {})  # a new episode drops what is pending
    assert d(None) is None


def test_discrete_commands_are_action_indices() -> None:
    two = demo(1, space=spaces.Discrete(2))
    assert two(None) == 1 and two(None) is None
    flipped = demo(1, NoiseModel(wrong_sign_probability=1.0), space=spaces.Discrete(2))
    assert all(flipped(None) is None for _ in range(5))  # two actions: the key stays
    three = demo(2, NoiseModel(wrong_sign_probability=1.0), space=spaces.Discrete(3))
    assert three(None) == 0  # from the middle (1): mirrored to 0
    assert three(None) is None  # from 0 the mirror of 2 is -2, clipped to 0: held


def test_the_demonstrators_state_resumes_its_draws() -> None:
    rng = np.random.default_rng(0)
    targets = [rng.uniform(-1, 1, 2) for _ in range(200)]
    head = iter(targets)
    first = SimulatedDemonstrator(lambda obs: next(head), BOX, threshold=0.05, seed=3)
    first.reset(None, {})
    for _ in range(100):
        first(None)
    saved = json.loads(json.dumps({k: v for k, v in first.state_dict().items() if k != "rng"}))
    saved["rng"] = first.state_dict()["rng"]
    first.reset(None, {})  # an episode boundary, where a run checkpoints
    tail = [first(None) for _ in range(100)]
    rest = iter(targets[100:])
    again = SimulatedDemonstrator(lambda obs: next(rest), BOX, threshold=0.05, seed=99)
    again.load_state_dict(saved)
    again.reset(None, {})
    got = [again(None) for _ in range(100)]
    assert again.steps == first.steps == 200 and again.given == first.given
    for a, b in zip(tail, got, strict=True):
        assert (a is None and b is None) or np.array_equal(a, b)
    assert sum(a is not None for a in tail) > 10  # the non-expert commands now and then


# ----------------------------------------------------------------------------- action wrapper


def test_the_command_is_executed_and_held_and_the_agent_is_ignored() -> None:
    script = Script([np.array([0.5, 0.0], np.float32), None, np.zeros(2, np.float32)])
    env = ActionTeleopWrapper(linear_env(np.eye(2)), script)
    obs, _ = env.reset(seed=0)
    assert script.resets == 1
    np.testing.assert_array_equal(env.predict(obs)[0], [0.0, 0.0])  # neutral before a command
    *_, info = env.step(np.array([-1.0, -1.0], np.float32))
    np.testing.assert_allclose(info["tips"]["action"], [0.5, 0.0])
    assert info["tips"]["substituted"] and info["tips"]["feedback"].tolist() == [1, 0]
    *_, info = env.step(np.array([-1.0, -1.0], np.float32))  # None: held
    np.testing.assert_allclose(info["tips"]["action"], [0.5, 0.0])
    assert not info["tips"]["substituted"] and info["tips"]["feedback"].tolist() == [0, 0]
    *_, info = env.step(np.array([-1.0, -1.0], np.float32))  # released to neutral
    np.testing.assert_allclose(info["tips"]["action"], [0.0, 0.0])
    assert not info["tips"]["substituted"]
    np.testing.assert_allclose(env.predict(obs)[0], [0.0, 0.0])


def test_an_episode_reports_the_demonstrators_return_and_command_rate() -> None:
    commands = [np.array([0.2, 0.0], np.float32), None, None, None]
    env = ActionTeleopWrapper(linear_env(np.eye(2), horizon=8), Script(commands))
    obs, _ = env.reset(seed=0)
    done = False
    while not done:
        obs, _, terminated, truncated, _ = env.step(env.predict(obs)[0])
        done = terminated or truncated
    row = env.last_episode
    assert row["return"] == -8.0 and row["steps"] == 8
    assert row["feedback_steps"] == 2 and row["feedback_rate"] == 0.25
    assert np.isnan(row["policy_loss"]) and np.isnan(row["fdm_loss"])
    assert row["demonstrations"] == 8 and env.episodes == 1


def test_discrete_commands_count_whenever_given() -> None:
    base = FakeEnv(BOX, spaces.Discrete(3), lambda s, a: s, lambda rng: np.zeros(2, np.float32))
    env = ActionTeleopWrapper(base, Script([2, None, 0]))
    env.reset(seed=0)
    steps = [env.step(0)[4]["tips"] for _ in range(3)]
    assert [t["action"] for t in steps] == [2, 2, 0]
    assert [t["substituted"] for t in steps] == [True, False, True]
    assert [t["feedback"].tolist() for t in steps] == [[1], [0], [1]]


def test_bad_commands_and_demonstrators_are_refused() -> None:
    with pytest.raises(TypeError, match="callable"):
        ActionTeleopWrapper(linear_env(np.eye(2)), object())  # type: ignore[arg-type]
    env = ActionTeleopWrapper(linear_env(np.eye(2)), Script([np.zeros(3)]))
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        env.step(None)
    base = FakeEnv(BOX, spaces.Discrete(2), lambda s, a: s, lambda rng: np.zeros(2, np.float32))
    env = ActionTeleopWrapper(base, Script([7]))
    env.reset(seed=0)
    with pytest.raises(ValueError, match="not an action"):
        env.step(0)


def test_control_requests_end_the_teleoperated_episode() -> None:
    class Quitter(Script):
        def control(self) -> Control:
            return Control.QUIT

    env = ActionTeleopWrapper(linear_env(np.eye(2)), Quitter([None]))
    env.reset(seed=0)
    *_, truncated, info = env.step(None)
    assert truncated and env.quit_requested and env.episodes == 1
    assert info["tips"]["control"] == "quit"


def test_the_action_teleop_state_round_trips_and_checks_its_method() -> None:
    env = ActionTeleopWrapper(linear_env(np.eye(2), horizon=3), Script([None]))
    env.reset(seed=0)
    for _ in range(3):
        env.step(None)
    state = env.state_dict()
    other = ActionTeleopWrapper(linear_env(np.eye(2)), Script([None]))
    other.load_state_dict(state)
    assert other.episodes == 1 and other.total_steps == 3
    with pytest.raises(ValueError, match="not an action tele-operation"):
        other.load_state_dict({**state, "method": "dcoach"})


# ----------------------------------------------------------------------------- state wrapper


def state_teleop(feedback: Any, cls: Any = StateTeleopWrapper, **kwargs: Any) -> Any:
    env = linear_env(np.eye(2), horizon=10)
    space = FeedbackSpace.from_indices([0, 1])
    settings = {"n_exploration_steps": 200, "fdm_initial_updates": 100, "seed": 0,
                "error_constant": 0.1}  # fmt: skip
    return cls(env, feedback, space, progress=False, **{**settings, **kwargs})


def test_state_teleop_selects_like_tips_and_holds_without_feedback() -> None:
    script = [[1, 0], [0, 0], [0, 0], [-1, 1]]
    teleop = state_teleop(ScriptedFeedback(script), idle="hold")
    tips = state_teleop(ScriptedFeedback(script), cls=TIPSWrapper)
    obs_a, _ = teleop.reset(seed=1)
    obs_b, _ = tips.reset(seed=1)
    np.testing.assert_array_equal(teleop.predict(obs_a)[0], [0.0, 0.0])  # neutral at the start
    before = [p.detach().clone() for p in teleop.policy.parameters()]
    executed = []
    for i in range(4):
        *_, a = teleop.step(np.ones(2, np.float32))
        *_, b = tips.step(tips.predict(obs_b)[0])
        executed.append(a["tips"]["action"])
        assert a["tips"]["substituted"] == (i in (0, 3))
        if i == 0:  # same state, same feedback: the same selection as TIPS
            assert b["tips"]["substituted"]
            np.testing.assert_allclose(a["tips"]["action"], b["tips"]["action"])
            np.testing.assert_allclose(a["tips"]["desired"], b["tips"]["desired"])
    np.testing.assert_array_equal(executed[1], executed[0])  # held
    np.testing.assert_array_equal(executed[2], executed[0])
    after = list(teleop.policy.parameters())
    assert all(torch.equal(x, y) for x, y in zip(before, after, strict=True))  # no learning
    assert len(teleop.demonstrations) == 0 and len(tips.demonstrations) == 2


def test_state_teleop_holds_the_state_without_feedback_by_default() -> None:
    teleop = state_teleop(ScriptedFeedback([[1, 0], [0, 0], [0, 0]]), n_action_samples=1000)
    assert teleop.config["idle"] == "state"
    teleop.reset(seed=2)
    first = teleop.step(None)[4]["tips"]
    realiser = teleop.realiser
    for _ in range(2):
        flat = torch.as_tensor(realiser.flat)[None]
        now = realiser.coordinates(realiser.flat[None])[0]
        info = teleop.step(None)[4]["tips"]
        assert not info["substituted"]
        held, chosen = (
            torch.as_tensor(realiser.codec.encode(torch.as_tensor(a)[None]))
            for a in (first["action"], info["action"])
        )
        with torch.no_grad():
            predicted = [
                realiser.coordinates(teleop.fdm.predict(flat, a).numpy())[0] for a in (held, chosen)
            ]
        # The chosen action keeps the coordinates where they are, unlike holding the action.
        assert np.linalg.norm(predicted[1] - now) < 0.1 < np.linalg.norm(predicted[0] - now)


def test_state_teleop_can_execute_the_neutral_action_without_feedback() -> None:
    teleop = state_teleop(ScriptedFeedback([[1, 0], [0, 0]]), idle="neutral")
    teleop.reset(seed=0)
    first = teleop.step(None)[4]["tips"]
    second = teleop.step(None)[4]["tips"]
    assert first["substituted"] and np.any(first["action"] != 0)
    np.testing.assert_array_equal(second["action"], [0.0, 0.0])
    assert teleop.config["idle"] == "neutral"
    with pytest.raises(ValueError, match="idle"):
        state_teleop(NoFeedback(2), idle="zero")


def test_state_teleop_episodes_report_feedback_and_fdm_loss_but_no_policy_loss() -> None:
    teleop = state_teleop(ScriptedFeedback([[1, 0], [0, 0]]))
    obs, _ = teleop.reset(seed=0)
    done = False
    while not done:
        obs, _, terminated, truncated, _ = teleop.step(teleop.predict(obs)[0])
        done = terminated or truncated
    row = teleop.last_episode
    assert row["steps"] == 10 and row["feedback_steps"] == 5
    assert np.isfinite(row["fdm_loss"]) and np.isnan(row["policy_loss"])
    assert row["demonstrations"] == 10
    assert teleop.state_dict()["method"] == "teleop-state"
    with pytest.raises(ValueError, match="not a state tele-operation"):
        teleop.load_state_dict({**teleop.state_dict(), "method": "tips"})


def test_state_teleop_explores_between_episodes_with_exploration_actions_only() -> None:
    teleop = state_teleop(ScriptedFeedback([[1, 0]]), error_constant=1e-4,
                          n_exploration_steps=20, max_exploration_steps=200, keep_exploring=True,
                          fdm_initial_updates=0, fdm_updates_per_episode=0)  # fmt: skip
    for episode in range(3):
        obs, _ = teleop.reset(seed=episode)
        done = False
        while not done:
            obs, _, terminated, truncated, _ = teleop.step(teleop.predict(obs)[0])
            done = terminated or truncated
    teleop.reset(seed=3)
    rounds = [r for r in teleop.realiser.report.rounds if "episode" in r]
    assert [r["episode"] for r in rounds] == [0, 1, 2]
    actions = teleop.experience.latest(20).actions  # the last round: uniform in [-1, 1]
    assert np.abs(actions).max() <= 1.0 and len(np.unique(actions.round(6))) == 40


def test_make_teleop_builds_both_modes_with_the_task_settings() -> None:
    action = presets.make_teleop("CartPole-v1", "action", seed=0)
    assert isinstance(action, ActionTeleopWrapper)
    assert isinstance(action.feedback, SimulatedDemonstrator)
    assert action.config == {"neutral_action": 0}
    state = presets.make_teleop("CartPole-v1", "teleop-state", seed=0, n_exploration_steps=50)
    assert isinstance(state, StateTeleopWrapper)
    assert state.config["n_exploration_steps"] == 50
    assert state.config["n_action_samples"] == 10
    with pytest.raises(ValueError, match="mode"):
        presets.make_teleop("CartPole-v1", "joystick", seed=0)
    for wrapper in (action, state):
        wrapper.close()


# ----------------------------------------------------------------------------- runs


@pytest.mark.parametrize("method", ["teleop-action", "teleop-state"])
def test_an_interrupted_teleop_run_resumes_as_if_uninterrupted(tmp_path: Path, method: str) -> None:
    settings: dict[str, Any] = {"method": method, "seed": 2, "quiet": True}
    if method == "teleop-state":
        settings["overrides"] = {"n_exploration_steps": 200, "fdm_initial_updates": 200}
    whole = runs.teach("CartPole-v1", episodes=3, out=tmp_path / "a", **settings)
    part = runs.teach("CartPole-v1", episodes=1, out=tmp_path / "b", **settings)
    runs.resume(part, episodes=3, quiet=True)
    assert without_seconds(metrics(whole)) == without_seconds(metrics(part))
    assert (whole / runs.LOG).read_text() == (part / runs.LOG).read_text()
    for a, b in zip(read_episodes(whole), read_episodes(part), strict=True):
        for name in ("observations", "actions", "rewards", "feedback", "substituted"):
            np.testing.assert_array_equal(a[name], b[name])
    config = runs.read_config(part)
    assert config["method"] == method
    assert config["overrides"] == settings.get("overrides")
    rows = metrics(whole)
    assert all(row["policy_loss"] == "" for row in rows)
    assert all((row["fdm_loss"] != "") == (method == "teleop-state") for row in rows)
    _, differences = runs.replay(whole, quiet=True)
    assert differences == []


def test_teleop_runs_have_no_policy_to_load_or_evaluate(tmp_path: Path) -> None:
    run = runs.teach("CartPole-v1", method="teleop-action", episodes=1, out=tmp_path / "r",
                     quiet=True)  # fmt: skip
    with pytest.raises(ValueError, match="no policy"):
        runs.load_run(run)
    with pytest.raises(ValueError, match="no policy"):
        runs.evaluate(run)
    with pytest.raises(ValueError, match="no policy to evaluate"):
        runs.teach("CartPole-v1", method="teleop-state", eval_episodes=2, out=tmp_path / "x",
                   quiet=True)  # fmt: skip
    assert not (tmp_path / "x").exists()


def test_overrides_are_checked_stored_and_reused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"unknown wrapper setting\(s\) \['n_exploration'\]"):
        runs.teach("CartPole-v1", overrides={"n_exploration": 10}, out=tmp_path / "x", quiet=True)
    with pytest.raises(ValueError, match="set by the run itself"):
        runs.teach("CartPole-v1", overrides={"seed": 1}, out=tmp_path / "x", quiet=True)
    with pytest.raises(ValueError, match="accepted are \\['neutral_action'\\]"):
        runs.teach("CartPole-v1", method="teleop-action", overrides={"t_update": 3},
                   out=tmp_path / "x", quiet=True)  # fmt: skip
    with pytest.raises(ValueError, match="n_exploration_steps"):  # the wrapper's own check
        runs.teach("CartPole-v1", overrides={"n_exploration_steps": -1}, out=tmp_path / "x",
                   quiet=True)  # fmt: skip
    assert not (tmp_path / "x").exists()
    run = runs.teach("CartPole-v1", episodes=1, seed=4, out=tmp_path / "r", quiet=True,
                     overrides={"n_exploration_steps": 200, "fdm_hidden": (8, 8)})  # fmt: skip
    config = runs.read_config(run)
    assert config["overrides"] == {"n_exploration_steps": 200, "fdm_hidden": [8, 8]}
    assert config["wrapper"]["n_exploration_steps"] == 200
    (run / runs.CHECKPOINT).unlink()  # resuming from scratch must build it the same way
    runs.resume(run, episodes=1, quiet=True)
    assert runs.read_config(run)["wrapper"]["fdm_hidden"] == [8, 8]
    dcoach = runs.teach("CartPole-v1", method="dcoach", episodes=1, out=tmp_path / "d",
                        quiet=True, overrides={"n_normalisation_steps": 30})  # fmt: skip
    assert runs.read_config(dcoach)["wrapper"]["n_normalisation_steps"] == 30


def test_the_cli_teaches_with_a_teleop_method(tmp_path: Path, capsys: Any) -> None:
    out = tmp_path / "cli"
    code = cli.main(["teach", "CartPole-v1", "--method", "teleop-action", "--teacher",
                     "non_expert", "--episodes", "2", "--out", str(out), "--quiet"])  # fmt: skip
    assert code == 0 and "run folder" in capsys.readouterr().out
    assert len(metrics(out)) == 2 and len(read_episodes(out)) == 2
    assert cli.main(["evaluate", str(out)]) == 2
    assert "no policy" in capsys.readouterr().err


# ----------------------------------------------------------------------------- a person


def test_a_person_teleoperates_cartpole_with_the_arrow_keys(tmp_path: Path) -> None:
    env = gym.make("CartPole-v1")
    source = KeyboardTeleop(env.action_space)
    env.close()
    schedule = {
        (0, 3): [key(pygame.KEYDOWN, pygame.K_RIGHT)],
        (0, 6): [key(pygame.KEYUP, pygame.K_RIGHT)],
        (0, 8): [key(pygame.KEYDOWN, pygame.K_SPACE)],
    }
    window = ScheduledWindow(schedule, source=source, fps=240, countdown=0)
    run = runs.teach("CartPole-v1", method="teleop-action", teacher="keyboard", episodes=1,
                     out=tmp_path / "person", feedback=source, window=window,
                     quiet=True)  # fmt: skip
    episode = read_episodes(run)[0]
    # held Right at steps 3-5, released (the last push is held), ended by Space at step 8
    assert episode["actions"].tolist() == [0, 0, 0, 1, 1, 1, 1, 1, 1]
    assert episode["substituted"].tolist() == [False] * 3 + [True] * 3 + [False] * 3
    assert episode["truncations"][-1]
    row = metrics(run)[0]
    assert row["steps"] == "9" and row["feedback_steps"] == "3"
    _, differences = runs.replay(run, quiet=True)
    assert differences == []


def test_a_person_teleoperates_in_state_space_with_keyboard_feedback(tmp_path: Path) -> None:
    source = KeyboardFeedback(presets.get("CartPole-v1").space().names)
    schedule = {
        (0, 2): [key(pygame.KEYDOWN, pygame.K_LEFT)],
        (0, 4): [key(pygame.KEYUP, pygame.K_LEFT)],
        (0, 6): [key(pygame.KEYDOWN, pygame.K_SPACE)],
    }
    window = ScheduledWindow(schedule, source=source, fps=240, countdown=0)
    run = runs.teach("CartPole-v1", method="teleop-state", teacher="keyboard", episodes=1,
                     out=tmp_path / "person", feedback=source, window=window, quiet=True,
                     overrides={"n_exploration_steps": 200})  # fmt: skip
    episode = read_episodes(run)[0]
    assert episode["substituted"].tolist() == [False, False, True, True, False, False, False]
    assert episode["actions"][0] == 0  # neutral at the start; then the state is held
    assert episode["actions"][4:].tolist() == [episode["actions"][3]] * 3  # held after it
    assert metrics(run)[0]["feedback_steps"] == "2"
