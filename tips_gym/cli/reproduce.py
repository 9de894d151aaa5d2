"""``tips-gym reproduce``: its arguments and what it runs and prints."""

from __future__ import annotations

import shlex
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from tips_gym.cli import competence as competence_cli
from tips_gym.cli import reaction as reaction_cli
from tips_gym.cli.report_folder import report_folder
from tips_gym.cli.robots import add_arguments as add_robot_arguments
from tips_gym.cli.robots import check_paper_arguments
from tips_gym.cli.robots import main as robots_main
from tips_gym.core.folder_lock import folder_lock
from tips_gym.study import page as results_page
from tips_gym.study import report, staleness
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


#: Options of the paper's study that choose what runs (refused with ``--report``).
_RUNNING = ("envs", "methods", "teacher", "teacher_models", "seeds", "workers", "out",
            "backend", "address")  # fmt: skip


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
    parser.add_argument(
        "--teacher-models", nargs="+", metavar="MODEL",
        help="simulated teachers, comma- or space-separated: oracle (the expert's own answer) "
        "and/or fair (knows only where the state should go); a fair teacher teaches tips, "
        "dcoach and teleop-state (default: oracle)",
    )  # fmt: skip
    parser.add_argument("--seeds", type=int, default=None, help="seeds per job (default 5)")
    parser.add_argument(
        "--workers", type=int, default=None,
        help="jobs at once (default 1; on a running Ray cluster, --address or RAY_ADDRESS, its "
        "CPUs)",
    )  # fmt: skip
    parser.add_argument(
        "--out", default=None,
        help="the study folder (default runs/reproduce, with --quick runs/reproduce-quick)",
    )  # fmt: skip
    parser.add_argument("--backend", choices=BACKENDS, default=None, help="default: process")
    parser.add_argument(
        "--address", default=None,
        help="with --backend ray: a running Ray cluster (default: RAY_ADDRESS's, else start a "
        "local one)",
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
    parser.add_argument(
        "--verify", metavar="DATA", default=None,
        help="run nothing else: rerun a few jobs of the results page whose data folder is DATA "
        "(e.g. docs/data/results) and say whether its numbers still come from this code",
    )  # fmt: skip
    parser.add_argument(
        "--jobs", nargs="+", metavar="JOB", default=None,
        help=f"with --verify: the jobs to rerun (default: {' '.join(staleness.CHECKED)})",
    )  # fmt: skip
    parser.add_argument(
        "--no-shared-model-learning", dest="share_model_learning", action="store_false",
        help="every job computes its own model-learning phase, even where an earlier job "
        "computed the same one (the same numbers; each job's wall time then stands alone)",
    )  # fmt: skip
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    add_robot_arguments(parser)
    reaction_cli.add_arguments(parser)
    competence_cli.add_arguments(parser)
    return parser


def _verify(args: Any) -> int:
    """``--verify DATA``: 0 when the page matches the code, 1 when it is stale."""
    given = [
        "--" + name.replace("_", "-")
        for name in ("envs", "methods", "teacher", "teacher_models", "seeds", "workers", "out",
                     "backend", "address", "report", "page", "competences", "data")
        if getattr(args, name) is not None
    ]  # fmt: skip
    given += ["--quick"] if args.quick else []
    given += _sharing(args)
    given += ["--suite"] if args.suite != "paper" else []
    given += ["--characters"] if getattr(args, "characters", None) is not None else []
    if given:
        raise ValueError(f"--verify DATA reruns the page's own jobs; drop {', '.join(given)}")
    result = staleness.check(args.verify, jobs=args.jobs or staleness.CHECKED)
    print(result)
    return 1 if result.stale else 0


def _sharing(args: Any) -> list[str]:
    return [] if args.share_model_learning else ["--no-shared-model-learning"]


def main(args: Any, argv: Sequence[str] | None = None) -> int:
    """``tips-gym reproduce``: 0 when every job finished, 1 when one failed, 2 bad input."""
    if args.verify is not None:
        return _verify(args)
    if args.jobs is not None:
        raise ValueError("--jobs names the jobs --verify reruns; add --verify DATA")
    if args.suite == "competence":
        return competence_cli.main(args, argv)
    competence_cli.check_paper_arguments(args)
    if args.suite == "reaction":
        return reaction_cli.main(args, argv)
    reaction_cli.check_paper_arguments(args)
    if args.suite == "robots":
        return robots_main(args, argv)
    check_paper_arguments(args)
    if args.report is not None:
        out = report_folder(args, _RUNNING, more=_sharing(args))
    else:
        jobs = plan(
            envs=parse_list(args.envs, ENVS),
            methods=parse_list(args.methods, METHODS),
            seeds=5 if args.seeds is None else args.seeds,
            teacher=args.teacher or "non_expert",
            quick=args.quick,
            teacher_models=parse_list(args.teacher_models, ("oracle",)),
        )
        out = Path(args.out or ("runs/reproduce-quick" if args.quick else "runs/reproduce"))
        if not str(args.out if args.out is not None else out).strip():
            raise ValueError("--out must name a folder, got ''")
        try:
            with folder_lock(out, operation="reproduce"):  # one writer per study folder
                reproduce(
                    jobs,
                    out,
                    workers=args.workers,
                    backend=args.backend or "process",
                    progress=not args.quiet,
                    address=args.address,
                    command=shlex.join(["tips-gym", *(sys.argv[1:] if argv is None else argv)]),
                    check=False,  # the report below names the failed jobs; the status says 1
                    share_model_learning=args.share_model_learning,
                )
        except ImportError as exc:
            print(f"tips-gym: error: {exc}", file=sys.stderr)
            return 2
    built = report.build(out)
    for model in report.teacher_models(built["summary"]):
        print(f"\n{model} teachers: final normalised return (mean ± s.e. over seeds) and AUC "
              "over 20 episodes:")  # fmt: skip
        print(report.format_summary(report.of_model(built["summary"], model)))
        claims = report.of_model(built["claims"], model)
        if claims:
            print(f"\nthe paper's claims, {model} teachers:")
            print(report.format_claims(claims))
    status = report.format_status(built["summary"])
    if status:
        print("\njobs that are not ok:")
        print(status)
    print(f"\nstudy folder: {out}  (summary.csv, episodes.csv, claims.csv, figures/)")
    if args.page is not None:
        page = results_page.write_page(
            out, args.page, command=f"tips-gym reproduce --report {out} --page {args.page}"
        )
        print(f"results page: {page}")
    failed = [r for r in built["summary"] if r["status"] in ("failed", "missing")]
    if failed:
        print(f"{len(failed)} job(s) failed or did not finish", file=sys.stderr)
        return 1
    return 0
