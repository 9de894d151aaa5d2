"""Intention teachers: one intention, two interfaces, the same inputs, the same noise."""

from __future__ import annotations

import csv
import inspect
import json
from dataclasses import fields
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from tips_gym import presets, runs
from tips_gym.feedback.competence import obey
from tips_gym.feedback.intention import (
    ExpertIntention,
    IntentionActionTeacher,
    IntentionStateTeacher,
    MentalModel,
    Moment,
)
from tips_gym.feedback.lookahead import SimulatorLookahead
from tips_gym.feedback.teachers import NoiseModel
from tips_gym.study.competence import competent
from tips_gym.study.teacher_check import COMPETENCES, check_task, format_rows
from tips_gym.tasks import intention as intended
from tips_gym.tasks.experts import CartPoleExpert, LunarLanderExpert, ReacherExpert
from tips_gym.tasks.fair import GOALS

EXPERTS = (CartPoleExpert, ReacherExpert, LunarLanderExpert)


class Recording:
    """An intention that records every call the interfaces make of it."""

    def __init__(self, inner: Any) -> None:
        self.inner, self.calls, self.moments = inner, [], []

    def moment(self, obs: Any, action: Any) -> Moment:
        self.calls.append("moment")
        moment = self.inner.moment(obs, action)
        self.moments.append(moment)
        return moment

    def outcomes(self, actions: Any) -> np.ndarray:
        self.calls.append("outcomes")
        return self.inner.outcomes(actions)


class AlwaysOff:
    """Every proposal lands 1.0 below the target on every coordinate."""

    def __init__(self, k: int = 2) -> None:
        self.k = k

    def moment(self, obs: Any, action: Any) -> Moment:
        return Moment(obs, action, np.zeros(self.k), np.ones(self.k), np.zeros(self.k))

    def outcomes(self, actions: Any) -> np.ndarray:
        return np.asarray(actions, dtype=np.float64)[:, : self.k]


def _both(env: gym.Env[Any, Any], env_id: str, competence: float, noise: Any = "expert"):
    state = presets.make_teacher(env, env_id, noise, seed=3, model="intention")
    action = presets.make_action_teacher(
        env, env_id, noise, seed=3, model=intended.intention_model(competence)
    )
    return state, action


def _reachable(root: Any, skip: Any) -> list[Any]:
    """Every object reachable from ``root``'s attributes, not entering ``skip``."""
    seen, stack, found = {id(skip)}, [root], []
    while stack:
        obj = stack.pop()
        if id(obj) in seen:
            continue
        seen.add(id(obj))
        found.append(obj)
        if isinstance(obj, dict):
            stack.extend(obj.values())
        elif isinstance(obj, list | tuple | set):
            stack.extend(obj)
        elif hasattr(obj, "__dict__") and not isinstance(obj, type):
            stack.extend(vars(obj).values())
    return found


def test_the_interfaces_take_an_intention_and_no_expert():
    for cls in (IntentionStateTeacher, IntentionActionTeacher):
        names = set(inspect.signature(cls.__init__).parameters)
        assert "intention" in names
        assert not names & {"expert", "gain", "gains", "lookahead", "env"}
    names = [f.name for f in fields(Moment)]
    assert names == ["obs", "action", "now", "target", "outcome", "ahead", "look"]


@pytest.mark.parametrize("env_id", ["CartPole-v1", "TIPS/ReacherFixedTarget-v0"])
def test_no_expert_is_reachable_from_an_interface_but_through_its_intention(env_id):
    env = presets.get(env_id).make_env(None)
    env.reset(seed=0)
    for teacher in _both(env, env_id, 0.5):
        found = _reachable(teacher, skip=teacher.intention)
        assert not [o for o in found if isinstance(o, EXPERTS)]
        assert isinstance(teacher.intention, ExpertIntention)
        public = {n for n in vars(teacher.intention) if not n.startswith("_")}
        assert public == {"space", "horizon"}  # the expert and the look-ahead are its own


