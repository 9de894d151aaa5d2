"""``tips-gym reproduce``: its arguments and what it runs and prints."""

from __future__ import annotations

import shlex
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from tips_gym.cli.robots import add_arguments as add_robot_arguments
from tips_gym.cli.robots import check_paper_arguments
from tips_gym.cli.robots import main as robots_main
from tips_gym.core.folder_lock import folder_lock
from tips_gym.study import report
from tips_gym.study.reproduce import (
    BACKENDS,
    ENVS,
    METHODS,
    TEACHERS,
    parse_list,
    plan,
    reproduce,
)

__all__ = ["add_parser", "main"]


def add_parser(sub: Any) -> Any:
    """Add ``tips-gym reproduce`` to the subcommands ``sub`` of the CLI's parser."""
    parser = sub.add_parser(
        "reproduce",
        help="run the paper's comparison study (every method, task and seed) and report it",
        description="Teach/train every method on every task with several seeds, in parallel; "
        "write tidy CSVs, figures and the claims table. Rerunning the same command continues "
        "an interrupted study (finished jobs are skipped).",
    )
    parser.add_argument(
        "--envs", nargs="+", metavar="ENV_ID",
        help=f"tasks, comma- or space-separated (default: {','.join(ENVS)})",
    )  # fmt: skip
    parser.add_argument(
        "--methods", nargs="+", metavar="METHOD",
        help=f"methods, comma- or space-separated (default: {','.join(METHODS)})",
    )  # fmt: skip
    parser.add_argument(
        "--teacher", choices=TEACHERS, default=None,
        help="the simulated teacher's noise preset (default: non_expert)",
    )  # fmt: skip
    parser.add_argument("--seeds", type=int, default=None, help="seeds per job (default 5)")
    parser.add_argument("--workers", type=int, default=None, help="jobs at once (default 1)")
    parser.add_argument(
        "--out", default=None,
        help="the study folder (default runs/reproduce, with --quick runs/reproduce-quick)",
    )  # fmt: skip
    parser.add_argument("--backend", choices=BACKENDS, default=None, help="default: process")
    parser.add_argument(
        "--address", default=None,
        help="with --backend ray: a running Ray cluster (default: start a local one)",
    )  # fmt: skip
    parser.add_argument(
        "--quick", action="store_true",
        help="1 seed, 2 episodes, a short exploration, a tiny GAIL budget: a smoke test",
    )  # fmt: skip
    parser.add_argument(
        "--report", metavar="DIR", default=None,
        help="run nothing: rebuild the tables and figures of the study folder DIR",
    )  # fmt: skip
    parser.add_argument(
        "--page", metavar="PATH", default=None,
        help="also write the Markdown results page PATH (figures to images/results/ beside it)",
    )  # fmt: skip
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    add_robot_arguments(parser)
    return parser


def main(args: Any, argv: Sequence[str] | None = None) -> int:
    """``tips-gym reproduce``: 0 when every job finished, 1 when one failed, 2 bad input."""
    if args.suite == "robots":
        return robots_main(args, argv)
    check_paper_arguments(args)
    if args.report is not None:
        given = [
            "--" + name
            for name in ("envs", "methods", "teacher", "seeds", "workers", "out", "backend",
                         "address")
            if getattr(args, name) is not None
        ] + (["--quick"] if args.quick else [])  # fmt: skip
        if given:
            raise ValueError(f"--report DIR runs nothing; drop {', '.join(given)}")
        out = Path(args.report)
    else:
        jobs = plan(
            envs=parse_list(args.envs, ENVS),
            methods=parse_list(args.methods, METHODS),
            seeds=5 if args.seeds is None else args.seeds,
            teacher=args.teacher or "non_expert",
            quick=args.quick,
        )
        out = Path(args.out or ("runs/reproduce-quick" if args.quick else "runs/reproduce"))
        if not str(args.out if args.out is not None else out).strip():
            raise ValueError("--out must name a folder, got ''")
        try:
            with folder_lock(out, operation="reproduce"):  # one writer per study folder
                reproduce(
                    jobs,
                    out,
                    workers=1 if args.workers is None else args.workers,
                    backend=args.backend or "process",
                    progress=not args.quiet,
                    address=args.address,
                    command=shlex.join(["tips-gym", *(sys.argv[1:] if argv is None else argv)]),
                    check=False,  # the report below names the failed jobs; the status says 1
                )
        except ImportError as exc:
            print(f"tips-gym: error: {exc}", file=sys.stderr)
            return 2
    built = report.build(out)
    print("\nfinal normalised return (mean ± s.e. over seeds) and AUC over 20 episodes:")
    print(report.format_summary(built["summary"]))
    if built["claims"]:
        print("\nthe paper's claims:")
        print(report.format_claims(built["claims"]))
    status = report.format_status(built["summary"])
    if status:
        print("\njobs that are not ok:")
        print(status)
    print(f"\nstudy folder: {out}  (summary.csv, episodes.csv, claims.csv, figures/)")
    if args.page is not None:
        page = report.write_page(
            out, args.page, command=f"tips-gym reproduce --report {out} --page {args.page}"
        )
        print(f"results page: {page}")
    failed = [r for r in built["summary"] if r["status"] in ("failed", "missing")]
    if failed:
        print(f"{len(failed)} job(s) failed or did not finish", file=sys.stderr)
        return 1
    return 0
