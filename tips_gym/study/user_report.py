"""The report of a user study folder: tidy tables, figures and a Markdown page.

:func:`build` reads ``studies/<name>/`` (one folder per participant with its
``participant.json``; each block an ordinary run folder with ``evaluation.json`` and,
for a person, ``questionnaire.json``) and writes into ``<study>/report/``:

* ``blocks.csv``: one row per participant, task and condition (:data:`BLOCK_COLUMNS`,
  then one ``likert_<item>`` column per Likert item of the study);
* ``summary.csv``: n, mean, sd and median of every measure per task and condition;
* ``comparisons.csv``: every pair of conditions per task and measure, participant by
  participant: the median difference ``b - a``, Wilcoxon's signed-rank test, Holm's
  adjustment within the task and the measure's family (:data:`FAMILIES`), and the
  matched-pairs rank-biserial correlation (positive: ``b`` higher);
* ``order.csv``: every measure per task and position in the participant's order, with
  a Friedman test across three or more positions, Wilcoxon's between two;
* ``performance.png``, ``workload.png``, ``effort.png`` and the page ``report.md``;
* with ``include_keys``, ``keys.csv``: the key events of every block's ``session.jsonl``.

Blocks whose phase is not ``done`` are counted and listed as incomplete, and left out
of the summary, the comparisons and the order effects. A block marked ``done`` must have
its files whole (:func:`check_done`); one that does not is refused with its file and line,
never counted as empty.
"""

from __future__ import annotations

import csv
import json
import math
import os
import re
import warnings
from collections import defaultdict
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

from tips_gym.core import atomic
from tips_gym.feedback.replay import read_log
from tips_gym.runs import tlx
from tips_gym.runs.folder import LOG, METRICS_FILE, read_metrics
from tips_gym.runs.window import TRACE
from tips_gym.study import provenance
from tips_gym.study.effort import episode_effort
from tips_gym.study.protocol import condition_names
from tips_gym.study.report import as_float, cell, format_table

__all__ = [
    "BLOCK_COLUMNS",
    "COMPARISON_COLUMNS",
    "FAMILIES",
    "INPUTS",
    "KEY_COLUMNS",
    "ORDER_COLUMNS",
    "STUDY_JSON",
    "SUBSCALES",
    "SUMMARY_COLUMNS",
    "build",
    "check_done",
    "copy_inputs",
    "holm",
    "rank_biserial",
    "read_blocks",
]

PARTICIPANT, EVALUATION, QUESTIONNAIRE = (
    "participant.json",
    "evaluation.json",
    "questionnaire.json",
)
#: The NASA-TLX subscales, in the questionnaire's order.
SUBSCALES = tlx.KEYS
TLX = ["tlx_raw", "tlx_weighted", *(f"tlx_{s}" for s in SUBSCALES)]
PERFORMANCE = ["final", "auc", "teaching_seconds", "teaching_episodes"]
EFFORT = ["feedback_signals", "key_presses"]
#: The columns of ``blocks.csv`` before the Likert items (``likert_<item>``).
BLOCK_COLUMNS = [
    "participant", "simulated", "task", "condition", "method", "position", "phase",
    "stopped_by", *PERFORMANCE, *EFFORT, *TLX,
]  # fmt: skip
SUMMARY_COLUMNS = ["task", "condition", "measure", "n", "mean", "sd", "median"]
COMPARISON_COLUMNS = [
    "task", "measure", "family", "a", "b", "n", "median_difference", "statistic", "p",
    "p_holm", "rank_biserial", "reason",
]  # fmt: skip
ORDER_COLUMNS = ["task", "measure", "position", "n", "mean", "test", "statistic", "p", "reason"]
KEY_COLUMNS = [
    "participant", "task", "condition", "position", "episode", "step", "key", "down", "t",
]  # fmt: skip
#: The family of each measure: Holm's adjustment runs over one task and one family.
FAMILIES = {
    **dict.fromkeys(PERFORMANCE, "performance"),
    **dict.fromkeys(EFFORT, "effort"),
    **dict.fromkeys(TLX, "workload"),
}
LABELS = {
    "final": "final normalised return", "auc": "AUC (normalised return)",
    "teaching_seconds": "teaching time (s)", "teaching_episodes": "teaching episodes",
    "feedback_signals": "feedback signals", "key_presses": "key presses",
    "tlx_raw": "TLX (raw)", "tlx_weighted": "TLX (weighted)",
    **{f"tlx_{s}": f"TLX {s}" for s in SUBSCALES},
}  # fmt: skip
PHASES = ("instructions", "practice", "teaching", "evaluation", "questionnaire", "done")
FIGURES = ("performance.png", "workload.png", "effort.png")
NO_ANSWERS = "no questionnaire answers (simulated participants)"
MISSING = "–"
_ID = re.compile(r"[A-Za-z0-9_-]{1,32}")


