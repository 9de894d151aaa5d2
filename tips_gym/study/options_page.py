"""The options study's record: its seeds' and differences' CSV files and its page.

:func:`write_outputs` writes what one call of ``tips-gym options`` compared. With
``merge=True`` it keeps the rows already in the data folder that the call did not
measure: the CSV files are the record (an old study's run folders need not exist), so a
new option is added to the page without rerunning the old ones. ``commands.txt`` holds
every command whose rows the data keeps, and the page shows them all.
"""

from __future__ import annotations

import csv
import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from tips_gym.core import atomic
from tips_gym.study.options import OPTIONS, Arm

__all__ = [
    "COMMANDS_FILE",
    "DIFFERENCES_FILE",
    "SEEDS_FILE",
    "merge_rows",
    "page_from_data",
    "read_commands",
    "read_differences",
    "render_page",
    "write_outputs",
]

SEEDS_FILE, DIFFERENCES_FILE, COMMANDS_FILE = "seeds.csv", "differences.csv", "commands.txt"
#: What names a row: a later measurement of the same key replaces it.
SEED_KEY = ("teacher_model", "task", "arm", "seed")
DIFFERENCE_KEY = ("option", "teacher_model", "task", "measure")
_INTS, _FLOATS = ("n", "better", "worse"), ("baseline", "with_option", "difference", "low", "high")


def write_outputs(
    results: Sequence[dict[str, Any]],
    rows: Sequence[dict[str, Any]],
    data: str | os.PathLike[str],
    page: str | os.PathLike[str] | None,
    command: str,
    *,
    merge: bool = False,
) -> list[Path]:
    """Write the seeds, the differences and the commands into ``data``, and the page.

    ``merge``: keep the rows (and commands) in ``data`` that this call did not
    measure; a row this call measured replaces the old one in its place. Returns the
    paths written.
    """
    data = Path(data)
    data.mkdir(parents=True, exist_ok=True)
    seeds = [_seed_row(r) for r in results if r.get("status") == "ok"]
    rows, commands = list(rows), [command]
    if merge:
        seeds = merge_rows(_read_csv(data / SEEDS_FILE), seeds, SEED_KEY)
        rows = merge_rows(read_differences(data), rows, DIFFERENCE_KEY)
        commands = [c for c in read_commands(data) if c != command] + [command]
    seeds.sort(key=lambda r: (r["teacher_model"], r["task"], r["arm"], int(r["seed"])))
    written = [_csv(data / SEEDS_FILE, seeds), _csv(data / DIFFERENCES_FILE, rows)]
    written.append(data / COMMANDS_FILE)
    atomic.write_text(written[-1], "".join(f"{c}\n" for c in commands))
    if page is not None:
        written.append(Path(page))
        atomic.write_text(written[-1], render_page(rows, commands))
    return written


def merge_rows(
    old: Sequence[dict[str, Any]], new: Sequence[dict[str, Any]], key: Sequence[str]
) -> list[dict[str, Any]]:
    """``old`` with each row that ``new`` measures again replaced, then the rest of ``new``."""
    name: Callable[[dict[str, Any]], tuple[str, ...]] = lambda r: tuple(str(r[k]) for k in key)  # noqa: E731
    fresh = {name(r): r for r in new}
    kept = [fresh.pop(name(r), r) for r in old]
    return kept + [r for r in new if name(r) in fresh]


