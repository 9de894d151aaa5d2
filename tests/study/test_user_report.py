"""The user study report: tables, statistics, figures and page from a study folder."""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy import stats

from tips_gym.feedback.replay import FeedbackLog
from tips_gym.runs import tlx
from tips_gym.runs.folder import MetricsFile
from tips_gym.study import user_report

TASK = "CartPole-v1"
# P01-P04 are people, P05-P06 simulated; P07 (a person) left the second block unfinished.
PEOPLE = ["P01", "P02", "P03", "P04", "P05", "P06", "P07"]
SIMULATED = {"P05", "P06"}
TIPS_FINAL = [0.9, 0.8, 0.95, 0.7, 0.85, 0.75, 0.6]
# D-COACH's final is TIPS's minus these (distinct, all positive: TIPS ahead on everyone)
GAPS = [0.1, 0.2, 0.05, 0.3, 0.15, 0.25]
RATINGS = {"mental": 55, "physical": 10, "temporal": 40, "performance": 30, "effort": 60,
           "frustration": 20}  # fmt: skip
WEIGHTS = {"mental": 5, "physical": 0, "temporal": 2, "performance": 3, "effort": 4,
           "frustration": 1}  # fmt: skip
SECRET_KEY = "left shift"


def order_of(index: int) -> list[str]:
    return ["tips", "dcoach"] if index % 2 == 0 else ["dcoach", "tips"]


def write_metrics(run: Path, seconds: float, with_eval: bool) -> None:
    metrics = MetricsFile(run / "metrics.csv", keep=0)
    for episode, (ret, ev) in enumerate([(0.2, 0.4), (0.4, 0.6), (0.6, 0.8)]):
        metrics.append(
            {
                "episode": episode,
                "return": 100.0 * ret,
                "normalised_return": ret,
                "steps": 4,
                "feedback_steps": 3,
                "feedback_rate": 0.75,
                "demonstrations": 0,
                "skipped_nonfinite": 0,
                "seconds": seconds / 3,
                "eval_normalised_return": ev if with_eval else None,
            }
        )


def write_feedback(run: Path, *, silent: bool = False) -> None:
    log = FeedbackLog(run / "feedback.jsonl", ["x", "y"])
    for episode in range(3):
        # signals 3, presses 2 (x held two steps, then turned round after a pause)
        for step, h in enumerate([[1, 0], [1, 0], [0, 0], [-1, 0]]):
            log.record(episode, step, {"feedback": np.asarray(h) * (not silent)})
        log.end_episode(episode, 4)


RANK = ["mental", "effort", "performance", "temporal", "frustration", "physical"]  # WEIGHTS


