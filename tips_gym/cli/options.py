"""``tips-gym options``: measure TIPS's options against the paper's rule, seed by seed."""

from __future__ import annotations

import shlex
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from tips_gym.core.folder_lock import folder_lock
from tips_gym.study.options import (
    OPTIONS,
    TEACHER_MODELS,
    check,
    compare,
    finished_results,
    measure,
)
from tips_gym.study.options_page import write_outputs
from tips_gym.study.reproduce import parse_list

__all__ = ["add_parser", "main"]


def add_parser(sub: Any) -> Any:
    """Add ``tips-gym options`` to the subcommands ``sub`` of the CLI's parser."""
    parser = sub.add_parser(
        "options",
        help="measure TIPS's options (off by default) against the presets, seed by seed",
        description="Teach the baseline (the preset) and each option's arm with the same "
        "seeds and report the paired differences of AUC20 and the final normalised return. "
        "Rerunning the same command reuses the finished runs.",
    )
    parser.add_argument(
        "--options", nargs="+", metavar="OPTION",
        help=f"options, comma- or space-separated (default: {','.join(OPTIONS)})",
    )  # fmt: skip
    parser.add_argument(
        "--teacher-model", nargs="+", metavar="MODEL", dest="teacher_model",
        help=f"simulated teachers: {', '.join(TEACHER_MODELS)} (default: fair)",
    )  # fmt: skip
    parser.add_argument(
        "--tasks", nargs="+", metavar="ENV_ID", help="only these tasks (default: each option's)"
    )
    parser.add_argument("--seeds", type=int, default=10, help="seeds per arm (default 10)")
    parser.add_argument("--workers", type=int, default=1, help="runs at once (default 1)")
    parser.add_argument("--out", default="runs/options", help="the runs' folder")
    parser.add_argument(
        "--data", default=None, help="where seeds.csv and differences.csv go (default: --out)"
    )
    parser.add_argument("--page", default=None, help="also write this Markdown page")
    parser.add_argument(
        "--merge", action="store_true",
        help="keep the rows in --data that this call does not measure (the page shows both)",
    )  # fmt: skip
    parser.add_argument(
        "--quick", action="store_true",
        help="2 episodes after 200 exploration steps: a smoke test, not a result",
    )  # fmt: skip
    parser.add_argument(
        "--report", action="store_true",
        help="run nothing: compare the runs that finished in --out",
    )  # fmt: skip
    return parser


def main(args: Any, argv: Sequence[str] | None = None) -> int:
    """``tips-gym options``: 0 when every run finished, 1 when one failed, 2 bad input."""
    options = parse_list(args.options, list(OPTIONS))
    models = parse_list(args.teacher_model, ["fair"])
    tasks = None if args.tasks is None else parse_list(args.tasks, [])
    if not str(args.out).strip():
        raise ValueError("--out must name a folder, got ''")
    out = Path(args.out)
    given = list(sys.argv[1:] if argv is None else argv)
    command = shlex.join(["tips-gym", *(a for a in given if a != "--report")])  # what measured
    check(options, models, args.seeds, args.workers, tasks)
    if args.report:
        if not out.is_dir():
            raise ValueError(f"--report compares the runs in --out, but {out} is not a folder")
        results = finished_results(out)
    else:
        with folder_lock(out, operation="options"):
            results = measure(
                options, teacher_models=models, seeds=args.seeds, workers=args.workers,
                out=out, tasks=tasks, quick=args.quick,
            )  # fmt: skip
    rows = compare(results, options)
    for r in rows:
        print(
            f"{r['option']:12} {r['teacher_model']:6} {r['task']:28} {r['measure']:9} "
            f"{r['baseline']:.3f} -> {r['with_option']:.3f}: {r['difference']:+.3f} "
            f"[{r['low']:+.3f}, {r['high']:+.3f}] better {r['better']}/{r['n']}"
        )
    data = args.data or out
    for path in write_outputs(results, rows, data, args.page, command, merge=args.merge):
        print(f"wrote {path}")
    failed = [r for r in results if r.get("status") != "ok"]
    if failed:
        print(f"{len(failed)} run(s) failed (their result.json has the traceback)", file=sys.stderr)
        return 1
    return 0
