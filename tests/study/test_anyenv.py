"""The any-env suite: its rules, its score, its outputs, and that the docs' table is its data's."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from rerun import explain, rerun

from tips_gym.core.change import one_step_change
from tips_gym.study import anyenv
from tips_gym.study.anyenv_rules import SUITE, make

ROOT = Path(__file__).resolve().parents[2]
DATA, PAGE = ROOT / "docs" / "data" / "anyenv", ROOT / "docs" / "anyenv.md"


def test_the_suite_covers_what_it_should() -> None:
    kinds = " ".join(s.kind for s in SUITE.values())
    assert len(SUITE) >= 8
    for covered in ("classic control", "MuJoCo", "Fetch", "Dict", "Discrete"):
        assert covered in kinds
    from tips_gym import presets

    assert not set(SUITE) & set(presets.names())  # environments without a preset


@pytest.mark.parametrize("env_id", sorted(SUITE))
def test_each_rule_gives_feedback_and_its_controller_an_action(env_id: str) -> None:
    spec = SUITE[env_id]
    env = make(spec)
    try:
        obs, _ = env.reset(seed=0)
        for _ in range(5):
            h = spec.rule(obs)
            assert h.shape == (len(spec.names),) and set(np.unique(h)) <= {-1, 0, 1}
            action = spec.controller(obs, h)
            assert env.action_space.contains(np.asarray(action, dtype=env.action_space.dtype))
            obs, *_ = env.step(action)
    finally:
        env.close()


def test_the_score_is_the_share_of_the_rule_over_random() -> None:
    assert anyenv.score(-120.0, rule=-120.0, random=-200.0, success=False) == 1.0
    assert anyenv.score(-160.0, rule=-120.0, random=-200.0, success=False) == 0.5
    assert anyenv.score(0.3, rule=0.6, random=0.1, success=True) == 0.5
    assert np.isnan(anyenv.score(1.0, rule=-5.0, random=-5.0, success=False))


def test_the_error_constant_is_its_scale_times_one_step_change() -> None:
    spec = SUITE["MountainCar-v0"]
    change = one_step_change(make(spec), spec.space(), steps=2000, seed=0)
    assert anyenv.error_constant(spec) == pytest.approx([3.0 * change["rms"][0]])
    assert 0.0005 < change["rms"][0] < 0.002 and change["p90"][0] >= change["rms"][0] * 0.5


def test_a_run_and_its_outputs(tmp_path: Path) -> None:
    row = anyenv.run_one("MountainCar-v0", 0, episodes=1, eval_episodes=1, error_scale=3.0,
                         settings={"max_exploration_steps": 0})  # fmt: skip
    assert row["episodes"] == 1 and row["feedback_steps"] > 0 and row["calibrated_scale"] is None
    rows = [
        {**row, "seed": seed, "rule": -120.0, "random": -200.0, "score": s}
        for seed, s in enumerate([0.9, 1.0, 0.8])
    ]
    page = tmp_path / "page.md"
    page.write_text(f"intro\n{anyenv.TABLE_START}\nold\n{anyenv.TABLE_END}\nrest\n")
    written = anyenv.write_outputs(rows, tmp_path / "data", page=page, figure=tmp_path / "s.png")
    assert (tmp_path / "s.png").stat().st_size > 0 and len(written) == 5
    text = page.read_text()
    assert "old" not in text and text.startswith("intro") and text.endswith("rest\n")
    assert "| `MountainCar-v0` |" in text and "0.90 [" in text
    again = anyenv.read_rows(tmp_path / "data" / "runs.csv")
    assert [r["score"] for r in again] == [0.9, 1.0, 0.8]
    with pytest.raises(ValueError, match="no <!-- anyenv-table:start -->"):
        anyenv.insert_table(_empty(tmp_path), "x")


def _empty(tmp_path: Path) -> Path:
    path = tmp_path / "empty.md"
    path.write_text("no markers\n")
    return path


def test_the_docs_table_is_the_committed_data() -> None:
    rows = anyenv.read_rows(DATA / "runs.csv")
    table = anyenv.render_table(anyenv.summarise(rows))
    text = PAGE.read_text()
    start = text.index(anyenv.TABLE_START) + len(anyenv.TABLE_START)
    assert text[start : text.index(anyenv.TABLE_END)].strip() == table.strip()


def test_a_committed_run_is_what_the_code_gives() -> None:
    # rerun with the numerics the suite recorded (see tests/rerun.py)
    record = json.loads((DATA / "suite.json").read_text())
    committed = next(
        r for r in anyenv.read_rows(DATA / "runs.csv")
        if r["env_id"] == "MountainCar-v0" and r["seed"] == 0.0
    )  # fmt: skip
    row = rerun(record["fingerprint"], f"{__name__}:run_one", "MountainCar-v0", 0,
                int(committed["episodes"]), None)  # fmt: skip
    why = explain(record["fingerprint"], record["command"])
    assert row["calibrated_scale"] == committed["calibrated_scale"], why  # e chosen as then
    assert row["policy"] == committed["policy"], why
    assert row["feedback_steps"] == committed["feedback_steps"], why


def test_the_keep_exploring_measurement_is_what_the_setting_gives() -> None:
    folder = DATA / "measurements" / "keep-exploring"
    record = json.loads((folder / "suite.json").read_text())
    assert '{"keep_exploring": true}' in record["command"]
    rows = {(r["env_id"], r["seed"]): r for r in anyenv.read_rows(DATA / "runs.csv")}
    explored = next(
        r for r in anyenv.read_rows(folder / "runs.csv")
        if r["env_id"] == "MountainCar-v0" and r["seed"] == 5.0
    )  # fmt: skip
    assert explored["policy"] != rows[("MountainCar-v0", 5.0)]["policy"]  # a run it changes
    row = rerun(record["fingerprint"], f"{__name__}:run_one", "MountainCar-v0", 5, None,
                {"keep_exploring": True})  # fmt: skip
    why = explain(record["fingerprint"], record["command"])
    assert row["policy"] == explored["policy"], why
    assert row["feedback_steps"] == explored["feedback_steps"], why


def run_one(env_id: str, seed: int, episodes: int | None, settings: dict | None) -> dict:
    """:func:`anyenv.run_one`'s chosen scale, policy return and feedback steps, as JSON."""
    kwargs = {"episodes": episodes} if episodes is not None else {}
    row = anyenv.run_one(env_id, seed, settings=settings, **kwargs)
    scale = row["calibrated_scale"]
    return {
        "calibrated_scale": None if scale is None else float(scale),
        "policy": float(row["policy"]),
        "feedback_steps": int(row["feedback_steps"]),
    }


