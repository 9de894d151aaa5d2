"""One contract, every teaching method: the checks run over each entry of the registry.

In the spirit of Stable-Baselines3's ``tests/test_save_load.py`` over its algorithms: a
method added to :data:`tips_gym.methods.registry.METHODS` gets these checks for free.
"""

from __future__ import annotations

import copy
import csv
import dataclasses
import json
import pickle
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from tips_gym import presets, runs
from tips_gym.feedback import Control, TipsInfo
from tips_gym.methods.registry import METHODS, Method

ENV_ID = "CartPole-v1"
FIXTURES = Path(__file__).resolve().parent.parent / "fixtures" / "runs-0.1.0"
#: Settings added after 0.1.0, at their defaults (off: the runs of 0.1.0 are unchanged).
AFTER_RELEASE: dict[str, Any] = {
    "zero_targets": [],
    "fixed_actions": [],
    "policy_updates": 1,
    "policy_init_scale": 1.0,
    "full_batches": False,
    "fdm_updates_per_step": 0,
    "exploration_period": 1,
    "exploration_between": "hold",
    "selection_norm": "l2",
    "normalise": True,
    "max_exploration_steps": 0,  # the presets keep the fixed phase the release had
    "keep_exploring": False,
    "credit_assignment": True,  # a source without a reaction time: nothing credited
}

#: Small settings per method; the same as the previous release's fixture runs used.
SMALL: dict[str, dict[str, Any]] = {
    "tips": {"n_exploration_steps": 100, "fdm_initial_updates": 50, "fdm_updates_per_episode": 20},
    "dcoach": {"n_normalisation_steps": 100},
    "teleop-action": {},
    "teleop-state": {
        "n_exploration_steps": 100,
        "fdm_initial_updates": 50,
        "fdm_updates_per_episode": 20,
    },
}

#: The keys of the per-episode summary every wrapper keeps in ``last_episode``.
SUMMARY = {
    "episode",
    "return",
    "steps",
    "feedback_steps",
    "feedback_rate",
    "policy_loss",
    "fdm_loss",
    "demonstrations",
    "skipped_nonfinite",
    "model_error",
}

every_method = pytest.mark.parametrize("name", list(METHODS))


def test_every_registered_method_has_its_small_settings() -> None:
    assert set(SMALL) == set(METHODS)


class Scripted:
    """A source for any method, answering by the step of the episode.

    Feedback methods get ``+1`` every fourth step and ``-1`` two steps later; a
    demonstrator commands action ``t % 2`` every third step and holds otherwise. At step
    ``request_at`` (counted over the source's life) ``control()`` makes ``request``.
    """

    def __init__(
        self, method: Method, *, request: Control = Control.NONE, request_at: int = -1
    ) -> None:
        self.demonstrator = method.replays_actions
        self.request, self.request_at = request, request_at
        self.t = self.calls = self.closed = 0

    def reset(self, obs: Any, info: Any) -> None:
        self.t = 0

    def __call__(self, obs: Any, action: Any = None, info: Any = None) -> Any:
        t, self.t, self.calls = self.t, self.t + 1, self.calls + 1
        if self.demonstrator:
            return t % 2 if t % 3 == 0 else None
        return np.array([1 if t % 4 == 0 else -1 if t % 4 == 2 else 0], dtype=np.int8)

    def control(self) -> Control:
        return self.request if self.calls == self.request_at else Control.NONE

    def close(self) -> None:
        self.closed += 1


def make(name: str, source: Any = None, **settings: Any) -> Any:
    """The method's CartPole wrapper with its small settings (and ``source`` if given)."""
    common: dict[str, Any] = {**SMALL[name], **settings}
    if source is not None:
        common["feedback"] = source
    return presets.make_method(name, ENV_ID, seed=0, progress=False, **common)


def play(wrapper: Any, steps: int, *, seed: int) -> list[Any]:
    """``steps`` steps from ``reset(seed=seed)`` with the wrapper's own predictions."""
    out = []
    obs, _ = wrapper.reset(seed=seed)
    for _ in range(steps):
        proposed = wrapper.predict(obs)[0]
        obs, reward, terminated, truncated, info = wrapper.step(proposed)
        out.append((proposed, obs, reward, terminated, truncated, info["tips"]))
        if terminated or truncated:
            obs, _ = wrapper.reset()
    return out


