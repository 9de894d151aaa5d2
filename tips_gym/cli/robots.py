"""``tips-gym reproduce --suite robots``: the robot validations (Fishing, laser drawing)."""

from __future__ import annotations

import math
import shlex
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from tips_gym.cli.report_folder import given, report_folder
from tips_gym.core.folder_lock import folder_lock
from tips_gym.study import robots
from tips_gym.study.reproduce import parse_list

__all__ = ["SUITES", "add_arguments", "check_paper_arguments", "main"]

SUITES = ("paper", "robots", "reaction", "competence")
#: Options of the paper's study that the robot suite has no use for.
_PAPER_ONLY = ("envs", "methods")
#: Options that choose what runs (refused with ``--report``).
_RUNNING = ("seeds", "workers", "out", "backend", "address", "characters", "teacher")


def add_arguments(parser: Any) -> None:
    """Add ``--suite`` and the robot suite's ``--characters`` to ``tips-gym reproduce``."""
    parser.add_argument(
        "--suite", choices=SUITES, default=None,
        help="paper: the comparison study (default); robots: iiwa Fishing (60 episodes) and "
        "laser drawing (80 episodes, every character) with TIPS, 3 seeds; with --quick a "
        "reduced run (1 seed, 20 episodes, characters L and S); reaction: TIPS and D-COACH "
        "on CartPole and Reacher against the teacher's reaction time, with and without "
        "credit assignment, 10 seeds; competence: TIPS (the intention's state interface) "
        "against D-COACH (its action interface) at each competence of the action "
        "interface's mental model, on CartPole, Reacher and LunarLander, 10 seeds",
    )  # fmt: skip
    parser.add_argument(
        "--characters", nargs="+", metavar="CHAR",
        help="with --suite robots: laser characters, comma- or space-separated (default: "
        f"{','.join(robots.CHARACTER_NAMES)}; 'none': Fishing only)",
    )  # fmt: skip


def check_paper_arguments(args: Any) -> None:
    """Refuse the robot suite's options in the paper's study."""
    if args.characters is not None:
        raise ValueError("--characters is for --suite robots")


def main(args: Any, argv: Sequence[str] | None = None) -> int:
    """Run (or with ``--report`` rebuild) the robot suite; 0 ok, 1 a job failed."""
    paper = given(args, _PAPER_ONLY)
    if paper:
        raise ValueError(f"--suite robots runs its own tasks; drop {', '.join(paper)}")
    if args.report is not None:
        out = report_folder(args, _RUNNING)
    else:
        out = _run(args, argv)
    built = robots.build(out)
    _print(built)
    print(f"\nstudy folder: {out}  (fishing.csv, laser.csv, *-summary.csv, figures/)")
    if args.page is not None:
        page = robots.write_page(
            out, args.page,
            command=f"tips-gym reproduce --suite robots --report {out} --page {args.page}",
        )  # fmt: skip
        print(f"robots page: {page}")
    bad = [r["name"] for r in built["results"].values() if r["status"] != "ok"]
    if bad:
        print(f"{len(bad)} job(s) failed or did not finish: {', '.join(bad)}", file=sys.stderr)
        return 1
    return 0


def _run(args: Any, argv: Sequence[str] | None) -> Path:
    if args.quick and (args.seeds is not None or args.characters is not None):
        raise ValueError("--quick chooses the seeds and characters; drop --seeds/--characters")
    characters = parse_list(args.characters, robots.CHARACTER_NAMES)
    if characters == ["none"]:
        characters = []
    jobs = robots.plan(
        seeds=robots.SEEDS if args.seeds is None else args.seeds,
        characters=characters,
        teacher=args.teacher or "non_expert",
        quick=args.quick,
    )
    out = Path(args.out or ("runs/reproduce-robots" + ("-quick" if args.quick else "")))
    if args.out is not None and not str(args.out).strip():
        raise ValueError("--out must name a folder, got ''")
    workers = 1 if args.workers is None else args.workers  # on a Ray cluster: its CPUs
    cost = sum(job.cost() for job in jobs)
    longest = max(job.cost() for job in jobs)
    print(
        f"{len(jobs)} robot jobs, projected {cost / 3600:.1f} CPU hours "
        f"(about {max(cost / workers, longest) / 3600:.1f} h with {workers} worker(s) on "
        "free cores)"
    )
    with folder_lock(out, operation="reproduce"):
        robots.run(
            jobs, out, workers=args.workers, backend=args.backend or "process",
            progress=not args.quiet, address=args.address,
            command=shlex.join(["tips-gym", *(sys.argv[1:] if argv is None else argv)]),
            share_model_learning=args.share_model_learning,
        )  # fmt: skip
    return out


def _pct(value: Any) -> str:
    ok = value is not None and not (isinstance(value, float) and math.isnan(value))
    return f"{100 * float(value):5.1f} %" if ok else "    —  "


def _print(built: dict[str, Any]) -> None:
    if built["fishing_summary"]:
        print("\nFishing: success of the policy alone (mean over seeds [95 % interval]):")
        for row in built["fishing_summary"]:
            print(
                f"  after {row['after']:>3} episodes: {_pct(row['success_mean'])} "
                f"[{_pct(row['success_low'])}, {_pct(row['success_high'])}]  "
                f"{row['seeds_at_80_percent']}/{row['seeds']} seeds at >= 80 %"
            )
        reached, seeds = robots.fishing_verdict(built)
        print(f"  {reached} of {seeds} seed(s) reach >= 80 % success")
    if built["laser_summary"]:
        print("\nLaser drawing: Hausdorff distance / height (mean over seeds [95 % interval]):")
        for row in built["laser_summary"]:
            mark = "meets 10 %" if row["meets_10_percent"] else "does not meet 10 %"
            print(
                f"  {row['character']}: {_pct(row['ratio_mean'])} "
                f"[{_pct(row['ratio_low'])}, {_pct(row['ratio_high'])}]  "
                f"{row['seeds_within_10_percent']}/{row['seeds']} seeds within 10 %  {mark}"
            )