def test_the_suite_passes_its_error_scale_to_every_run() -> None:
    spec = SUITE["MountainCar-v0"]
    rows = anyenv.run_suite(["MountainCar-v0"], seeds=1, episodes=1, eval_episodes=1,
                            error_scale=1.0, echo=lambda line: None)  # fmt: skip
    assert rows[0]["error_constant"] == pytest.approx(anyenv.error_constant(spec, 1.0))
    assert rows[0]["error_constant"] != pytest.approx(anyenv.error_constant(spec))
    assert {"rule", "random", "score"} <= set(rows[0])


def test_the_docs_comparisons_are_the_committed_measurements() -> None:
    table = anyenv.render_comparisons(DATA)
    text = PAGE.read_text()
    start = text.index(anyenv.COMPARE_START) + len(anyenv.COMPARE_START)
    assert text[start : text.index(anyenv.COMPARE_END)].strip() == table.strip()
    for _, before, after in anyenv.MEASUREMENTS:
        for rows in (before, after):
            assert (DATA / rows).is_file()
            record = json.loads(((DATA / rows).parent / "suite.json").read_text())
            assert record["command"].startswith("tips-gym bench --suite anyenv")


def test_the_teaching_returns_pick_the_better_error_scale_as_the_page_says() -> None:
    one = anyenv.read_rows(DATA / "measurements" / "e1x" / "runs.csv")
    three = anyenv.read_rows(DATA / "measurements" / "e3x" / "runs.csv")
    text = PAGE.read_text()

    def mean(rows: list[dict], env_id: str, key: str) -> float:
        return float(np.mean([r[key] for r in rows if r["env_id"] == env_id]))

    for env_id in dict.fromkeys(r["env_id"] for r in one):
        teaching = [mean(rows, env_id, "teaching_return") for rows in (one, three)]
        scores = [mean(rows, env_id, "score") for rows in (one, three)]
        assert np.argmax(teaching) == np.argmax(scores), env_id
        name = env_id.split("-")[0].removesuffix("_Open")
        quoted = (
            f"| {name} | {teaching[0]:.1f} / {teaching[1]:.1f} | "
            f"{scores[0]:.2f} / {scores[1]:.2f} |"
        ).replace("-", "−")
        assert quoted in text, quoted


def test_a_run_takes_one_way_of_setting_e() -> None:
    with pytest.raises(ValueError, match="error_scale or settings\\['error_constant'\\], not both"):
        anyenv.run_one("MountainCar-v0", 0, error_scale=3.0, settings={"error_constant": 0.01})
