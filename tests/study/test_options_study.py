"""tips-gym options: the arms, their pairing, the comparison, the page and bad input."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from tips_gym import presets
from tips_gym.cli.main import main
from tips_gym.core.config import TIPSConfig
from tips_gym.study.options import (
    LABEL_SHARE,
    OPTIONS,
    PAPER_RULE,
    Arm,
    arm_settings,
    arms,
    check,
    compare,
    job_folder,
    label_agreement,
    run_arm,
)
from tips_gym.study.options import _todo as todo
from tips_gym.study.options_page import page_from_data, read_commands, render_page, write_outputs
from tips_gym.tasks.fair import fair_state_teacher

REACHER, CARTPOLE = "TIPS/ReacherFixedTarget-v0", "CartPole-v1"


def _default(name: str) -> object:
    value = {f.name: f.default for f in dataclasses.fields(TIPSConfig)}[name]
    return list(value) if isinstance(value, tuple) else value


def test_every_option_changes_something_and_the_baseline_is_shared() -> None:
    plan = arms(list(OPTIONS))
    assert plan["baseline"] == [Arm(t, t) for t in (REACHER, "LunarLanderContinuous-v3", CARTPOLE)]
    for name, group in plan.items():
        if name != "baseline":
            assert all(arm.name != "baseline" and arm != Arm(arm.task, arm.task) for arm in group)
    for name, group in plan.items():  # an override that the baseline already has is no arm
        for arm in group:
            if arm.overrides:
                wrapper = {**presets.get(arm.task).wrapper, **PAPER_RULE.get(arm.task, {})}
                table = {k: list(v) if isinstance(v, tuple) else v
                         for k, v in wrapper.items()}  # fmt: skip
                preset = {k: table.get(k, _default(k)) for k in arm.overrides}
                assert preset != arm.overrides, (name, arm.task)
    assert plan["velocity"] == [Arm(REACHER, "TIPS/ReacherFixedTargetVelocity-v0")]
    assert plan["hold"][0].hold is not None and OPTIONS["hold"].teachers == ("fair",)


def test_runs_start_in_pairs_and_a_shared_baseline_runs_once(tmp_path) -> None:
    runs = todo(arms(["zero-init", "full-batches"], [REACHER]), ["fair"], 2, tmp_path)
    names = [(arm.name, seed) for arm, seed, _, _ in runs]
    assert names == [
        ("baseline", 0), ("policy_init_scale=0.01", 0), ("baseline", 1),
        ("policy_init_scale=0.01", 1), ("full_batches=True", 0), ("full_batches=True", 1),
    ]  # fmt: skip
    assert len({folder for *_, folder in runs}) == len(runs)


def test_hold_is_measured_with_the_fair_teacher_only(tmp_path) -> None:
    runs = todo(arms(["hold"]), ["oracle"], 3, tmp_path)
    assert runs == []


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"options": ["faster"]}, r"unknown options \['faster'\]; choose from"),
        ({"options": []}, "unknown options"),
        ({"seeds": 0}, "seeds must be an int >= 1, got 0"),
        ({"workers": True}, "workers must be an int >= 1"),
        ({"teacher_models": ["human"]}, r"unknown teacher models \['human'\]"),
        ({"tasks": ["Pendulum-v1"]}, "none of the tasks"),
    ],
)
def test_bad_arguments_are_refused_naming_them(kwargs, message) -> None:
    args = {"options": ["velocity"], "teacher_models": ["fair"], "seeds": 2, "workers": 1}
    with pytest.raises(ValueError, match=message):
        check(**{**args, **kwargs})


def _result(arm: Arm, seed: int, auc: float, final: float, model: str = "fair") -> dict:
    return {
        "arm": {"task": arm.task, "env_id": arm.env_id, "overrides": arm.overrides,
                "hold": arm.hold},
        "seed": seed, "teacher_model": model, "status": "ok", "auc_20": auc,
        "final_normalised_return": final,
    }  # fmt: skip


def test_the_comparison_is_the_paired_difference_over_seeds() -> None:
    base, velocity = Arm(REACHER, REACHER), arms(["velocity"])["velocity"][0]
    results = [_result(base, s, 0.5 + 0.1 * s, 0.6) for s in range(4)]
    results += [_result(velocity, s, 0.6 + 0.11 * s, 0.6 - 0.1 * (s % 2)) for s in range(4)]
    results.append({**_result(velocity, 4, 0.9, 0.9), "status": "failed"})  # not paired
    rows = compare(results, ["velocity"])
    auc, final = rows
    assert (auc["measure"], auc["n"], auc["better"], auc["worse"]) == ("AUC20", 4, 4, 0)
    assert auc["difference"] == pytest.approx(np.mean([0.1 + 0.01 * s for s in range(4)]))
    assert auc["low"] < auc["difference"] < auc["high"]
    assert (final["better"], final["worse"]) == (0, 2)
    page = render_page(rows, ["tips-gym options --options velocity"])
    assert "| velocity | fair | TIPS/ReacherFixedTarget-v0 | AUC20 | 4 |" in page
    assert "Deviations from the paper and from the authors' code" in page
    assert "tips-gym options --options velocity" in page


def test_the_ensemble_and_the_horizons_change_only_their_setting() -> None:
    plan = arms(["ensemble", "horizon-5"])
    assert [a.task for a in plan["ensemble"]] == ["LunarLanderContinuous-v3", REACHER, CARTPOLE]
    assert {a.name for a in plan["ensemble"]} == {"fdm_members=5"}
    assert plan["horizon-5"] == [Arm(REACHER, REACHER, {"horizon": 5})]


def test_a_held_option_asks_for_the_change_of_its_held_steps() -> None:
    (arm,) = arms(["held-5"])["held-5"]
    error = PAPER_RULE[REACHER]["error_constant"]  # one step's e
    assert arm.overrides == {"horizon": 5, "error_constant": pytest.approx(5 * error)}
    assert arm.name == f"error_constant={5 * error}-horizon=5"


def test_the_held_ensemble_is_the_preset_s_held_steps_with_the_ensemble() -> None:
    (arm,) = arms(["held-5-ensemble"])["held-5-ensemble"]
    (held,) = arms(["held-5"])["held-5"]
    assert arm.overrides == {**held.overrides, "fdm_members": 5}
    assert OPTIONS["held-5-ensemble"].teachers == ("oracle",)
    (rates,) = arms(["held-5-rates"])["held-5-rates"]
    assert rates.overrides == {**held.overrides, "learning_rate": 1e-3, "fdm_learning_rate": 1e-3}


def test_the_perfect_model_arms_change_the_choice_alone(tmp_path) -> None:
    plan = arms(["perfect-model", "held-5-perfect-model", "held-5"])
    lunar = "LunarLanderContinuous-v3"
    assert plan["perfect-model"] == [Arm(t, t, perfect_model=True) for t in (REACHER, lunar)]
    assert plan["perfect-model"][0].name == "perfect_model"
    ((held,), (perfect,)) = plan["held-5"], plan["held-5-perfect-model"]
    assert perfect == dataclasses.replace(held, perfect_model=True)
    assert perfect.name == held.name + "-perfect_model"
    assert {OPTIONS[o].teachers for o in ("perfect-model", "held-5-perfect-model")} == {("oracle",)}
    result = run_arm(plan["perfect-model"][0], 0, "oracle", tmp_path / "run", quick=True)
    assert result["status"] == "ok", result.get("traceback")
    config = json.loads((tmp_path / "run" / "run" / "config.json").read_text())
    assert config["perfect_model"] is True and config["label_share"] == LABEL_SHARE


def test_reacher_s_arms_start_from_the_paper_s_one_step_rule() -> None:
    preset = presets.get(REACHER).wrapper
    assert arm_settings(Arm(REACHER, REACHER)) == {"error_constant": 0.008, "horizon": 1}
    assert preset["horizon"] == 5  # the preset holds: measured as held-5 against the rule
    (held,) = arms(["held-5"])["held-5"]
    assert {k: preset[k] for k in held.overrides} == arm_settings(held)
    assert OPTIONS["held-5"].preset == (REACHER,)
    (ensemble,) = arms(["ensemble"], [REACHER])["ensemble"]
    assert arm_settings(ensemble) == {"error_constant": 0.008, "horizon": 1, "fdm_members": 5}
    (velocity,) = arms(["velocity"])["velocity"]
    assert arm_settings(velocity) == {}  # the variant's own preset, one step
    assert arm_settings(Arm(CARTPOLE, CARTPOLE)) == {}


def test_the_agreement_is_weighted_by_the_checked_steps(tmp_path) -> None:
    assert label_agreement(tmp_path) is None  # no labels.csv: not checked
    (tmp_path / "labels.csv").write_text(
        "episode,label_steps,label_agreement,label_excess_error_e\n"
        "0,3,1.0,0.0\n1,0,,\n2,1,0.0,0.5\n"
    )
    assert label_agreement(tmp_path) == pytest.approx(0.75)


def test_an_agreement_is_compared_only_where_both_arms_have_one() -> None:
    base, on = Arm(REACHER, REACHER), arms(["horizon-5"])["horizon-5"][0]
    old = [_result(base, s, 0.1, 0.2) for s in range(3)]
    new = [{**_result(on, s, 0.3, 0.4), "label_agreement": 0.5} for s in range(3)]
    assert [r["measure"] for r in compare(old + new, ["horizon-5"])] == ["AUC20", "final"]
    for r in old:
        r["label_agreement"] = 0.25 + 0.01 * r["seed"]
    agreement = compare(old + new, ["horizon-5"])[-1]
    assert (agreement["measure"], agreement["n"], agreement["better"]) == ("agreement", 3, 3)
    assert agreement["baseline"] == pytest.approx(0.26)


def test_a_merge_keeps_the_old_rows_and_replaces_those_measured_again(tmp_path) -> None:
    base, velocity = Arm(REACHER, REACHER), arms(["velocity"])["velocity"][0]
    old = [_result(a, s, 0.1, 0.2) for a in (base, velocity) for s in range(2)]
    write_outputs(old, compare(old, ["velocity"]), tmp_path, None, "first")
    on = arms(["horizon-5"])["horizon-5"][0]
    new = [{**_result(a, s, 0.5, 0.6), "label_agreement": 0.5} for a in (base, on) for s in (1, 2)]
    page = tmp_path / "options.md"
    write_outputs(new, compare(new, ["horizon-5"]), tmp_path, page, "second", merge=True)
    assert read_commands(tmp_path) == ["first", "second"]
    text = page.read_text()
    assert "| velocity | fair |" in text and "| horizon-5 | fair |" in text
    assert "first\nsecond\n```" in text and text == page_from_data(tmp_path)
    seeds = (tmp_path / "seeds.csv").read_text().splitlines()
    assert seeds[0].endswith("label_agreement")
    assert len(seeds) == 1 + 7  # 4 old and 4 new rows, one of them measured again
    assert "fair,TIPS/ReacherFixedTarget-v0,baseline,1,0.5,0.6,,0.5" in seeds
    assert "fair,TIPS/ReacherFixedTarget-v0,baseline,0,0.1,0.2,," in seeds


def test_the_options_page_is_the_one_its_data_gives() -> None:
    """docs/options.md is rebuilt from docs/data/options: edited by hand, or stale, it fails."""
    root = Path(__file__).resolve().parents[2]
    assert (root / "docs/options.md").read_text() == page_from_data(root / "docs/data/options")


def test_folders_differ_by_teacher_arm_task_and_seed(tmp_path) -> None:
    arm = Arm(REACHER, REACHER, {"full_batches": True})
    folders = {
        job_folder(tmp_path, m, a, s)
        for m in ("fair", "oracle") for a in (arm, Arm(REACHER, REACHER)) for s in (0, 1)
    }  # fmt: skip
    assert len(folders) == 8


def test_the_hold_arms_teacher_without_hold_is_the_studys_fair_teacher() -> None:
    """So the HOLD arm (its teacher built by the options study) pairs with the baseline."""
    env = presets.get(REACHER).make_env()
    ours = fair_state_teacher(env, REACHER, "non_expert", 7919)
    study = presets.make_teacher(env, REACHER, "non_expert", seed=7919, model="fair")
    obs, _ = env.reset(seed=0)
    for _ in range(30):
        assert np.array_equal(ours(obs, None, {}), study(obs, None, {}))
        obs, *_ = env.step(env.action_space.sample())
    env.close()


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--options", "nope"], "unknown options ['nope']"),
        (["--seeds", "0"], "seeds must be an int >= 1"),
        (["--teacher-model", "human"], "unknown teacher models ['human']"),
        (["--report"], "is not a folder"),
    ],
)
def test_the_command_refuses_bad_input_in_one_line(tmp_path, capsys, argv, message) -> None:
    out = tmp_path / "missing"
    assert main(["options", "--out", str(out), *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("tips-gym: error:") and message in err and "\n" not in err
    assert not out.exists()


@pytest.mark.parametrize(
    "argv",
    [
        ["teach", "CartPole-v1", "--hold-key", "return"],  # a simulated teacher
        ["teach", "CartPole-v1", "--method", "dcoach", "--feedback", "keyboard", "--hold-key", "x"],
    ],
)
def test_a_hold_key_without_keyboard_feedback_for_tips_is_refused(tmp_path, capsys, argv):
    out = tmp_path / "run"
    assert main([*argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "--hold-key is for --feedback keyboard with --method tips" in err
    assert not out.exists()


class _HoldEveryThird:
    """Pushes on even steps and asks for HOLD on every third: a source with HOLD."""

    def __init__(self) -> None:
        self.t = 0

    def reset(self, obs, info) -> None:
        pass

    def __call__(self, obs, action, info):
        self.t += 1
        return np.array([1 if self.t % 2 == 0 else 0], dtype=np.int8)

    def control(self):
        from tips_gym.core.protocol import Control

        return Control.HOLD if self.t % 3 == 0 else Control.NONE

    def close(self) -> None:
        pass


@pytest.mark.filterwarnings("ignore:the feedback on")  # 60 random steps: a rough model
def test_a_run_with_hold_replays_exactly_from_its_feedback_log(tmp_path) -> None:
    from tips_gym import runs

    small = {"n_exploration_steps": 60, "fdm_initial_updates": 20, "fdm_updates_per_episode": 5}
    run = runs.teach(
        CARTPOLE, episodes=2, seed=0, out=tmp_path / "run", quiet=True,
        feedback=_HoldEveryThird(), overrides=small,
    )  # fmt: skip
    assert '"control": "hold"' in (run / runs.LOG).read_text()
    _, differences = runs.replay(run, out=tmp_path / "replay", quiet=True)
    assert differences == []
