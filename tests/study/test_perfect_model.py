"""TIPS with a perfect model: the true dynamics choose among the wrapper's own candidates."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tips_gym import runs
from tips_gym.core.credit import ReactionTime
from tips_gym.feedback import NoFeedback
from tips_gym.feedback.labels import LabelProbe, TrueDynamicsSelector
from tips_gym.feedback.lookahead import SimulatorLookahead
from tips_gym.runs.labels import probed_wrapper

REACHER, CARTPOLE = "TIPS/ReacherFixedTarget-v0", "CartPole-v1"
#: A few seconds of model learning: the FDM is poor, so its choice and the physics' differ.
SHORT = {"n_exploration_steps": 200, "fdm_initial_updates": 20, "progress": False}


def test_the_wrapper_executes_the_candidate_the_physics_brings_nearest() -> None:
    wrapper = probed_wrapper(REACHER, "expert", seed=0, perfect_model=True, **SHORT)
    try:
        probe = wrapper.feedback
        assert isinstance(probe, LabelProbe) and probe.check is not None
        assert isinstance(wrapper.realiser.selector, TrueDynamicsSelector)
        obs, _ = wrapper.reset(seed=2)
        action, _ = wrapper.predict(obs)
        for h in (np.array([1.0, -1.0]), np.array([-1.0, 0.0])):
            record = probe.check.measure(obs, action, h)  # the same candidates, scored twice
            selection, desired = wrapper.realiser.realise(h)
            (true,) = probe.check.true_errors([selection.action], desired)
            assert selection.error == pytest.approx(record.best_error)
            assert true == pytest.approx(record.best_error)
            assert record.realised_error >= record.best_error  # the FDM's own choice
    finally:
        wrapper.close()


def test_a_perfect_model_run_records_it_and_keeps_it_when_resumed(tmp_path) -> None:
    class Selectors:
        seen: list[str] = []

        def on_episode(self, wrapper, row) -> None:
            self.seen.append(type(wrapper.realiser.selector).__name__)

    overrides = {"n_exploration_steps": 300, "fdm_initial_updates": 300}
    run = runs.teach(
        CARTPOLE, teacher="expert", episodes=1, seed=0, out=tmp_path / "run", quiet=True,
        overrides=overrides, label_share=1.0, perfect_model=True, callbacks=[Selectors()],
        figure=False,
    )  # fmt: skip
    assert json.loads((run / "config.json").read_text())["perfect_model"] is True
    with pytest.raises(ValueError, match=r"perfect model .* resume it without feedback"):
        runs.resume(run, episodes=2, quiet=True, feedback=NoFeedback(1))
    runs.resume(run, episodes=2, quiet=True, callbacks=[Selectors()])
    assert Selectors.seen == ["TrueDynamicsSelector", "TrueDynamicsSelector"]


def test_a_perfect_model_needs_the_label_checks_and_a_teacher_that_answers_at_once() -> None:
    with pytest.raises(ValueError, match=r"perfect_model .* give label_share"):
        runs.teach(CARTPOLE, episodes=1, perfect_model=True, quiet=True)
    with pytest.raises(TypeError, match="perfect_model must be True or False"):
        LabelProbe(lambda *a: 0, lambda a: None, perfect_model="yes")  # type: ignore[arg-type]

    class Late:
        reaction_time = ReactionTime(mean=0.3, spread=0.05)

        def reset(self, obs, info) -> None: ...

        def __call__(self, obs, action, info):
            return np.zeros(1)

    wrapper = probed_wrapper(CARTPOLE, "expert", seed=0, **{**SHORT, "n_exploration_steps": 10})
    try:
        late = LabelProbe(Late(), SimulatorLookahead(wrapper.env), perfect_model=True)
        with pytest.raises(ValueError, match=r"reaction time .* past states"):
            late.attach(wrapper.realiser)
    finally:
        wrapper.close()
