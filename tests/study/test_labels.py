"""``tips-gym bench --labels``: label quality, measured on the states teaching visits."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tips_gym import presets
from tips_gym.cli import main
from tips_gym.feedback.labels import LabelProbe, summarise
from tips_gym.runs.labels import label_columns, probed_wrapper
from tips_gym.study import labels

#: A short CartPole model-learning phase: a few seconds on one core.
SHORT = {"n_exploration_steps": 300, "fdm_initial_updates": 300, "progress": False}
#: The same FDM left as it was initialised: it never learns.
UNTRAINED = {**SHORT, "fdm_initial_updates": 0, "fdm_updates_per_episode": 0}


def test_the_quick_bench_writes_one_row_per_task_with_the_schema(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "labels.json"
    argv = ["bench", "--labels", "--quick", "--envs", "CartPole-v1", "--out", str(out)]
    argv += ["--settings", '{"fdm_initial_updates": 250}']
    assert main(argv) == 0
    result = json.loads(out.read_text())
    assert result["quick"] is True and result["teacher"] == labels.TEACHER
    (row,) = result["rows"]
    assert set(labels.ROW_KEYS) <= set(row)
    assert row["env_id"] == "CartPole-v1"
    assert 0 < row["steps"] <= labels.QUICK["states"]
    assert 0.0 <= row["agreement_at"]["0"] <= row["agreement"] <= row["agreement_at"]["0.5"] <= 1
    assert row["agreement"] == row["agreement_at"]["0.1"]  # the default tolerance
    assert 0.0 <= row["best_error"] <= row["realised_error"]
    for key in ("label_distance_tips", "label_distance_true", "label_distance_agent"):
        assert 0.0 <= row[key] <= 1.0  # Discrete: the share of labels unlike the expert's
    assert row["n_exploration_steps"] == labels.QUICK_SETTINGS["n_exploration_steps"]
    assert row["fdm_initial_updates"] == 250 == row["overrides"]["fdm_initial_updates"]
    printed = capsys.readouterr().out
    assert "CartPole-v1" in printed and f"written to {out}" in printed


def _cartpole(overrides: dict[str, object]) -> dict[str, object]:
    run = labels.LabelRun(episodes=2, states=60, share=1.0)
    return labels.label_row("CartPole-v1", run, overrides=overrides)


@pytest.mark.filterwarnings("ignore:the feedback on .* cannot be realised")
def test_a_trained_model_agrees_with_the_physics_more_than_an_untrained_one() -> None:
    trained, untrained = _cartpole(SHORT), _cartpole(UNTRAINED)
    assert trained["steps"] >= 20 and untrained["steps"] >= 20
    assert trained["agreement"] >= 0.9
    assert untrained["agreement"] <= trained["agreement"] - 0.15
    assert untrained["realised_error"] > trained["realised_error"]


def _executed(wrapper, steps: int) -> list[int]:
    """The actions a CartPole teaching run executes in its first ``steps`` steps."""
    obs, _ = wrapper.reset(seed=3)
    executed = []
    for _ in range(steps):
        action, _ = wrapper.predict(obs)
        obs, _, terminated, truncated, info = wrapper.step(action)
        executed.append(int(info["tips"]["action"]))
        if terminated or truncated:
            obs, _ = wrapper.reset()
    wrapper.close()
    return executed


def test_the_probe_changes_nothing_the_run_computes() -> None:
    plain = presets.make_wrapper("CartPole-v1", "expert", seed=1, **SHORT)
    probed = probed_wrapper("CartPole-v1", "expert", seed=1, **SHORT)
    probe = probed.feedback
    assert isinstance(probe, LabelProbe)
    assert _executed(plain, 150) == _executed(probed, 150)
    assert len(probe.records) > 0  # it did measure on the way


def test_the_probe_reports_each_episode_for_the_metrics() -> None:
    wrapper = probed_wrapper("CartPole-v1", "expert", seed=0, share=0.5, **SHORT)
    _executed(wrapper, 60)
    probe = wrapper.feedback
    assert isinstance(probe, LabelProbe)
    first = label_columns(wrapper, 0)
    assert first["label_steps"] == len(probe.episode_records(0)) > 0
    assert first["label_agreement"] == summarise(probe.episode_records(0))["agreement"]
    assert label_columns(wrapper, 99) == {
        "label_steps": 0, "label_agreement": None, "label_excess_error_e": None,
    }  # fmt: skip


def test_a_shared_limit_checks_only_some_feedback_steps() -> None:
    wrapper = probed_wrapper("CartPole-v1", "expert", seed=0, share=0.3, limit=7, **SHORT)
    _executed(wrapper, 120)
    probe = wrapper.feedback
    assert isinstance(probe, LabelProbe)
    assert len(probe.records) == 7


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"share": 0.0}, "share must be a number in \\(0, 1\\]"),
        ({"limit": -1}, "limit must be an int >= 0"),
        ({"tolerance": -0.1}, "tolerance must be a number >= 0"),
        ({"max_candidates": 0}, "max_candidates must be an int >= 1"),
    ],
)
def test_bad_probe_settings_are_refused(kwargs: dict[str, float], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        probed_wrapper("CartPole-v1", "expert", **{**SHORT, "n_exploration_steps": 10}, **kwargs)


def test_the_bench_refuses_an_unknown_task_and_a_negative_tolerance() -> None:
    with pytest.raises(ValueError, match="no TIPS preset for 'Nope-v0'"):
        labels.run_labels(["Nope-v0"], out=None)
    with pytest.raises(ValueError, match="tolerance must be a number >= 0"):
        labels.run_labels(["CartPole-v1"], tolerance=-1.0, out=None)


def test_an_empty_summary_has_every_key_and_no_numbers() -> None:
    empty = summarise([])
    assert empty["steps"] == 0 and empty["agreement"] is None
    assert set(labels.ROW_KEYS) - {"env_id"} <= set(empty)
    assert "-" in labels.format_table({"rows": [{"env_id": "X", **empty}]})