def build(
    study_dir: str | os.PathLike[str],
    out: str | os.PathLike[str] | None = None,
    *,
    include_keys: bool = False,
) -> dict[str, Any]:
    """Write the tables, figures and page of the user study ``study_dir`` into ``out``.

    Args:
        study_dir: The study folder ``studies/<name>/``.
        out: Where to write (default ``<study_dir>/report/``); created when missing.
        include_keys: Also write ``keys.csv`` (the raw key events) and link it from the
            page; without it a ``keys.csv`` left in ``out`` by an earlier report is removed.

    Returns:
        ``{"page", "files", "participants", "incomplete"}``: the page's path, every file
        written (the page last), the number of participants and of incomplete blocks.

    Raises:
        ValueError: ``study_dir`` is not a study folder, or one of its
            ``participant.json``, ``evaluation.json`` or ``questionnaire.json`` is damaged.

    """
    study = Path(study_dir)
    people = read_participants(study)
    rows = _in_protocol_order(
        study, [row for folder, data in people for row in read_blocks(folder, data)]
    )
    likert = sorted({k for row in rows for k in row if k.startswith("likert_")})
    measures = [*PERFORMANCE, *EFFORT, *TLX, *likert]
    done = [row for row in rows if row["phase"] == "done"]
    target = Path(out) if out is not None else study / "report"
    target.mkdir(parents=True, exist_ok=True)
    tables = {
        "blocks.csv": (BLOCK_COLUMNS + likert, rows),
        "summary.csv": (SUMMARY_COLUMNS, summary(done, measures)),
        "comparisons.csv": (COMPARISON_COLUMNS, comparisons(done, measures)),
        "order.csv": (ORDER_COLUMNS, order_effects(done, measures)),
    }
    if include_keys:
        tables["keys.csv"] = (KEY_COLUMNS, key_events(people))
    else:
        (target / "keys.csv").unlink(missing_ok=True)
    for name, (columns, table) in tables.items():
        write_csv(target / name, columns, table)
    plot_performance(done, target / FIGURES[0])
    plot_workload(done, target / FIGURES[1])
    plot_effort(done, target / FIGURES[2])
    name = next((d["study"] for _, d in people if isinstance(d.get("study"), str)), study.name)
    page = target / "report.md"
    atomic.write_text(page, render(name, people, rows, tables, include_keys))
    files = [target / n for n in tables] + [target / f for f in FIGURES] + [page]
    incomplete = len(rows) - len(done)
    return {"page": page, "files": files, "participants": len(people), "incomplete": incomplete}


#: What the report reads from a block's run folder (:func:`copy_inputs` keeps these).
INPUTS = ("config.json", METRICS_FILE, LOG, EVALUATION, QUESTIONNAIRE)
#: The study's record of a copy: commit, source digest, machine, the command.
STUDY_JSON = "study.json"


def copy_inputs(
    study_dir: str | os.PathLike[str], dest: str | os.PathLike[str], command: str | None = None
) -> list[Path]:
    """Copy the files :func:`build` reads from ``study_dir`` into ``dest``; a report's data.

    The copy holds ``protocol.toml``, ``assignments.json``, every ``participant.json`` and
    each block's :data:`INPUTS` (no checkpoints, demonstrations or practice runs), so a
    report can be built again from it; ``study.json`` records the commit, the source
    digest and the machine that produced it, and ``command``.

    Returns:
        The files written.

    """
    study, dest = Path(study_dir), Path(dest)
    people = read_participants(study)
    names = [study / "protocol.toml", study / "assignments.json"]
    for folder, data in people:
        names.append(folder / PARTICIPANT)
        for block in data["blocks"]:
            names += [folder / block["path"] / name for name in INPUTS]
    written = []
    for path in names:
        if path.is_file():
            target = dest / path.relative_to(study)
            target.parent.mkdir(parents=True, exist_ok=True)
            atomic.write_bytes(target, path.read_bytes())
            written.append(target)
    fingerprint = provenance.fingerprint()
    # the blocks ran in other processes: their numerics are what their configs recorded
    ran = [_recorded_numerics(folder / block["path"]) for folder, data in people
           for block in data["blocks"]]  # fmt: skip
    fingerprint["numerics"] = ran[0] if ran and all(n == ran[0] for n in ran) else None
    record = {
        "command": command,
        **provenance.commit(),
        "source_digest": provenance.source_digest(),
        "fingerprint": fingerprint,
    }
    atomic.write_json(dest / STUDY_JSON, record)
    return [*written, dest / STUDY_JSON]


def _recorded_numerics(run: Path) -> dict[str, Any] | None:
    """The ``numerics`` a block's ``config.json`` recorded (``None``: none, or no config)."""
    try:
        config = json.loads((run / "config.json").read_text())
    except (OSError, ValueError):
        return None
    return config.get("numerics") if isinstance(config, dict) else None


# ------------------------------------------------------------------------------ reading


