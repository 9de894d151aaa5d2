"""``tips-gym reproduce --suite reaction``: learning against a teacher's reaction time."""

from __future__ import annotations

import shlex
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from tips_gym.cli.report_folder import given, report_folder
from tips_gym.core.folder_lock import folder_lock
from tips_gym.study import reaction
from tips_gym.study.reproduce import parse_list

__all__ = ["add_arguments", "check_paper_arguments", "main"]

#: Options of the paper's study that the reaction suite has no use for.
_PAPER_ONLY = ("teacher", "teacher_models", "backend", "address", "characters")
#: Options that choose what runs (refused with ``--report``).
_RUNNING = ("envs", "methods", "seeds", "workers", "out", "reaction_times", "paces")


def add_arguments(parser: Any) -> None:
    """Add the reaction suite's ``--reaction-times`` and ``--paces`` to ``reproduce``."""
    parser.add_argument(
        "--reaction-times", nargs="+", metavar="SECONDS",
        help="with --suite reaction: the teacher's mean reaction times in seconds, comma- or "
        f"space-separated (default: {','.join(map(str, reaction.REACTION_TIMES))}; the spread "
        "is a quarter of the mean)",
    )  # fmt: skip
    parser.add_argument(
        "--paces", nargs="+", metavar="PACE",
        help="with --suite reaction: people (the task's pace for people) and/or control (its "
        "control rate); default both",
    )  # fmt: skip


def check_paper_arguments(args: Any) -> None:
    """Refuse the reaction suite's options in the other suites."""
    for name in ("reaction_times", "paces"):
        if getattr(args, name) is not None:
            raise ValueError(f"--{name.replace('_', '-')} is for --suite reaction")


def main(args: Any, argv: Sequence[str] | None = None) -> int:
    """Run (or with ``--report`` rebuild) the reaction suite; 0 ok, 1 a job failed."""
    other = given(args, _PAPER_ONLY)
    if other:
        raise ValueError(
            f"--suite reaction has its own teacher and backend; drop {', '.join(other)}"
        )
    if args.report is not None:
        out = report_folder(args, _RUNNING)
    else:
        out = _run(args, argv)
    built = reaction.build(out)
    for row in built["comparisons"]:
        if row["measure"] == "auc_20":
            kept = "" if row["kept"] is None else f", kept {100 * row['kept']:.0f} %"
            ms = 1000 * row["reaction_time"]
            print(
                f"{row['env_id']} {row['method']} {row['pace']} {ms:.0f} ms "
                f"{row['comparison']}: {row['a_mean']:.3f} -> {row['b_mean']:.3f}, "
                f"{row['difference']:+.3f} [{row['low']:+.3f}, {row['high']:+.3f}] "
                f"n={row['n']}{kept}"
            )
    print(f"\nstudy folder: {out}  (reaction.csv, summary.csv, comparisons.csv, figures/)")
    if args.page is not None:
        data = Path(args.page).parent / "data" / "reaction"
        if data.resolve() != out.resolve():
            reaction.copy_inputs(out, data)  # the page is built from what it keeps
        page = reaction.write_page(
            data, args.page,
            command=f"tips-gym reproduce --suite reaction --report {data} --page {args.page}",
        )  # fmt: skip
        print(f"reaction-time page: {page} (its data: {data})")
    bad = [r for r in built["rows"] if r["status"] != "ok"]
    if bad:
        print(f"{len(bad)} job(s) failed or did not finish", file=sys.stderr)
        return 1
    return 0


def _run(args: Any, argv: Sequence[str] | None) -> Path:
    try:
        times = [float(t) for t in parse_list(args.reaction_times, ())] or list(
            reaction.REACTION_TIMES
        )
    except ValueError:
        raise ValueError(
            f"--reaction-times must be numbers of seconds, got {args.reaction_times}"
        ) from None
    jobs = reaction.plan(
        tasks=parse_list(args.envs, reaction.TASKS),
        methods=parse_list(args.methods, reaction.METHODS),
        reaction_times=times,
        paces=parse_list(args.paces, reaction.PACES),
        seeds=10 if args.seeds is None else args.seeds,
        quick=args.quick,
    )
    out = Path(args.out or ("runs/reproduce-reaction" + ("-quick" if args.quick else "")))
    if args.out is not None and not str(args.out).strip():
        raise ValueError("--out must name a folder, got ''")
    workers = 1 if args.workers is None else args.workers
    cost = sum(job.cost() for job in jobs)
    print(f"{len(jobs)} jobs, projected {cost / 3600:.1f} CPU hours with {workers} worker(s)")
    with folder_lock(out, operation="reproduce"):
        reaction.run(
            jobs, out, workers=workers, progress=not args.quiet,
            command=shlex.join(["tips-gym", *(sys.argv[1:] if argv is None else argv)]),
        )  # fmt: skip
    return out