def write_questionnaire(run: Path, offset: int) -> None:
    answers = tlx.empty_answers("2026-12-18T18:00:00+00:00")
    answers["tlx"]["ratings"] = {k: v + offset for k, v in RATINGS.items()}
    answers["tlx"]["pairs"] = [
        [a, b, min(a, b, key=RANK.index)] for a, b in tlx.pairs(offset)
    ]  # the higher-ranked subscale wins every pair: the counts are WEIGHTS
    answers["likert"] = {"confidence": 3 + offset // 10}
    answers["finished"] = "2026-12-18T18:05:00+00:00"
    scored = tlx.score(answers)
    assert scored["tlx"]["weights"] == WEIGHTS
    (run / "questionnaire.json").write_text(json.dumps(scored))


def write_block(folder: Path, index: int, pid: str, condition: str, position: int) -> None:
    run = folder / condition
    run.mkdir(parents=True)
    final = TIPS_FINAL[index] - (GAPS[index] if condition == "dcoach" else 0.0)
    (run / "evaluation.json").write_text(
        json.dumps(
            {
                "episodes": 2,
                "returns": [1.0, 2.0],
                "return_mean": 1.5,
                "normalised_returns": [final, final],
                "normalised_return": final,
                "source": "policy",
            }
        )
    )
    # the first block takes longer, by a different margin per participant
    write_metrics(
        run, seconds=120.0 + index if position == 0 else 90.0, with_eval=condition == "tips"
    )
    write_feedback(run, silent=(pid, condition) == ("P03", "dcoach"))  # one without feedback
    if pid not in SIMULATED or pid == "P05":  # P05's file is ignored: simulated answers
        write_questionnaire(run, offset=5 * index + (10 if condition == "dcoach" else 0))
    trace = [{"event": "key", "key": SECRET_KEY, "down": True, "episode": 0, "step": 1, "t": 1.0},
             {"event": "summary", "held_fps": 30.0}]  # fmt: skip
    (run / "session.jsonl").write_text("".join(json.dumps(e) + "\n" for e in trace))


def make_study(root: Path) -> Path:
    study = root / "studies" / "demo"
    for index, pid in enumerate(PEOPLE):
        folder = study / pid
        folder.mkdir(parents=True)
        blocks = []
        for position, condition in enumerate(order_of(index)):
            phase = "teaching" if (pid, position) == ("P07", 1) else "done"
            if phase == "done":
                write_block(folder, index, pid, condition, position)
            else:  # teaching stopped after one episode's row
                (folder / condition).mkdir()
                MetricsFile(folder / condition / "metrics.csv", keep=0).append(
                    {
                        "episode": 0,
                        "steps": 4,
                        "feedback_steps": 0,
                        "demonstrations": 0,
                        "skipped_nonfinite": 0,
                        "seconds": 1000.0,
                        "return": 0.0,
                        "normalised_return": 0.0,
                    }
                )
            blocks.append(
                {
                    "task": TASK,
                    "condition": condition,
                    "method": condition,
                    "position": position,
                    "path": condition,
                    "phase": phase,
                    "teaching_episodes": 3,
                    "stopped_by": "episodes",
                }
            )
        record = {"participant": pid, "index": index, "study": "demo",
                  "simulated": pid in SIMULATED, "noise": None, "consent": None,
                  "blocks": blocks}  # fmt: skip
        (folder / "participant.json").write_text(json.dumps(record))
    return study


def read(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as handle:
        return list(csv.DictReader(handle))


def row_of(rows: list[dict[str, str]], **match: Any) -> dict[str, str]:
    found = [r for r in rows if all(r[k] == str(v) for k, v in match.items())]
    assert len(found) == 1, (match, found)
    return found[0]


@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any]]:
    study = make_study(tmp_path_factory.mktemp("study"))
    return study, user_report.build(study)


def test_build_writes_every_file_into_the_report_folder(built) -> None:
    study, result = built
    names = {p.name for p in result["files"]}
    assert names == {"blocks.csv", "summary.csv", "comparisons.csv", "order.csv",
                     "performance.png", "workload.png", "effort.png", "report.md"}  # fmt: skip
    assert all(p.parent == study / "report" and p.stat().st_size > 0 for p in result["files"])
    assert result["page"] == study / "report" / "report.md"
    assert result["participants"] == 7
    assert result["incomplete"] == 1


def test_blocks_hold_final_auc_time_effort_and_position(built) -> None:
    study, _ = built
    rows = read(study / "report" / "blocks.csv")
    assert len(rows) == 14
    tips = row_of(rows, participant="P02", condition="tips")
    assert tips["position"] == "2" and tips["simulated"] == "false"
    assert float(tips["final"]) == pytest.approx(0.8)
    assert float(tips["auc"]) == pytest.approx(0.6)  # the policy-alone evaluation's mean
    assert float(row_of(rows, participant="P02", condition="dcoach")["auc"]) == pytest.approx(0.4)
    assert float(tips["teaching_seconds"]) == pytest.approx(90.0)
    assert tips["teaching_episodes"] == "3"
    assert (tips["feedback_signals"], tips["key_presses"]) == ("9", "6")
    silent = row_of(rows, participant="P03", condition="dcoach")
    assert silent["feedback_signals"] == silent["key_presses"] == "0"
    unfinished = row_of(rows, participant="P07", condition="dcoach")
    assert unfinished["phase"] == "teaching"
    assert unfinished["final"] == unfinished["teaching_seconds"] == ""


