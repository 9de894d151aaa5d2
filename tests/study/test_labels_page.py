"""The label-quality page's LunarLander table is what its recorded benches give.

``docs/data/labels-lunarlander/`` holds the ``bench-labels.json`` of each run of
``tips-gym bench --labels --envs LunarLanderContinuous-v3 --seed K`` (``preset-seedK``)
and of the same with ``--settings '{"fdm_members": 5}'`` (``ensemble-seedK``); the
rows on ``docs/labels.md`` are rebuilt from them here. The options study's LunarLander
baseline, which the page compares with D-COACH, is the results page's TIPS runs.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path
from statistics import mean

from tips_gym.study.paired import paired_difference

DOCS = Path(__file__).resolve().parents[2] / "docs"
DATA = DOCS / "data" / "labels-lunarlander"
ARMS = {"preset": "the preset's", "ensemble": "`fdm_members: 5`"}


def _rows(arm: str) -> dict[int, dict]:
    out = {}
    for path in DATA.glob(f"{arm}-seed*.json"):
        (row,) = json.loads(path.read_text())["rows"]
        assert (row["env_id"], row["action_dims"]) == ("LunarLanderContinuous-v3", ["main", "side"])
        out[int(path.stem.split("seed")[1])] = row
    return out


def _line(arm: str, rows: dict[int, dict]) -> str:
    side = [r["agreement_dims"][1] for r in rows.values()]
    cells = [
        ARMS[arm], str(len(rows)), f"{mean(r['agreement'] for r in rows.values()):.3f}",
        f"{mean(r['agreement_dims'][0] for r in rows.values()):.3f}", f"{mean(side):.3f}",
        f"{min(side):.3f}-{max(side):.3f}",
        f"{mean(r['label_distance_tips'] for r in rows.values()):.3f}",
    ]  # fmt: skip
    return "| " + " | ".join(cells) + " |"


def test_the_page_s_lunarlander_rows_are_the_benches() -> None:
    page = (DOCS / "labels.md").read_text()
    arms = {arm: _rows(arm) for arm in ARMS}
    assert [sorted(rows) for rows in arms.values()] == [list(range(10))] * 2
    for arm, rows in arms.items():
        assert rows[0]["overrides"] == ({} if arm == "preset" else {"fdm_members": 5})
        assert _line(arm, rows) in page, f"docs/labels.md lacks {_line(arm, rows)}"
    for dim, name in enumerate(("main", "side")):
        before = {s: r["agreement_dims"][dim] for s, r in arms["preset"].items()}
        after = {s: r["agreement_dims"][dim] for s, r in arms["ensemble"].items()}
        quoted = f"{name} engine {paired_difference(before, after)}"
        assert quoted in " ".join(page.split()), f"docs/labels.md lacks {quoted!r}"


def test_the_options_lunarlander_baseline_is_the_results_page_s_tips() -> None:
    def auc(path: Path, **match: str) -> dict[str, str]:
        with path.open(newline="") as handle:
            rows = [r for r in csv.DictReader(handle) if all(r[k] == v for k, v in match.items())]
        return {r["seed"]: f"{float(r['auc_20']):.6f}" for r in rows}

    lunar = "LunarLanderContinuous-v3"
    data = DOCS / "data"
    options = auc(data / "options/seeds.csv", teacher_model="oracle", task=lunar, arm="baseline")
    results = auc(data / "results/summary.csv", method="tips", env_id=lunar, teacher_model="oracle")
    assert len(options) == 10 and options == results


def test_the_reacher_bench_row_is_its_recorded_json() -> None:
    (row,) = json.loads((DATA.parent / "labels-reacher" / "preset-seed0.json").read_text())["rows"]
    assert row["env_id"] == "TIPS/ReacherFixedTarget-v0"
    cells = (
        f"{row['steps']:>5}  {row['agreement']:.3f}  {row['agreement_at']['0']:.3f}",
        " ".join(f"{a:.2f}" for a in row["agreement_dims"]),
        f"{row['realised_error']:.4f}    {row['best_error']:.4f}  {row['best_progress_e']:.3f}",
        f"{row['label_distance_tips']:.3f}  {row['label_distance_true']:.3f}  "
        f"{row['label_distance_dcoach']:.3f}   {row['label_distance_agent']:.3f}",
    )
    (line,) = [x for x in (DOCS / "labels.md").read_text().splitlines()
               if x.startswith("TIPS/ReacherFixedTarget-v0") and "0.629" in x]  # fmt: skip
    for cell in cells:
        assert cell in line, (cell, line)


def test_the_held_ensemble_against_the_preset_is_quoted_from_the_options_seeds() -> None:
    with (DOCS / "data" / "options" / "seeds.csv").open(newline="") as handle:
        rows = [r for r in csv.DictReader(handle) if r["teacher_model"] == "oracle"]

    def arm(name: str, key: str) -> dict[int, float]:
        return {int(r["seed"]): float(r[key]) for r in rows if r["arm"] == name and r[key]}

    held, ensemble = "error_constant=0.04-horizon=5", "error_constant=0.04-fdm_members=5-horizon=5"
    page = " ".join((DOCS / "labels.md").read_text().split())
    for key, label in (("label_agreement", "agreement"), ("auc_20", "AUC20"),
                       ("final_normalised_return", "final")):  # fmt: skip
        before, after = arm(held, key), arm(ensemble, key)
        assert sorted(before) == sorted(after) == list(range(10))
        quoted = f"{label} {paired_difference(before, after)}"
        assert quoted in page, f"docs/labels.md lacks {quoted!r}"


def test_the_held_rates_against_the_preset_are_quoted_from_the_options_seeds() -> None:
    with (DOCS / "data" / "options" / "seeds.csv").open(newline="") as handle:
        rows = list(csv.DictReader(handle))
    held = "error_constant=0.04-horizon=5"
    rates = "error_constant=0.04-fdm_learning_rate=0.001-horizon=5-learning_rate=0.001"
    page = " ".join((DOCS / "labels.md").read_text().split())
    for model in ("oracle", "fair"):
        for key, label in (("auc_20", "AUC20"), ("final_normalised_return", "final")):
            before, after = (
                {int(r["seed"]): float(r[key]) for r in rows
                 if r["teacher_model"] == model and r["arm"] == name}
                for name in (held, rates)
            )  # fmt: skip
            assert sorted(before) == sorted(after) == list(range(10))
            quoted = f"{label} {paired_difference(before, after)}"
            assert quoted in page, f"docs/labels.md lacks {quoted!r} ({model})"


def test_the_perfect_model_comparisons_are_quoted_from_the_recorded_seeds() -> None:
    with (DOCS / "data" / "options" / "seeds.csv").open(newline="") as handle:
        rows = [r for r in csv.DictReader(handle) if r["teacher_model"] == "oracle"]
    with (DOCS / "data" / "results" / "summary.csv").open(newline="") as handle:
        results = [r for r in csv.DictReader(handle) if r["teacher_model"] == "oracle"]
    reacher = "TIPS/ReacherFixedTarget-v0"

    def arm(name: str, key: str) -> dict[int, float]:
        return {
            int(r["seed"]): float(r[key]) for r in rows if r["task"] == reacher and r["arm"] == name
        }

    held = "error_constant=0.04-horizon=5"
    page = " ".join((DOCS / "labels.md").read_text().split())
    for name in ("perfect_model", held + "-perfect_model"):
        for key, label in (("auc_20", "AUC20"), ("final_normalised_return", "final")):
            before, after = arm(held, key), arm(name, key)
            assert sorted(before) == sorted(after) == list(range(10))
            quoted = f"{label} {paired_difference(before, after)}"
            assert quoted in page, f"docs/labels.md lacks {quoted!r} ({name})"
    dcoach = {
        int(r["seed"]): float(r["final_normalised_return"])
        for r in results
        if r["method"] == "dcoach" and r["env_id"] == reacher
    }
    perfect = arm("perfect_model", "final_normalised_return")
    quoted = f"final {paired_difference(dcoach, perfect)}"
    assert quoted in page, f"docs/labels.md lacks {quoted!r} (against D-COACH)"
    assert f"against D-COACH's {mean(dcoach.values()):.3f}" in page


def test_the_lunarlander_perfect_model_against_d_coach_is_quoted_from_the_seeds() -> None:
    lunar = "LunarLanderContinuous-v3"
    with (DOCS / "data" / "options" / "seeds.csv").open(newline="") as handle:
        rows = [r for r in csv.DictReader(handle)
                if r["teacher_model"] == "oracle" and r["task"] == lunar]  # fmt: skip
    with (DOCS / "data" / "results" / "summary.csv").open(newline="") as handle:
        dcoach = [r for r in csv.DictReader(handle) if r["teacher_model"] == "oracle"
                  and r["env_id"] == lunar and r["method"] == "dcoach"]  # fmt: skip
    page = " ".join((DOCS / "labels.md").read_text().split())
    quotes = [("perfect_model", "auc_20", "AUC20"), ("perfect_model", "final_normalised_return",
              "final"), ("baseline", "auc_20", "AUC20")]  # fmt: skip
    for name, key, label in quotes:
        ours = {int(r["seed"]): float(r[key]) for r in rows if r["arm"] == name}
        theirs = {int(r["seed"]): float(r[key]) for r in dcoach}
        assert sorted(ours) == sorted(theirs) == list(range(10))
        quoted = f"{label} {paired_difference(theirs, ours)}"
        assert quoted in page, f"docs/labels.md lacks {quoted!r} ({name})"