@pytest.mark.parametrize("competence", [0.0, 0.5, 1.0])
def test_both_interfaces_receive_the_same_moments_and_only_the_model_asks_the_dynamics(
    competence,
):
    env = gym.make("CartPole-v1")
    obs, info = env.reset(seed=1)
    state, action = _both(env, "CartPole-v1", competence)
    state.intention, action.intention = Recording(state.intention), Recording(action.intention)
    state.reset(obs, info)
    action.reset(obs, info)
    rng = np.random.default_rng(0)
    for _ in range(40):
        proposal = int(rng.integers(2))
        state(obs, proposal, {})
        action(obs, proposal, {})
        obs, _, terminated, truncated, _ = env.step(CartPoleExpert(env)(obs))
        if terminated or truncated:
            break
    assert len(state.intention.moments) == len(action.intention.moments) > 0
    for a, b in zip(state.intention.moments, action.intention.moments, strict=True):
        assert a.action == b.action
        for name in ("now", "target", "outcome"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert set(state.intention.calls) == {"moment"}
    expected = {"moment"} if competence == 0.0 else {"moment", "outcomes"}
    assert set(action.intention.calls) == expected


def test_the_state_interface_answers_only_where_the_agents_outcome_is_off():
    env = gym.make("CartPole-v1")
    obs, info = env.reset(seed=0)
    expert = CartPoleExpert(env)
    state, _ = _both(env, "CartPole-v1", 1.0)
    state.reset(obs, info)
    silent = wrong = 0
    for _ in range(60):
        best = expert(obs)
        assert not state(obs, best, {}).any()
        moment = state.intention.moment(obs, 1 - best)
        h = state(obs, 1 - best, {})
        if abs(moment.error[0]) > intended.state_threshold("CartPole-v1"):
            assert h.tolist() == [int(np.sign(moment.error[0]))]
            wrong += 1
        else:
            assert not h.any()
            silent += 1
        obs, *_ = env.step(best)
    assert wrong > 30


def test_the_cartpole_action_interface_below_competence_one_is_not_the_expert():
    rows = {r["competence"]: r for r in check_task("CartPole-v1", (0.0, 0.5, 1.0), steps=80)}
    assert rows[1.0]["identical"] == 1.0 and rows[1.0]["action_sign"] == 1.0
    for c in (0.0, 0.5):
        assert rows[c]["identical"] < 0.6  # differs from the expert on over 40 % of states
    for row in rows.values():
        assert row["state_at_expert"] == row["action_at_expert"] == 0.0
        assert row["state_sign"] == 1.0
        assert row["state_feedback"] > 0.3


def test_paired_interfaces_meet_the_same_gate_at_the_same_episode_and_step():
    noise = NoiseModel(feedback_probability=0.5, wrong_sign_probability=0.2)
    state = IntentionStateTeacher(AlwaysOff(), threshold=0.1, noise=noise, seed=5, k=2)
    model = MentalModel(1.0, lambda m, a: np.zeros((len(a), 2)), candidates=[[1.0, 1.0]], scale=1)
    action = IntentionActionTeacher(
        AlwaysOff(), model, outcome_threshold=0.1, threshold=0.1, noise=noise, seed=5,
        action_space=gym.spaces.Box(-1, 1, (2,)),
    )  # fmt: skip
    zero = np.zeros(2)
    state.reset(None, {})
    action.reset(None, {})
    for _ in range(7):  # the action run's first episode is longer
        state(None, zero, {})
    for _ in range(31):
        action(None, zero, {})
    state.reset(None, {})
    action.reset(None, {})
    given_s = [state(None, zero, {}) for _ in range(200)]
    given_a = [action(None, zero, {}) for _ in range(200)]
    assert [h.any() for h in given_s] == [h.any() for h in given_a]
    assert 60 < sum(h.any() for h in given_s) < 140
    flips_s = [(h == -1) for h in given_s]  # the target is above: -1 is a wrong sign
    flips_a = [(h == -1) for h in given_a]
    assert all((a == b).all() for a, b in zip(flips_s, flips_a, strict=True))


def test_paired_interfaces_answer_with_the_same_reaction_times():
    noise = NoiseModel(reaction_time=0.3, reaction_spread=0.1, step_seconds=0.1)
    state = IntentionStateTeacher(AlwaysOff(1), threshold=0.1, noise=noise, seed=2, k=1)
    model = MentalModel(1.0, lambda m, a: np.zeros((len(a), 1)), candidates=[[1.0]], scale=1)
    action = IntentionActionTeacher(
        AlwaysOff(1), model, outcome_threshold=0.1, threshold=0.1, noise=noise, seed=2,
        action_space=gym.spaces.Box(-1, 1, (1,)),
    )  # fmt: skip
    state.reset(None, {})
    action.reset(None, {})
    arrived_s = [int(state(None, np.zeros(1), {})[0]) for _ in range(30)]
    arrived_a = [int(action(None, np.zeros(1), {})[0]) for _ in range(30)]
    assert arrived_s[:2] == [0, 0]  # 0.3 s at 0.1 s a step: nothing in the first steps
    assert arrived_s == arrived_a
    assert state.late_feedback() and len(state.late_feedback()) == 0  # taken once


def test_a_resumed_interface_meets_the_noise_it_would_have():
    noise = NoiseModel(feedback_probability=0.5)

    def run(resume_after: int | None) -> list[int]:
        teacher = IntentionStateTeacher(AlwaysOff(1), threshold=0.1, noise=noise, seed=9, k=1)
        out = []
        for episode in range(3):
            if episode == resume_after:
                saved = teacher.state_dict()
                teacher = IntentionStateTeacher(
                    AlwaysOff(1), threshold=0.1, noise=noise, seed=9, k=1
                )
                teacher.load_state_dict(saved)
            teacher.reset(None, {})
            out += [int(teacher(None, np.zeros(1), {})[0]) for _ in range(20)]
        return out

    assert run(None) == run(2)


def test_the_mental_model_blends_the_two_judgements():
    true = lambda actions: np.asarray(actions, dtype=np.float64)[:, :1] * -1.0  # noqa: E731

    def naive(moment, actions):
        return moment.outcome + (np.asarray(actions, np.float64) - moment.action)[:, :1]

    candidates = np.linspace(-1, 1, 201)[:, None]
    moment = Moment(None, np.zeros(1), np.zeros(1), np.array([0.5]), np.zeros(1))
    believed = [
        float(MentalModel(c, naive, candidates=candidates, scale=1.0).believe(moment, true)[0])
        for c in (0.0, 0.25, 0.5, 0.75, 1.0)
    ]
    assert believed[0] == pytest.approx(0.5) and believed[-1] == pytest.approx(-0.5)
    assert believed == sorted(believed, reverse=True)  # from the naive to the true inverse
    assert believed[2] == pytest.approx(0.0)  # equal weights of opposite beliefs


def test_a_zero_competence_model_never_asks_the_dynamics():
    def boom(actions):
        raise AssertionError("the naive model knows no dynamics")

    model = MentalModel(0.0, lambda m, a: np.zeros((len(a), 1)), candidates=[0, 1], scale=1)
    moment = Moment(None, 1, np.zeros(1), np.zeros(1), np.zeros(1))
    assert model.believe(moment, boom) == 1  # a tie: the agent's action stays


@pytest.mark.parametrize(
    ("model", "competence"),
    [("intention", 1.0), ("intention-0", 0.0), ("intention-0.25", 0.25), ("fair", None)],
)
def test_teacher_model_names_carry_the_competence(model, competence):
    assert intended.competence_of(model) == competence
    assert presets.check_teacher_model(model) == model


@pytest.mark.parametrize("model", ["intention-1.5", "intention-x", "intentions"])
def test_other_intention_names_are_refused(model):
    with pytest.raises(ValueError, match=r"competence|unknown teacher model"):
        presets.check_teacher_model(model)


def test_a_competence_outside_zero_one_is_refused():
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        intended.mental_model("CartPole-v1", 1.2)
    with pytest.raises(ValueError, match="no intention teachers"):
        intended.mental_model("Pendulum-v1", 0.5)
    assert intended.intention_model(0.5) == "intention-0.5"


@pytest.mark.parametrize(("kind", "model"), [("state", "intention"), ("action", "intention-1")])
def test_an_agent_that_obeys_the_cartpole_interfaces_at_full_competence_balances(kind, model):
    assert competent("CartPole-v1", kind, model, "expert", episodes=2) == [True, True]


def test_an_agent_that_obeys_the_naive_cartpole_model_drops_the_pole():
    assert competent("CartPole-v1", "action", "intention-0", "expert", episodes=2) == [False] * 2


@pytest.mark.slow
@pytest.mark.parametrize("method", ["tips", "dcoach"])
def test_the_full_competence_interfaces_teach_cartpole(method, tmp_path):
    run = runs.teach(
        "CartPole-v1", teacher="expert", episodes=6, seed=0, eval_episodes=2, method=method,
        teacher_model="intention-1", out=tmp_path / method, quiet=True, figure=False,
    )  # fmt: skip
    with open(run / "metrics.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    evals = [float(r["eval_return_mean"]) for r in rows]
    assert len(evals) == 6
    assert min(evals[-3:]) >= 475, evals  # the policy alone balances for its last 3 episodes
    assert json.loads((run / "config.json").read_text())["teacher_model"] == "intention-1"


def test_the_teachers_page_quotes_the_cartpole_check_as_it_runs_now():
    page = (Path(__file__).resolve().parents[2] / "docs" / "teachers.md").read_text()
    quoted = [line for line in page.splitlines() if line.startswith("CartPole-v1 ")]
    fresh = format_rows(check_task("CartPole-v1", COMPETENCES, steps=200, seed=0), header=False)
    assert quoted == fresh, "rerun `tips-gym teachers --check` and quote it in docs/teachers.md"


@pytest.mark.parametrize(
    ("method", "overrides"),
    [("tips", {"n_exploration_steps": 100}), ("dcoach", {"n_normalisation_steps": 100})],
)
def test_a_resumed_intention_run_continues_as_an_uninterrupted_one(method, overrides, tmp_path):
    common = {"teacher": "non_expert", "seed": 4, "method": method, "quiet": True,
              "teacher_model": "intention-1", "figure": False, "overrides": overrides}  # fmt: skip
    straight = runs.teach("CartPole-v1", episodes=2, out=tmp_path / "a", **common)
    split = runs.teach("CartPole-v1", episodes=1, out=tmp_path / "b", **common)
    runs.resume(split, episodes=2, quiet=True)
    assert (split / "feedback.jsonl").read_text() == (straight / "feedback.jsonl").read_text()


@pytest.mark.parametrize(("seed", "error"), [(-1, ValueError), (1.5, TypeError), (True, TypeError)])
def test_a_seed_that_cannot_key_the_noise_is_refused(seed, error):
    with pytest.raises(error, match="seed must be None or an int >= 0"):
        IntentionStateTeacher(AlwaysOff(1), threshold=0.1, noise="expert", seed=seed, k=1)


class Ahead:
    """A moment one below the target on the first coordinate, with a point further ahead."""

    def moment(self, obs: Any, action: Any) -> Moment:
        outcome = np.array([float(action), 0.0])  # the proposal moves the first coordinate
        target, ahead = np.array([1.0, 0.0]), np.array([3.0, -2.0])
        return Moment(obs, action, np.zeros(2), target, outcome, ahead)

    def outcomes(self, actions: Any) -> np.ndarray:
        raise AssertionError("the state interface needs no dynamics")


def test_with_a_horizon_the_state_interface_points_ahead_only_where_the_outcome_is_off():
    teacher = IntentionStateTeacher(Ahead(), threshold=0.1, noise="expert", seed=0, k=2)
    teacher.reset(None, {})
    # off on the first coordinate only: it points to ahead (3 - 0), the second stays silent
    assert teacher(None, 0, {}).tolist() == [1, 0]
    assert teacher.difference(Ahead().moment(None, 0)).tolist() == [3.0, 0.0]
    assert not teacher(None, 1, {}).any()  # the outcome is the target: silent, ahead or not


def test_an_intention_s_horizon_is_checked_and_needs_a_rollout():
    env = gym.make("CartPole-v1")
    env.reset(seed=0)
    space = presets.get("CartPole-v1").space()
    expert = CartPoleExpert(env)
    for bad in (0, True, 1.5):
        with pytest.raises(ValueError, match="horizon must be an int >= 1"):
            ExpertIntention(expert, SimulatorLookahead(env), space, horizon=bad)
    with pytest.raises(TypeError, match="needs a look-ahead with rollout"):
        ExpertIntention(expert, lambda action: None, space, horizon=5)


@pytest.mark.parametrize("env_id", ["TIPS/ReacherFixedTarget-v0", "LunarLanderContinuous-v3"])
def test_the_intention_looks_ahead_where_the_expert_would_be_and_leaves_the_env(env_id):
    # the env's own expert steps after the moment reach its ``ahead``: the look-ahead
    # neither stepped nor disturbed the env
    env = presets.get(env_id).make_env(None)
    obs, _ = env.reset(seed=1)
    intention = intended.intention_of(env, env_id)
    assert intention.horizon == intended.LOOK_AHEAD
    moment = intention.moment(obs, env.action_space.sample())
    assert moment.ahead is None  # not rolled until an interface asks
    ahead = moment.looked_ahead()
    assert moment.ahead is ahead and moment.look is None
    expert = presets.make_expert(env, env_id)
    for _ in range(intended.LOOK_AHEAD):  # the expert's own steps, on the env itself
        obs, *_ = env.step(expert(obs))
    truth = presets.get(env_id).space()(np.asarray(obs)[None])[0]
    assert ahead == pytest.approx(np.asarray(truth, np.float64), abs=1e-4)
    assert intended.intention_of(gym.make("CartPole-v1"), "CartPole-v1").horizon == 1


class _CountedRollout:
    """A look-ahead that counts its rollouts."""

    def __init__(self, lookahead: Any) -> None:
        self.lookahead, self.rollouts = lookahead, 0

    def __call__(self, action: Any) -> Any:
        return self.lookahead(action)

    def rollout(self, policy: Any, obs: Any, steps: int) -> Any:
        self.rollouts += 1
        return self.lookahead.rollout(policy, obs, steps)


def test_only_the_state_interface_rolls_ahead_and_only_where_the_outcome_is_off():
    env_id = "TIPS/ReacherFixedTarget-v0"
    preset, env = presets.get(env_id), gym.make(env_id)
    obs, info = env.reset(seed=0)
    expert = presets.make_expert(env, env_id)
    counted = _CountedRollout(SimulatorLookahead(env))
    intention = ExpertIntention(expert, counted, preset.space(), horizon=5)
    threshold = intended.state_threshold(env_id)
    state = IntentionStateTeacher(intention, threshold=threshold, noise="expert", seed=0, k=2)
    state.reset(obs, info)
    answered = [state(obs, env.action_space.sample(), {}).any() for _ in range(5)]
    assert counted.rollouts == sum(answered) > 0  # a rollout for each answer, no more
    assert not state(obs, expert(obs), {}).any() and counted.rollouts == sum(answered)
    model = intended.mental_model(env_id, 1.0)
    action = IntentionActionTeacher(
        intention, model, outcome_threshold=threshold, threshold=0.0, noise="expert", seed=0,
        action_space=env.action_space,
    )  # fmt: skip
    action.reset(obs, info)
    before = counted.rollouts
    assert any(action(obs, env.action_space.sample(), {}).any() for _ in range(5))
    assert counted.rollouts == before  # the action interface never reads ``ahead``


def test_reacher_s_state_interface_is_competent_with_its_horizon_and_not_without():
    def obeyed(horizon: int) -> list[bool]:
        env_id = "TIPS/ReacherFixedTarget-v0"
        preset, env = presets.get(env_id), gym.make(env_id)
        intention = ExpertIntention(
            presets.make_expert(env, env_id), SimulatorLookahead(env), preset.space(), horizon
        )
        teacher = IntentionStateTeacher(
            intention, threshold=intended.state_threshold(env_id), noise="expert", seed=0, k=2
        )
        runs_ = obey(
            env, teacher, kind="state", error_constant=preset.step_error,
            space=preset.space(), candidate_bounds=preset.wrapper["candidate_bounds"],
            silent="hold", episodes=3, seed=0,
        )  # fmt: skip
        return [GOALS[env_id](run) for run in runs_]

    assert obeyed(intended.LOOK_AHEAD) == [True] * 3
    assert obeyed(1) == [False] * 3  # one step of the fingertip: bang-bang, never settles
    assert competent("TIPS/ReacherFixedTarget-v0", "state", "intention", "expert", episodes=2) == [
        True,
        True,
    ]


@pytest.mark.parametrize(("competence", "agrees"), [(1.0, True), (0.0, False)])
def test_the_intention_demonstrator_commands_what_its_model_believes(competence, agrees):
    # tele-operation in action space through the intention: at competence 1 on CartPole
    # it commands the expert's push on every state (the exact inverse, as --check says),
    # below it the naive model's, which differs; no expert is reachable but the intention's
    env = gym.make("CartPole-v1")
    obs, info = env.reset(seed=3)
    demonstrator = presets.make_demonstrator(
        env, "CartPole-v1", "expert", seed=0, model=intended.intention_model(competence)
    )
    believed, expert = demonstrator.expert, CartPoleExpert(env)
    assert isinstance(believed, intended.BelievedAction)
    found = _reachable(demonstrator, skip=believed.intention)
    assert not [o for o in found if isinstance(o, EXPERTS)]
    same = []
    for _ in range(60):
        same.append(int(believed(obs)) == int(expert(obs)))
        obs, _, terminated, truncated, _ = env.step(expert(obs))
        if terminated or truncated:
            break
    assert all(same) if agrees else not all(same)


def test_tele_operation_in_action_space_takes_the_intention_and_refuses_the_fair_model():
    env = presets.make_teleop(
        "CartPole-v1", "action", "expert", seed=0, teacher_model="intention-0.5"
    )
    assert isinstance(env.feedback.expert, intended.BelievedAction)
    assert env.feedback.expert.model.competence == 0.5
    env.close()
    with pytest.raises(ValueError, match="teacher_model 'fair' is for"):
        presets.make_teleop("CartPole-v1", "action", seed=0, teacher_model="fair")