def test_tlx_scores_are_read_and_empty_for_simulated(built) -> None:
    study, _ = built
    rows = read(study / "report" / "blocks.csv")
    for pid, index in (("P01", 0), ("P04", 3)):
        row = row_of(rows, participant=pid, condition="dcoach")
        ratings = {k: v + 5 * index + 10 for k, v in RATINGS.items()}
        assert float(row["tlx_raw"]) == pytest.approx(sum(ratings.values()) / 6, rel=1e-5)
        weighted = sum(ratings[k] * w for k, w in WEIGHTS.items()) / 15
        assert float(row["tlx_weighted"]) == pytest.approx(weighted, rel=1e-5)
        assert float(row["tlx_mental"]) == ratings["mental"]
        assert row["likert_confidence"] != ""
    for condition in ("tips", "dcoach"):
        simulated = row_of(rows, participant="P05", condition=condition)
        assert simulated["simulated"] == "true"
        assert all(simulated[c] == "" for c in [*user_report.TLX, "likert_confidence"])


def test_summary_uses_complete_blocks_only(built) -> None:
    study, _ = built
    rows = read(study / "report" / "summary.csv")
    tips = row_of(rows, condition="tips", measure="final")
    assert tips["n"] == "7"
    assert float(tips["mean"]) == pytest.approx(np.mean(TIPS_FINAL), rel=1e-5)
    assert float(tips["sd"]) == pytest.approx(np.std(TIPS_FINAL, ddof=1), rel=1e-5)
    dcoach = row_of(rows, condition="dcoach", measure="final")
    finals = [t - g for t, g in zip(TIPS_FINAL, GAPS, strict=False)]
    assert dcoach["n"] == "6"  # P07's unfinished block is out
    assert float(dcoach["median"]) == pytest.approx(np.median(finals), rel=1e-5)
    assert row_of(rows, condition="tips", measure="tlx_raw")["n"] == "5"  # people only
    seconds = row_of(rows, condition="dcoach", measure="teaching_seconds")
    assert seconds["n"] == "6" and float(seconds["mean"]) < 200.0


def test_wilcoxon_and_rank_biserial_match_scipy_on_the_pairs(built) -> None:
    study, _ = built
    rows = read(study / "report" / "comparisons.csv")
    final = row_of(rows, measure="final")
    assert (final["a"], final["b"]) == ("tips", "dcoach")
    diffs = [-g for g in GAPS]  # dcoach - tips, over the six complete pairs
    expected = stats.wilcoxon(diffs, zero_method="wilcox")
    assert final["n"] == "6"
    assert float(final["statistic"]) == pytest.approx(expected.statistic)
    assert float(final["p"]) == pytest.approx(expected.pvalue, rel=1e-5)
    assert float(final["median_difference"]) == pytest.approx(np.median(diffs), rel=1e-5)
    # b (D-COACH) below a (TIPS) for every participant: r = -1
    assert float(final["rank_biserial"]) == -1.0


def test_no_test_without_two_non_zero_differences(built) -> None:
    study, _ = built
    episodes = row_of(read(study / "report" / "comparisons.csv"), measure="teaching_episodes")
    assert episodes["p"] == episodes["statistic"] == ""
    assert "0 non-zero" in episodes["reason"]


def test_zero_differences_are_dropped_as_scipy_wilcox_does() -> None:
    a = {"P1": 1.0, "P2": 2.0, "P3": 3.0, "P4": 4.0, "P5": 5.0, "P6": 6.0}
    b = {"P1": 1.0, "P2": 2.0, "P3": 3.5, "P4": 3.0, "P5": 7.0, "P6": 9.0, "P7": 0.0}
    result = user_report.signed_rank(a, b)
    expected = stats.wilcoxon([0.0, 0.0, 0.5, -1.0, 2.0, 3.0], zero_method="wilcox")
    assert result["n"] == 6  # P7 has no pair
    assert result["statistic"] == pytest.approx(expected.statistic)
    assert result["p"] == pytest.approx(expected.pvalue)
    assert result["rank_biserial"] == pytest.approx((1 + 3 + 4 - 2) / 10)
    one = user_report.signed_rank({"P1": 1.0, "P2": 1.0}, {"P1": 1.0, "P2": 2.0})
    assert one["p"] is None and one["reason"].startswith("1 non-zero")