def assert_same(a: Any, b: Any, where: str = "") -> None:
    """Nested dicts, sequences, tensors and arrays equal bit for bit (NaN equal to NaN)."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and list(a) == list(b), where
        for key in a:
            assert_same(a[key], b[key], f"{where}.{key}")
    elif isinstance(a, list | tuple):
        assert isinstance(b, list | tuple) and len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            assert_same(x, y, f"{where}[{i}]")
    elif isinstance(a, torch.Tensor):
        assert isinstance(b, torch.Tensor) and torch.equal(a, b), where
    elif isinstance(a, np.ndarray | np.generic):
        np.testing.assert_array_equal(a, b, err_msg=where)
    elif isinstance(a, float) and np.isnan(a):
        assert isinstance(b, float) and np.isnan(b), where
    else:
        assert a == b, where


def metrics(run: Path) -> list[dict[str, str]]:
    with (run / runs.METRICS_FILE).open(newline="") as handle:
        return [{k: v for k, v in row.items() if k != "seconds"} for row in csv.DictReader(handle)]


# ----------------------------------------------------------------------------- stepping


@every_method
def test_an_episode_steps_reports_and_counts(name: str) -> None:
    wrapper = make(name)
    obs, _ = wrapper.reset(seed=0)
    steps, done = 0, False
    while not done:
        obs, reward, terminated, truncated, info = wrapper.step(wrapper.predict(obs)[0])
        assert wrapper.observation_space.contains(obs)
        assert isinstance(float(reward), float)
        steps += 1
        done = terminated or truncated
    assert wrapper.episodes == 1 and wrapper.total_steps == steps
    summary = wrapper.last_episode
    assert set(summary) == SUMMARY
    assert summary["episode"] == 0 and summary["steps"] == steps
    assert summary["feedback_rate"] == summary["feedback_steps"] / steps
    assert wrapper.model_ready
    with pytest.raises(RuntimeError, match="reset"):
        wrapper.step(wrapper.predict(obs)[0])  # the episode is over


@every_method
def test_step_before_reset_is_refused(name: str) -> None:
    wrapper = make(name)
    with pytest.raises(RuntimeError, match="reset"):
        wrapper.step(0)


@every_method
def test_a_reset_closes_the_open_episode_but_only_one_with_steps(name: str) -> None:
    wrapper = make(name, Scripted(METHODS[name]))
    wrapper.reset(seed=0)
    wrapper.reset(seed=1)
    assert wrapper.episodes == 0  # no step: nothing to count
    obs, _ = wrapper.reset(seed=2)
    for _ in range(3):
        obs, *_ = wrapper.step(wrapper.predict(obs)[0])
    wrapper.reset(seed=3)
    assert wrapper.episodes == 1 and wrapper.last_episode["steps"] == 3


@every_method
@pytest.mark.parametrize("request_", [Control.END_EPISODE, Control.QUIT])
def test_control_requests_truncate_the_episode(name: str, request_: Control) -> None:
    source = Scripted(METHODS[name], request=request_, request_at=3)
    wrapper = make(name, source)
    obs, _ = wrapper.reset(seed=0)
    for _ in range(2):
        obs, _, terminated, truncated, info = wrapper.step(wrapper.predict(obs)[0])
        assert not (terminated or truncated) and info["tips"]["control"] == Control.NONE.value
    obs, _, terminated, truncated, info = wrapper.step(wrapper.predict(obs)[0])
    assert truncated and not terminated
    assert info["tips"]["control"] == request_.value
    assert wrapper.episodes == 1 and wrapper.last_episode["steps"] == 3
    assert wrapper.quit_requested == (request_ is Control.QUIT)


@every_method
def test_info_tips_has_exactly_the_typed_keys(name: str) -> None:
    wrapper = make(name, Scripted(METHODS[name]))
    assert TipsInfo.__required_keys__ == {
        "feedback", "substituted", "action", "desired", "control", "disagreement",
    }  # fmt: skip
    k = len(wrapper.feedback_names)
    substituted = 0
    for *_, tips in play(wrapper, 12, seed=0):
        assert set(tips) == TipsInfo.__required_keys__ | TipsInfo.__optional_keys__
        assert tips["feedback"].dtype == np.int8 and tips["feedback"].shape == (k,)
        assert isinstance(tips["substituted"], bool)
        substituted += tips["substituted"]
        assert wrapper.action_space.contains(tips["action"])
        assert tips["desired"] is None or tips["desired"].shape == (k,)
        assert tips["control"] in {c.value for c in Control}
        assert isinstance(tips["disagreement"], float)
    assert substituted  # the script's feedback was acted on


@every_method
def test_info_has_gym_hils_intervention_keys_beside_tips(name: str) -> None:
    wrapper = make(name, Scripted(METHODS[name]))
    obs, _ = wrapper.reset(seed=0)
    interventions = []
    for _ in range(12):
        obs, _, terminated, truncated, info = wrapper.step(wrapper.predict(obs)[0])
        assert info["is_intervention"] is info["tips"]["substituted"]
        assert_same(info["teleop_action"], info["tips"]["action"], "teleop_action")
        interventions.append(info["is_intervention"])
        if terminated or truncated:
            obs, _ = wrapper.reset()
    assert any(interventions) and not all(interventions)


@every_method
def test_the_feedback_names_and_the_source(name: str) -> None:
    source = Scripted(METHODS[name])
    wrapper = make(name, source)
    assert wrapper.feedback is source
    names = wrapper.feedback_names
    assert isinstance(names, tuple) and all(isinstance(n, str) for n in names) and names
    wrapper.close()
    assert source.closed == 1


# ----------------------------------------------------------------------------- settings


@every_method
def test_the_config_is_json_and_its_class_declares_every_key(name: str) -> None:
    method = METHODS[name]
    wrapper = make(name)
    assert json.loads(json.dumps(wrapper.config)) == wrapper.config
    fields = [f.name for f in dataclasses.fields(method.config)]
    assert fields == list(wrapper.config)
    assert method.settings() <= set(wrapper.config)
    assert set(SMALL[name]) <= method.settings()


# ----------------------------------------------------------------------------- state


@every_method
def test_a_fresh_wrapper_given_the_state_continues_identically(name: str) -> None:
    method = METHODS[name]
    old = make(name, Scripted(method, request=Control.END_EPISODE, request_at=30))
    obs, _ = old.reset(seed=0)
    while not old.episodes:  # one whole episode: a state is taken between episodes
        obs, *_ = old.step(old.predict(obs)[0])
    new = make(name, Scripted(method))
    new.load_state_dict(old.state_dict())
    assert new.model_ready and new.episodes == 1
    old.feedback.request = Control.NONE  # no more control requests
    after_old, after_new = play(old, 40, seed=11), play(new, 40, seed=11)
    for (p, *step, tips), (q, *other, other_tips) in zip(after_old, after_new, strict=True):
        assert_same(p, q, "prediction")
        assert_same(step, other, "step")
        assert_same(dict(tips), dict(other_tips), "info['tips']")
    assert_same(old.state_dict(), new.state_dict(), "state_dict")


@every_method
@pytest.mark.parametrize("duplicate", ["pickle", "deepcopy"])
def test_a_copy_after_several_episodes_steps_like_the_original(name: str, duplicate: str) -> None:
    wrapper = make(name, Scripted(METHODS[name]))
    play(wrapper, 120, seed=0)
    assert wrapper.episodes >= 2  # each end of an episode leaves jobs behind
    if duplicate == "pickle":
        twin = pickle.loads(pickle.dumps(wrapper))
    else:
        twin = copy.deepcopy(wrapper)
    assert twin is not wrapper and twin.episodes == wrapper.episodes
    after, twin_after = play(wrapper, 60, seed=11), play(twin, 60, seed=11)
    for (p, *step, tips), (q, *other, other_tips) in zip(after, twin_after, strict=True):
        assert_same(p, q, "prediction")
        assert_same(step, other, "step")
        assert_same(dict(tips), dict(other_tips), "info['tips']")
    assert_same(wrapper.state_dict(), twin.state_dict(), "state_dict")


@every_method
def test_a_state_of_another_method_is_refused(name: str) -> None:
    wrapper = make(name)
    for other in METHODS:
        if other != name and (name, other) != ("tips", "teleop-state"):  # TIPS may take its FDM
            with pytest.raises(ValueError):
                wrapper.load_state_dict(make(other).state_dict())


# ----------------------------------------------------------------------------- runs


@every_method
def test_a_resumed_run_is_the_uninterrupted_run_of_the_previous_release(
    name: str, tmp_path: Path
) -> None:
    """Teach 2 episodes, resume to 3: the previous release's uninterrupted 3-episode run.

    Then both that run and a copy of the release's own run folder resume to a 4th
    episode, identically: old checkpoints continue as new ones do.
    """
    fixture = FIXTURES / f"cartpole-{name}"
    config = json.loads((fixture / "config.json").read_text())
    assert config["method"] == name and config["seed"] == 0
    assert (config["overrides"] or {}) == SMALL[name]
    run = runs.teach(
        ENV_ID, method=name, episodes=2, seed=0, out=tmp_path / "run", quiet=True,
        overrides=config["overrides"],
    )  # fmt: skip
    wrapper = runs.read_config(run)["wrapper"]
    assert {key: wrapper[key] for key in config["wrapper"]} == config["wrapper"]
    added = {key: value for key, value in wrapper.items() if key not in config["wrapper"]}
    assert added == {key: AFTER_RELEASE[key] for key in added}  # new settings at their defaults
    runs.resume(run, episodes=3, quiet=True)
    assert metrics(run) == metrics(fixture)
    assert (run / runs.LOG).read_text() == (fixture / runs.LOG).read_text()
    old = shutil.copytree(fixture, tmp_path / "old")
    runs.resume(old, episodes=4, quiet=True)
    runs.resume(run, episodes=4, quiet=True)
    assert len(metrics(old)) == 4 and metrics(old)[:3] == metrics(fixture)
    assert metrics(old) == metrics(run)
    assert (old / runs.LOG).read_text() == (run / runs.LOG).read_text()


@every_method
def test_step_given_the_pair_predict_returns_says_to_take_its_action(name: str) -> None:
    wrapper = make(name)
    obs, _ = wrapper.reset(seed=0)
    with pytest.raises(TypeError, match=r"predict\(obs\)\[0\]"):
        wrapper.step(wrapper.predict(obs))
    obs, *_ = wrapper.step(wrapper.predict(obs)[0])  # the refusal changed nothing
    wrapper.close()