def read_participants(study: Path) -> list[tuple[Path, dict[str, Any]]]:
    """The participant folders of ``study`` and their checked ``participant.json``, by ID.

    Raises:
        ValueError: ``study`` has no participant folder, a ``participant.json`` is
            damaged, or two folders claim one participant ID.

    """
    folders = sorted(p.parent for p in study.glob(f"*/{PARTICIPANT}")) if study.is_dir() else []
    if not folders:
        raise ValueError(
            f"{study} is not a user study folder: expected participant folders "
            f"(<study>/<participant>/{PARTICIPANT}), found none"
        )
    people = [(folder, check_participant(folder / PARTICIPANT)) for folder in folders]
    seen: dict[str, Path] = {}
    for folder, data in people:
        if data["participant"] in seen:
            raise ValueError(
                f"{folder / PARTICIPANT} and {seen[data['participant']] / PARTICIPANT} both "
                f"are participant {data['participant']!r}: expected one folder per participant"
            )
        seen[data["participant"]] = folder
    return sorted(people, key=lambda p: str(p[1]["participant"]))


def read_json(path: Path, what: str) -> dict[str, Any]:
    """The JSON object in ``path``; ``ValueError`` naming the file and ``what`` it should be."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path} is damaged ({exc}): expected {what} as JSON") from exc
    if not isinstance(data, dict):
        raise ValueError(f"{path} holds {type(data).__name__}, expected {what} (a JSON object)")
    return data


def check_participant(path: Path) -> dict[str, Any]:
    """``participant.json`` checked: an ID, a ``simulated`` flag, a list of blocks.

    Raises:
        ValueError: Naming the file and the entry that is missing or wrong.

    """
    data = read_json(path, "a participant's record")
    pid, simulated, blocks = data.get("participant"), data.get("simulated"), data.get("blocks")
    if not isinstance(pid, str) or not _ID.fullmatch(pid):
        raise ValueError(f"{path}: 'participant' must be an ID [A-Za-z0-9_-]{{1,32}}, got {pid!r}")
    if not isinstance(simulated, bool):
        raise ValueError(f"{path}: 'simulated' must be true or false, got {simulated!r}")
    if not isinstance(blocks, list):
        raise ValueError(f"{path}: 'blocks' must be a list of blocks, got {blocks!r}")
    seen = set()
    for index, block in enumerate(blocks):
        problem = _block_problem(block)
        if problem:
            raise ValueError(f"{path}: block {index} {problem}")
        if (block["task"], block["condition"]) in seen:
            raise ValueError(
                f"{path}: block {index} repeats task {block['task']!r} condition "
                f"{block['condition']!r}; expected each condition once per task"
            )
        seen.add((block["task"], block["condition"]))
    return data


def _block_problem(block: Any) -> str | None:
    """What is wrong with one entry of ``blocks``, or ``None``."""
    if not isinstance(block, dict):
        return f"must be a JSON object, got {block!r}"
    for key in ("task", "condition", "path"):
        if not isinstance(block.get(key), str) or not block[key]:
            return f"needs a non-empty string {key!r}, got {block.get(key)!r}"
    position = block.get("position")
    if isinstance(position, bool) or not isinstance(position, int) or position < 0:
        return f"needs an integer 'position' >= 0, got {position!r}"
    if block.get("phase") not in PHASES:
        return f"needs a 'phase' among {', '.join(PHASES)}, got {block.get('phase')!r}"
    path = Path(block["path"])
    if path.is_absolute() or ".." in path.parts:
        return f"needs a 'path' inside the participant folder, got {block['path']!r}"
    return None


def read_blocks(folder: Path, data: dict[str, Any]) -> list[dict[str, Any]]:
    """The ``blocks.csv`` rows of one participant (measures only for ``done`` blocks)."""
    rows = []
    for block in sorted(data["blocks"], key=lambda b: (b["task"], b["position"])):
        row: dict[str, Any] = {
            "participant": data["participant"],
            "simulated": data["simulated"],
            **{key: block.get(key) for key in ("task", "condition", "method", "phase")},
            "position": block["position"] + 1,
            "stopped_by": block.get("stopped_by"),
        }
        if block["phase"] == "done":
            run = folder / block["path"]
            check_done(folder, block)
            row |= teaching(run) | final(run) | effort(run)
            if not data["simulated"]:
                row |= workload(run)
        rows.append(row)
    return rows


def check_done(folder: Path, block: dict[str, Any]) -> None:
    """Check that a block marked ``done`` has the files its measures come from, whole.

    The run folder, a complete ``metrics.csv`` (no torn line), a ``feedback.jsonl`` that
    ends every episode of ``metrics.csv`` after its steps, an ``evaluation.json``, and as
    many episodes as the block recorded (``teaching_episodes``).

    Raises:
        ValueError: Naming the block's file (and line) and what is wrong with it.

    """
    run = folder / block["path"]
    said = f"{folder / PARTICIPANT} marks block {block['path']!r} done, but"
    if not run.is_dir():
        raise ValueError(f"{said} its run folder {run} is missing")
    for name in (METRICS_FILE, LOG, EVALUATION):
        if not (run / name).is_file():
            raise ValueError(f"{said} its {run / name} is missing")
    rows = read_metrics(run / METRICS_FILE)[0]  # a torn line is refused with its number
    log = read_log(run / LOG, steps=[int(r["steps"]) for r in rows])
    if log["unfinished"]:
        raise ValueError(
            f"{run / LOG}, line {log['unfinished'][0]}: lines after the last episode's end "
            f"in block {block['path']!r} marked done (a torn or unfinished episode)"
        )
    recorded = block.get("teaching_episodes")
    if recorded is not None and recorded != len(rows):
        raise ValueError(
            f"{said} {run / METRICS_FILE} holds {len(rows)} episodes where the block "
            f"recorded {recorded}"
        )


def teaching(run: Path) -> dict[str, Any]:
    """AUC, teaching seconds and episodes from a block's ``metrics.csv`` (empty without one).

    The AUC is the mean over the teaching episodes of the policy-alone evaluation
    (``eval_normalised_return``) where the run has one, else of ``normalised_return``.
    """
    if not (run / METRICS_FILE).is_file():
        return {}
    rows = read_metrics(run / METRICS_FILE)[0]
    curve = [as_float(r["eval_normalised_return"]) for r in rows]
    if all(v is None for v in curve):
        curve = [as_float(r["normalised_return"]) for r in rows]
    values = [v for v in curve if v is not None]
    return {
        "auc": sum(values) / len(values) if values else None,
        "teaching_seconds": sum(as_float(r["seconds"]) or 0.0 for r in rows),
        "teaching_episodes": len(rows),
    }


def final(run: Path) -> dict[str, Any]:
    """The normalised return of the block's final evaluation (``evaluation.json``).

    Raises:
        ValueError: ``evaluation.json`` is damaged or its ``normalised_return`` is not a
            number.

    """
    path = run / EVALUATION
    if not path.is_file():
        return {}
    value = read_json(path, "a block's final evaluation").get("normalised_return")
    if value is not None and (isinstance(value, bool) or as_float(value) is None):
        raise ValueError(f"{path}: 'normalised_return' must be a number, got {value!r}")
    return {"final": as_float(value)}


def effort(run: Path) -> dict[str, Any]:
    """Feedback signals and key presses summed over the block's episodes (empty without a log)."""
    if not (run / LOG).is_file():
        return {}
    episodes = episode_effort(run)
    return {key: sum(e[key] for e in episodes) for key in EFFORT}