def test_holm_adjusts_within_a_family() -> None:
    assert user_report.holm([0.01, 0.04, None, 0.03]) == pytest.approx([0.03, 0.06, None, 0.06])
    assert user_report.holm([0.6, 0.9]) == [1.0, 1.0]


def test_holm_p_is_at_least_the_raw_p(built) -> None:
    study, _ = built
    rows = [r for r in read(study / "report" / "comparisons.csv") if r["p"]]
    assert rows and all(float(r["p_holm"]) >= float(r["p"]) for r in rows)
    performance = [r for r in rows if r["family"] == "performance"]
    smallest = min(performance, key=lambda r: float(r["p"]))
    assert float(smallest["p_holm"]) == pytest.approx(
        len(performance) * float(smallest["p"]), rel=1e-5
    )


def test_rank_biserial_sign_follows_b_minus_a() -> None:
    assert user_report.rank_biserial([0.1, 0.3, 0.2]) == 1.0
    assert user_report.rank_biserial([-0.1, -0.3, 0.0]) == -1.0
    assert user_report.rank_biserial([0.0, 0.0]) is None


def test_order_effects_compare_the_positions(built) -> None:
    study, _ = built
    rows = [r for r in read(study / "report" / "order.csv") if r["measure"] == "teaching_seconds"]
    first, second = row_of(rows, position=1), row_of(rows, position=2)
    assert first["n"] == "7" and second["n"] == "6"
    assert float(first["mean"]) == pytest.approx(120.0 + np.mean(range(7)), rel=1e-5)
    assert float(second["mean"]) == pytest.approx(90.0)
    expected = stats.wilcoxon([90.0 - (120.0 + i) for i in range(6)], zero_method="wilcox")
    assert first["test"] == "wilcoxon"
    assert float(first["p"]) == pytest.approx(expected.pvalue, rel=1e-5)
    # the order alone decides time, not the condition
    time = row_of(read(study / "report" / "comparisons.csv"), measure="teaching_seconds")
    assert float(time["p"]) > float(first["p"])


def test_friedman_across_three_positions() -> None:
    at = [{"A": 1.0, "B": 2.0, "C": 3.0}, {"A": 2.0, "B": 3.5, "C": 4.0}, {"A": 5.0, "B": 4.0}]
    result = user_report._position_test(at)
    expected = stats.friedmanchisquare([1.0, 2.0], [2.0, 3.5], [5.0, 4.0])
    assert result["test"] == "friedman"
    assert result["p"] == pytest.approx(expected.pvalue)


def test_the_page_lists_participants_orders_and_no_raw_keys(built) -> None:
    study, _ = built
    page = (study / "report" / "report.md").read_text()
    assert page.startswith("# User study `demo`")
    assert "7 participants: 5 real, 2 simulated" in page
    assert "incomplete blocks: 1" in page
    assert "| CartPole-v1 | tips → dcoach | P01, P03, P05, P07 | 4 |" in page
    assert "![performance](performance.png)" in page
    assert SECRET_KEY not in page and "keys.csv" not in page
    assert not (study / "report" / "keys.csv").exists()
    p05 = next(line for line in page.splitlines() if line.startswith("| P05 (sim.) | CartPole"))
    assert p05.endswith("| – | – |")


def test_include_keys_writes_and_links_the_key_events(tmp_path: Path) -> None:
    study = make_study(tmp_path)
    result = user_report.build(study, tmp_path / "out", include_keys=True)
    keys = read(tmp_path / "out" / "keys.csv")
    assert len(keys) == 13  # one key event per finished block
    assert {r["key"] for r in keys} == {SECRET_KEY}
    assert row_of(keys, participant="P02", condition="tips")["position"] == "2"
    page = result["page"].read_text()
    assert "[keys.csv](keys.csv)" in page and SECRET_KEY not in page
    user_report.build(study, tmp_path / "out")
    assert not (tmp_path / "out" / "keys.csv").exists()