def read_differences(data: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """The rows of ``differences.csv`` in ``data``, with numbers as numbers (none: ``[]``)."""
    rows = _read_csv(Path(data) / DIFFERENCES_FILE)
    for r in rows:
        r.update({k: int(r[k]) for k in _INTS}, **{k: float(r[k]) for k in _FLOATS})
    return rows


def read_commands(data: str | os.PathLike[str]) -> list[str]:
    """The commands in ``data``'s ``commands.txt`` (none: ``[]``)."""
    path = Path(data) / COMMANDS_FILE
    return [line for line in path.read_text().splitlines() if line] if path.exists() else []


def page_from_data(data: str | os.PathLike[str]) -> str:
    """The page that the CSV files and commands in ``data`` give (its staleness check)."""
    return render_page(read_differences(data), read_commands(data))


def _read_csv(path: Path) -> list[dict[str, Any]]:
    if not path.exists():
        return []
    with path.open(newline="") as handle:
        return list(csv.DictReader(handle))


def _seed_row(r: dict[str, Any]) -> dict[str, Any]:
    return {
        "teacher_model": r["teacher_model"], "task": r["arm"]["task"],
        "arm": Arm(**r["arm"]).name, "seed": r["seed"], "auc_20": r["auc_20"],
        "final_normalised_return": r["final_normalised_return"],
        "feedback_rate": r.get("feedback_rate"), "label_agreement": r.get("label_agreement"),
    }  # fmt: skip


def _csv(path: Path, rows: list[dict[str, Any]]) -> Path:
    names = list(dict.fromkeys(k for r in rows for k in r))  # old rows may lack a column
    with atomic.atomic_file(path, "w", newline="") as handle:
        if rows:
            writer = csv.DictWriter(handle, fieldnames=names, restval="")
            writer.writeheader()
            writer.writerows(rows)
    return path


_INTRO = [
    "# TIPS's options, measured",
    "",
    "<!-- Generated by `tips-gym options`; edit tips_gym/study/options_page.py instead. -->",
    "",
    "Each option below is off by default: the presets keep the paper's rule, except",
    "LunarLander's, which follows the authors' code where the paper's text is silent",
    "(its `paper-rules` option turns that off), and Reacher's, which holds each",
    "candidate for 5 steps (the `held-5` option). Every option was measured against",
    "the preset as it is (the *baseline*); on Reacher every arm, the baseline too,",
    "starts from the paper's one-step rule (`horizon=1`, `error_constant=0.008`:",
    "`tips_gym.study.options.PAPER_RULE`). The arms ran with the same",
    "seeds, so each seed's difference removes what the seed itself contributes",
    "(`tips_gym.study.paired.paired_difference`: mean, 95 % Student-t interval, seeds",
    "better / worse). **AUC20** is the mean policy-alone normalised return over the 20",
    "teaching episodes, **final** the normalised return of the final policy over 10",
    "evaluation episodes, **agreement** the share of the run's checked feedback steps",
    "(a tenth of them) where the FDM chose the candidate the true dynamics would",
    "([Label quality](labels.md); the rows measured before it was recorded have none).",
    "The teachers are the simulated ones of",
    "[Simulated teachers](teachers.md): *fair* (knows only where the state should go)",
    "or *oracle*.",
    "",
    "Reproduce with (each command measured some of the rows; `--merge` keeps the rows",
    "the data already holds):",
    "",
    "<!-- docs-test: parse-only the commands that measured this page's options -->",
    "```bash",
]


def render_page(rows: Sequence[dict[str, Any]], commands: Sequence[str]) -> str:
    """The Markdown page of the measured options (``docs/options.md``)."""
    lines = [*_INTRO, *commands, "```", ""]
    lines += [
        "| option | teacher | task | measure | n | baseline | with option | difference [95 % CI]"
        " | better / worse |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['option']} | {r['teacher_model']} | {r['task']} | {r['measure']} | {r['n']} "
            f"| {r['baseline']:.3f} | {r['with_option']:.3f} | {r['difference']:+.3f} "
            f"[{r['low']:+.3f}, {r['high']:+.3f}] | {r['better']} / {r['worse']} |"
        )
    lines += ["", "## The options", ""]
    lines += [f"- **{option.name}**: {option.title}." for option in OPTIONS.values()]
    lines += ["", "## Deviations from the paper and from the authors' code", ""]
    for option in OPTIONS.values():
        state = f"on in {', '.join(option.preset)}'s preset" if option.preset else "off by default"
        lines.append(f"- **{option.name}** ({state}). {option.deviation} "
                     f"Measured: {_effect(rows, option.name)}")  # fmt: skip
    return "\n".join(lines) + "\n"


def _effect(rows: Sequence[dict[str, Any]], option: str) -> str:
    found = [r for r in rows if r["option"] == option]
    if not found:
        return f"not yet (`tips-gym options --options {option}` measures it)."
    parts = [
        f"{r['measure']} {r['difference']:+.3f} [{r['low']:+.3f}, {r['high']:+.3f}] "
        f"({r['teacher_model']}, {r['task']}, better on {r['better']} of {r['n']})"
        for r in found
    ]
    return "; ".join(parts) + "."