def workload(run: Path) -> dict[str, Any]:
    """TLX scores, subscales and Likert items of ``questionnaire.json`` (empty without one).

    Raises:
        ValueError: ``questionnaire.json`` is damaged, or its scores do not match its
            ratings and pairs (:func:`tips_gym.runs.tlx.check_answers`).

    """
    path = run / QUESTIONNAIRE
    if not path.is_file():
        return {}
    answers = tlx.check_answers(
        read_json(path, "a block's questionnaire answers"), source=str(path)
    )
    part = answers["tlx"]
    row: dict[str, Any] = {f"tlx_{s}": part["ratings"].get(s) for s in SUBSCALES}
    row["tlx_raw"], row["tlx_weighted"] = part["raw"], part["weighted"]
    return row | {f"likert_{k}": float(v) for k, v in answers["likert"].items()}


def key_events(people: Sequence[tuple[Path, dict[str, Any]]]) -> list[dict[str, Any]]:
    """The ``"key"`` events of every block's ``session.jsonl``, per participant and block.

    Lines that are not JSON objects (a line torn by a crash) are skipped.
    """
    rows = []
    for folder, data in people:
        for block in sorted(data["blocks"], key=lambda b: (b["task"], b["position"])):
            trace = folder / block["path"] / TRACE
            lines = trace.read_text(encoding="utf-8").splitlines() if trace.is_file() else []
            for event in map(_event, lines):
                if event.get("event") == "key":
                    rows.append(
                        {
                            "participant": data["participant"],
                            **{k: block[k] for k in ("task", "condition")},
                            "position": block["position"] + 1,
                            **{k: event.get(k) for k in KEY_COLUMNS[4:]},
                        }
                    )
    return rows


def _event(line: str) -> dict[str, Any]:
    try:
        event = json.loads(line)
    except json.JSONDecodeError:
        return {}
    return event if isinstance(event, dict) else {}


# ------------------------------------------------------------------------------ statistics