def test_workload_figure_says_when_nobody_answered(monkeypatch, tmp_path: Path) -> None:
    figures = {}
    monkeypatch.setattr(
        user_report.atomic, "save_figure", lambda f, p, **_: figures.update({p.name: f})
    )
    rows = [{"participant": "S1", "task": TASK, "condition": "tips", "tlx_raw": None}]
    user_report.plot_workload(rows, tmp_path / "workload.png")
    texts = [t.get_text() for ax in figures["workload.png"].axes for t in ax.texts]
    assert texts == [user_report.NO_ANSWERS]


def test_a_folder_without_participants_is_not_a_study(tmp_path: Path) -> None:
    (tmp_path / "P01").mkdir()
    with pytest.raises(ValueError, match=r"not a user study folder.*participant\.json"):
        user_report.build(tmp_path)


def test_a_damaged_participant_json_is_named(tmp_path: Path) -> None:
    study = make_study(tmp_path)
    (study / "P03" / "participant.json").write_text('{"participant": "P03", "blo')
    with pytest.raises(ValueError, match=r"P03/participant\.json is damaged"):
        user_report.build(study)


def test_a_participant_json_without_blocks_is_refused(tmp_path: Path) -> None:
    study = make_study(tmp_path)
    (study / "P03" / "participant.json").write_text('{"participant": "P03", "simulated": false}')
    with pytest.raises(ValueError, match=r"P03/participant\.json: 'blocks' must be a list"):
        user_report.build(study)


@pytest.mark.parametrize(
    ("name", "text", "message"),
    [
        ("evaluation.json", "[1, 2]", r"evaluation\.json holds list"),
        ("evaluation.json", '{"normalised_return": "high"}', "'normalised_return' must be a"),
        ("questionnaire.json", "{", r"questionnaire\.json is damaged"),
        (
            "questionnaire.json",
            '{"tlx": {"ratings": {"mental": "a lot"}}}',
            "missing \\['complete'",
        ),
    ],
)
def test_damaged_block_files_are_named(tmp_path: Path, name: str, text: str, message: str) -> None:
    study = make_study(tmp_path)
    (study / "P02" / "tips" / name).write_text(text)
    with pytest.raises(ValueError, match=message) as info:
        user_report.build(study)
    assert str(study / "P02" / "tips" / name) in str(info.value)


def test_the_copied_inputs_build_the_same_report(tmp_path: Path) -> None:
    study = make_study(tmp_path)
    (study / "P01" / "tips" / "checkpoint.pt").write_bytes(b"not copied")
    first = user_report.build(study, tmp_path / "first")
    copied = user_report.copy_inputs(study, tmp_path / "copy", command="tips-gym study report")
    assert not (tmp_path / "copy" / "P01" / "tips" / "checkpoint.pt").exists()
    assert (tmp_path / "copy" / "P01" / "participant.json") in copied
    record = json.loads((tmp_path / "copy" / user_report.STUDY_JSON).read_text())
    assert record["command"] == "tips-gym study report" and len(record["source_digest"]) == 64
    again = user_report.build(tmp_path / "copy", tmp_path / "again")
    for name in ("blocks.csv", "summary.csv", "comparisons.csv", "order.csv", "report.md"):
        assert (tmp_path / "again" / name).read_text() == (tmp_path / "first" / name).read_text()
    assert again["participants"] == first["participants"]


def test_conditions_follow_the_protocol_when_the_study_has_one(tmp_path: Path) -> None:
    study = make_study(tmp_path)
    first = read(user_report.build(study, tmp_path / "a")["page"].with_name("summary.csv"))
    assert first[0]["condition"] == "tips"  # the first participant's order
    (study / "protocol.toml").write_text(
        'name = "demo"\n[[conditions]]\nname = "dcoach"\n[[conditions]]\nname = "tips"\n'
    )
    again = read(user_report.build(study, tmp_path / "b")["page"].with_name("summary.csv"))
    assert again[0]["condition"] == "dcoach"
    assert sorted(map(str, again)) == sorted(map(str, first))  # the same rows, reordered