def _in_protocol_order(study: Path, rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """``rows`` by participant and task, conditions in the order the protocol lists them.

    Without a readable ``protocol.toml``, conditions keep the participants' order.
    """
    try:
        names = condition_names((study / "protocol.toml").read_text())
    except (OSError, ValueError):
        return rows
    people = list(dict.fromkeys(r["participant"] for r in rows))
    tasks = list(dict.fromkeys(r["task"] for r in rows))
    rank = {name: i for i, name in enumerate(names)}
    return sorted(rows, key=lambda r: (people.index(r["participant"]), tasks.index(r["task"]),
                                       rank.get(r["condition"], len(rank))))  # fmt: skip


def _conditions(rows: Sequence[dict[str, Any]], task: str) -> list[str]:
    """The task's conditions in the order they first appear in the participants' files."""
    return list(dict.fromkeys(r["condition"] for r in rows if r["task"] == task))


def _tasks(rows: Sequence[dict[str, Any]]) -> list[str]:
    return list(dict.fromkeys(r["task"] for r in rows))


def _by_participant(rows: Sequence[dict[str, Any]], measure: str, **match: Any) -> dict[str, float]:
    """``{participant: value}`` of the rows matching ``match`` that have a value."""
    values = {}
    for row in rows:
        value = as_float(row.get(measure))
        if value is not None and all(row[k] == v for k, v in match.items()):
            values[row["participant"]] = value
    return values


def summary(rows: Sequence[dict[str, Any]], measures: Sequence[str]) -> list[dict[str, Any]]:
    """n, mean, sd (n - 1) and median of every measure per task and condition."""
    table = []
    for task in _tasks(rows):
        for condition in _conditions(rows, task):
            for measure in measures:
                got = _by_participant(rows, measure, task=task, condition=condition)
                values = np.array(list(got.values()), dtype=float)
                n = len(values)
                table.append(
                    {
                        "task": task,
                        "condition": condition,
                        "measure": measure,
                        "n": n,
                        "mean": float(values.mean()) if n else None,
                        "sd": float(values.std(ddof=1)) if n > 1 else None,
                        "median": float(np.median(values)) if n else None,
                    }
                )
    return table


def rank_biserial(differences: Sequence[float]) -> float | None:
    """The matched-pairs rank-biserial correlation of the differences ``b - a``.

    ``(R+ - R-) / (R+ + R-)`` over the ranks of the non-zero ``|d|``: +1 when ``b`` is
    above ``a`` for every participant, -1 when below; ``None`` without a non-zero one.

    >>> round(rank_biserial([1.0, 2.0, -0.5, 0.0]), 3)  # ranks 2, 3 up; 1 down
    0.667
    """
    d = np.asarray([x for x in differences if x != 0.0], dtype=float)
    if d.size == 0:
        return None
    ranks = stats.rankdata(np.abs(d))
    return float((ranks[d > 0].sum() - ranks[d < 0].sum()) / ranks.sum())


def signed_rank(a: dict[str, float], b: dict[str, float]) -> dict[str, Any]:
    """Wilcoxon's signed-rank test of ``b - a`` over the participants both have.

    Returns ``{"n", "median_difference", "statistic", "p", "rank_biserial", "reason"}``;
    with fewer than two non-zero differences the test is not run and ``reason`` says so.
    """
    d = [b[p] - a[p] for p in sorted(set(a) & set(b))]
    nonzero = sum(x != 0.0 for x in d)
    result: dict[str, Any] = {
        "n": len(d),
        "median_difference": float(np.median(d)) if d else None,
        "statistic": None,
        "p": None,
        "rank_biserial": rank_biserial(d),
        "reason": "",
    }
    if nonzero < 2:
        result["reason"] = f"{nonzero} non-zero difference(s) in {len(d)} pair(s); need 2"
        return result
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        test = stats.wilcoxon(d, zero_method="wilcox")
    return result | {"statistic": float(test.statistic), "p": float(test.pvalue)}


def holm(p: Sequence[float | None]) -> list[float | None]:
    """Holm's step-down adjustment of ``p`` (``None`` entries stay ``None``).

    >>> holm([0.25, None, 0.125, 0.5])
    [0.5, None, 0.375, 0.5]
    """
    order = sorted((v, i) for i, v in enumerate(p) if v is not None)
    adjusted: list[float | None] = [None] * len(p)
    running = 0.0
    for rank, (value, index) in enumerate(order):
        running = max(running, min(1.0, (len(order) - rank) * value))
        adjusted[index] = running
    return adjusted


def comparisons(rows: Sequence[dict[str, Any]], measures: Sequence[str]) -> list[dict[str, Any]]:
    """Every pair of conditions per task and measure (:func:`signed_rank`), Holm-adjusted."""
    table = []
    for task in _tasks(rows):
        conditions = _conditions(rows, task)
        for measure in measures:
            arms = {c: _by_participant(rows, measure, task=task, condition=c) for c in conditions}
            for i, a in enumerate(conditions):
                for b in conditions[i + 1 :]:
                    table.append(
                        {
                            "task": task,
                            "measure": measure,
                            "family": _family(measure),
                            "a": a,
                            "b": b,
                            **signed_rank(arms[a], arms[b]),
                        }
                    )
    families: dict[tuple[str, str], list[dict[str, Any]]] = defaultdict(list)
    for row in table:
        families[(row["task"], row["family"])].append(row)
    for group in families.values():
        for row, adjusted in zip(group, holm([r["p"] for r in group]), strict=True):
            row["p_holm"] = adjusted
    return table


def _family(measure: str) -> str:
    return FAMILIES.get(measure, "likert" if measure.startswith("likert_") else "other")


def order_effects(rows: Sequence[dict[str, Any]], measures: Sequence[str]) -> list[dict[str, Any]]:
    """Every measure per task and position, and the test across positions.

    The test (repeated on every position's row) is Friedman's over the participants with
    a value at every position when there are three or more positions, Wilcoxon's signed
    rank of position 2 minus position 1 when there are two.
    """
    table = []
    for task in _tasks(rows):
        positions = sorted({r["position"] for r in rows if r["task"] == task})
        for measure in measures:
            at = {k: _by_participant(rows, measure, task=task, position=k) for k in positions}
            test = _position_test([at[k] for k in positions])
            for k in positions:
                values = list(at[k].values())
                mean = sum(values) / len(values) if values else None
                table.append(
                    {
                        "task": task,
                        "measure": measure,
                        "position": k,
                        "n": len(values),
                        "mean": mean,
                        **test,
                    }
                )
    return table


def _position_test(at: list[dict[str, float]]) -> dict[str, Any]:
    """Friedman's test across three or more positions, Wilcoxon's between two."""
    if len(at) < 2:
        return {"test": "", "statistic": None, "p": None, "reason": "one position"}
    if len(at) == 2:
        result = signed_rank(at[0], at[1])
        return {"test": "wilcoxon", **{k: result[k] for k in ("statistic", "p", "reason")}}
    everyone = sorted(set.intersection(*(set(values) for values in at)))
    if len(everyone) < 2:
        reason = f"{len(everyone)} participant(s) with a value at every position; need 2"
        return {"test": "friedman", "statistic": None, "p": None, "reason": reason}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        test = stats.friedmanchisquare(*([values[p] for p in everyone] for values in at))
    statistic, p = as_float(test.statistic), as_float(test.pvalue)
    reason = "" if p is not None else "no variation within participants"
    return {"test": "friedman", "statistic": statistic, "p": p, "reason": reason}


# ------------------------------------------------------------------------------ files


def write_csv(path: Path, columns: Sequence[str], rows: Sequence[dict[str, Any]]) -> None:
    """Write ``rows`` as a CSV table (empty cells for missing values) atomically."""
    with atomic.atomic_file(path, "w", newline="") as handle:
        writer = csv.DictWriter(handle, list(columns), extrasaction="ignore")
        writer.writeheader()
        for row in rows:
            writer.writerow({k: _csv_cell(row.get(k)) for k in columns})


def _csv_cell(value: Any) -> Any:
    return str(value).lower() if isinstance(value, bool) else cell(value)


# ------------------------------------------------------------------------------ figures


def _figure(figsize: tuple[float, float]) -> Any:
    """A figure with its own canvas: no pyplot, so the user's backend stays as it is."""
    from matplotlib.figure import Figure

    return Figure(figsize=figsize)


def _boxes(ax: Any, groups: Sequence[Sequence[float]], labels: Sequence[str], ylabel: str) -> None:
    """Box plots of ``groups`` with their points jittered over them (the paper's figure 2)."""
    rng = np.random.default_rng(0)
    filled = [i for i, g in enumerate(groups) if g]
    if filled:
        ax.boxplot([groups[i] for i in filled], positions=filled, widths=0.5, showfliers=False)
    for i, values in enumerate(groups):
        if not values:
            ax.text(i, 0.5, "n/a", ha="center", va="center", transform=ax.get_xaxis_transform())
            continue
        x = i + rng.uniform(-0.12, 0.12, len(values))
        ax.scatter(x, values, s=14, color=f"C{i}", alpha=0.8, zorder=3)
    ax.set_xticks(range(len(labels)), labels, rotation=20, ha="right")
    ax.set_xlim(-0.6, len(labels) - 0.4)
    ax.set_ylabel(ylabel)
    ax.grid(axis="y", alpha=0.3)


def _panels(
    rows: Sequence[dict[str, Any]], path: Path, measures: Sequence[str], title: str
) -> Path:
    """One column per task, one row per measure: :func:`_boxes` per condition."""
    tasks = _tasks(rows) or [""]
    fig = _figure((max(4.2, 3.6 * len(tasks)), 3.0 * len(measures) + 0.6))
    axes = fig.subplots(len(measures), len(tasks), squeeze=False)
    for j, task in enumerate(tasks):
        conditions = _conditions(rows, task)
        for i, measure in enumerate(measures):
            groups = [
                list(_by_participant(rows, measure, task=task, condition=c).values())
                for c in conditions
            ]
            _boxes(axes[i][j], groups, conditions, LABELS[measure] if j == 0 else "")
        axes[0][j].set_title(task)
    fig.suptitle(title)
    fig.tight_layout()
    atomic.save_figure(fig, path, dpi=110)
    return path


def plot_performance(rows: Sequence[dict[str, Any]], path: Path) -> Path:
    """Final normalised return and teaching time per task and condition (the paper's fig. 2)."""
    return _panels(rows, path, ["final", "teaching_seconds"], "Performance per participant")


def plot_effort(rows: Sequence[dict[str, Any]], path: Path) -> Path:
    """Feedback signals and key presses per task and condition."""
    return _panels(rows, path, EFFORT, "Teacher effort per participant")


def _ci(values: Sequence[float]) -> tuple[float, float]:
    """Mean and the half-width of its 95 % Student-t interval (0 with one value)."""
    mean = float(np.mean(values))
    if len(values) < 2:
        return mean, 0.0
    sem = float(np.std(values, ddof=1)) / math.sqrt(len(values))
    return mean, float(stats.t.ppf(0.975, len(values) - 1)) * sem


def plot_workload(rows: Sequence[dict[str, Any]], path: Path) -> Path:
    """Grouped bars of the TLX subscales and raw TLX per condition (the paper's fig. 3).

    Mean with 95 % interval over participants; a study without answers gets a figure that
    says so (:data:`NO_ANSWERS`).
    """
    measures = [*(f"tlx_{s}" for s in SUBSCALES), "tlx_raw"]
    answered = [r for r in rows if any(as_float(r.get(m)) is not None for m in measures)]
    tasks = _tasks(answered)
    fig = _figure((max(6.4, 6.0 * len(tasks)), 4.0))
    if not tasks:
        ax = fig.subplots()
        ax.axis("off")
        ax.text(0.5, 0.5, NO_ANSWERS, ha="center", va="center", fontsize=12)
        atomic.save_figure(fig, path, dpi=110)
        return path
    for ax, task in zip(fig.subplots(1, len(tasks), squeeze=False)[0], tasks, strict=True):
        conditions = _conditions(answered, task)
        width = 0.8 / len(conditions)
        for i, condition in enumerate(conditions):
            for j, measure in enumerate(measures):
                values = list(
                    _by_participant(answered, measure, task=task, condition=condition).values()
                )
                if values:
                    mean, half = _ci(values)
                    x = j - 0.4 + width * (i + 0.5)
                    ax.bar(
                        x,
                        mean,
                        width,
                        yerr=half,
                        capsize=2,
                        color=f"C{i}",
                        label=condition if j == 0 else None,
                    )
        ax.set_xticks(range(len(measures)), [*SUBSCALES, "raw TLX"], rotation=30)
        ax.set_ylim(0, 100)
        ax.set_title(task)
        ax.set_ylabel("workload (0-100)")
        ax.grid(axis="y", alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle("NASA-TLX per condition (mean, 95 % interval)")
    fig.tight_layout()
    atomic.save_figure(fig, path, dpi=110)
    return path


# ------------------------------------------------------------------------------ page


def render(
    name: str,
    people: Sequence[tuple[Path, dict[str, Any]]],
    rows: Sequence[dict[str, Any]],
    tables: dict[str, tuple[list[str], list[dict[str, Any]]]],
    include_keys: bool,
) -> str:
    """The Markdown page of the report from the rows and tables :func:`build` computed."""
    lines = [
        f"# User study `{name}`",
        "",
        "<!-- Generated by tips_gym.study.user_report; do not edit by hand. -->",
        "",
        *_participants(people, rows),
        *_orders(rows),
        *_blocks(rows),
        *_unmeasured(tables["summary.csv"][1]),
        *_summary(_measured(tables["summary.csv"][1], tables["summary.csv"][1])),
        *_comparisons(_measured(tables["comparisons.csv"][1], tables["summary.csv"][1])),
        *_order(_measured(tables["order.csv"][1], tables["summary.csv"][1])),
        "## Figures",
        "",
        *(f"![{f[:-4]}]({f})\n" for f in FIGURES),
        "## Tables",
        "",
        "The tidy tables: " + ", ".join(f"[{n}]({n})" for n in tables) + ".",
        "",
    ]
    if include_keys:
        lines[-2] += " `keys.csv` holds every key event of the blocks' `session.jsonl`."
    return "\n".join(lines)


def _measured(
    table: Sequence[dict[str, Any]], summary: Sequence[dict[str, Any]]
) -> list[dict[str, Any]]:
    """The rows of ``table`` whose measure has a value in some complete block."""
    measured = {r["measure"] for r in summary if r["n"]}
    return [r for r in table if r["measure"] in measured]


def _unmeasured(summary: Sequence[dict[str, Any]]) -> list[str]:
    """A paragraph naming the measures without any value (left out of the tables)."""
    measured = {r["measure"] for r in summary if r["n"]}
    empty = [m for m in dict.fromkeys(r["measure"] for r in summary) if m not in measured]
    if not empty:
        return []
    names = ", ".join(_label(m) for m in empty)
    text = (
        f"No block has a value of {names} (simulated participants answer no "
        "questionnaire, and a protocol may ask none); the tables below leave them out."
    )
    return [text, ""]


def _num(value: Any, digits: int = 2) -> str:
    number = as_float(value)
    return MISSING if number is None else f"{number:.{digits}f}"


def _digits(measure: str) -> int:
    return 3 if measure in ("final", "auc") else 1


def _participants(
    people: Sequence[tuple[Path, dict[str, Any]]], rows: Sequence[dict[str, Any]]
) -> list[str]:
    simulated = sum(bool(d["simulated"]) for _, d in people)
    incomplete = [r for r in rows if r["phase"] != "done"]
    lines = [
        "## Participants",
        "",
        f"- {len(people)} participants: {len(people) - simulated} real, {simulated} simulated",
        "- IDs: " + ", ".join(f"`{d['participant']}`" for _, d in people),
        f"- incomplete blocks: {len(incomplete)} (left out of the summary, the comparisons "
        "and the order effects)",
    ]
    lines += [
        f"    - `{r['participant']}`: {r['task']} / {r['condition']} (phase {r['phase']})"
        for r in incomplete
    ]
    return [*lines, ""]


def _orders(rows: Sequence[dict[str, Any]]) -> list[str]:
    """Who met the conditions in which order, per task."""
    orders: dict[tuple[str, str], list[str]] = defaultdict(list)
    for task in _tasks(rows):
        for pid in dict.fromkeys(r["participant"] for r in rows if r["task"] == task):
            mine = sorted(
                (r for r in rows if r["task"] == task and r["participant"] == pid),
                key=lambda r: r["position"],
            )
            orders[(task, " → ".join(r["condition"] for r in mine))].append(pid)
    body = [[t, o, ", ".join(ps), str(len(ps))] for (t, o), ps in orders.items()]
    table = format_table(["task", "order", "participants", "n"], body, markdown=True)
    return ["## Counterbalanced orders", "", table, ""]


def _blocks(rows: Sequence[dict[str, Any]]) -> list[str]:
    header = [
        "participant",
        "task",
        "condition",
        "position",
        "phase",
        "final",
        "AUC",
        "teaching s",
        "signals",
        "presses",
        "TLX raw",
        "TLX weighted",
    ]
    body = [
        [
            r["participant"] + (" (sim.)" if r["simulated"] else ""),
            r["task"],
            r["condition"],
            str(r["position"]),
            r["phase"],
            _num(r.get("final"), 3),
            _num(r.get("auc"), 3),
            _num(r.get("teaching_seconds"), 0),
            _num(r.get("feedback_signals"), 0),
            _num(r.get("key_presses"), 0),
            _num(r.get("tlx_raw"), 1),
            _num(r.get("tlx_weighted"), 1),
        ]
        for r in rows
    ]
    note = f"`{MISSING}`: no value (TLX: a simulated participant or no questionnaire)."
    return ["## Blocks", "", note, "", format_table(header, body, markdown=True), ""]


def _label(measure: str) -> str:
    return LABELS.get(measure, measure.replace("likert_", "Likert: "))


def _per_task(
    rows: Sequence[dict[str, Any]], title: str, text: str, table: Callable[[str], str]
) -> list[str]:
    lines = [f"## {title}", "", text, ""]
    for task in _tasks(rows):
        lines += [f"### {task}", "", table(task), ""]
    return lines


def _summary(rows: Sequence[dict[str, Any]]) -> list[str]:
    def table(task: str) -> str:
        mine = [r for r in rows if r["task"] == task]
        conditions = list(dict.fromkeys(r["condition"] for r in mine))
        cells: dict[tuple[str, str], str] = {}
        for r in mine:
            d = _digits(r["measure"])
            cells[(r["measure"], r["condition"])] = (
                MISSING
                if not r["n"]
                else f"{_num(r['mean'], d)} ± {_num(r['sd'], d)} "
                f"(median {_num(r['median'], d)}, n={r['n']})"
            )
        measures = list(dict.fromkeys(r["measure"] for r in mine))
        body = [[_label(m), *(cells[(m, c)] for c in conditions)] for m in measures]
        return format_table(["measure", *conditions], body, markdown=True)

    text = "Mean ± sd over the participants' complete blocks (median, n)."
    return _per_task(rows, "Summary", text, table)


def _comparisons(rows: Sequence[dict[str, Any]]) -> list[str]:
    def table(task: str) -> str:
        body = [
            [
                _label(r["measure"]),
                f"{r['b']} − {r['a']}",
                str(r["n"]),
                _num(r["median_difference"], _digits(r["measure"])),
                _num(r["statistic"], 1),
                _num(r["p"], 3),
                _num(r["p_holm"], 3),
                _num(r["rank_biserial"], 2),
                r["reason"],
            ]
            for r in rows
            if r["task"] == task
        ]
        header = [
            "measure",
            "difference",
            "pairs",
            "median difference",
            "W",
            "p",
            "p (Holm)",
            "rank-biserial r",
            "note",
        ]
        return format_table(header, body, markdown=True)

    text = (
        "Wilcoxon signed-rank test of the per-participant differences (zero differences "
        "dropped); Holm's adjustment within each task and family of measures (performance, "
        "effort, workload, Likert). The difference is the first-named condition minus the "
        "second; the rank-biserial r is positive when the first-named is higher."
    )
    return _per_task(rows, "Comparisons", text, table)


def _order(rows: Sequence[dict[str, Any]]) -> list[str]:
    def table(task: str) -> str:
        mine = [r for r in rows if r["task"] == task]
        positions = list(dict.fromkeys(r["position"] for r in mine))
        by: dict[str, dict[int, dict[str, Any]]] = defaultdict(dict)
        for r in mine:
            by[r["measure"]][r["position"]] = r
        body = []
        for measure, at in by.items():
            first = next(iter(at.values()))
            means = [f"{_num(at[k]['mean'], _digits(measure))} (n={at[k]['n']})" for k in positions]
            body.append(
                [
                    _label(measure),
                    *means,
                    first["test"] or MISSING,
                    _num(first["statistic"], 2),
                    _num(first["p"], 3),
                    first["reason"],
                ]
            )
        header = [
            "measure",
            *(f"position {k}" for k in positions),
            "test",
            "statistic",
            "p",
            "note",
        ]
        return format_table(header, body, markdown=True)

    text = (
        "Each measure by the position of the block in the participant's order: Friedman's "
        "test across three or more positions, Wilcoxon's between two."
    )
    return _per_task(rows, "Order effects", text, table)
