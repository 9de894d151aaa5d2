"""``tips-gym teachers``: what the simulated teachers know, measured (``--check``)."""

from __future__ import annotations

from typing import Any

from tips_gym.study.reproduce import parse_list
from tips_gym.study.teacher_check import CHECK_TASKS, COMPETENCES, check

__all__ = ["add_parser", "main"]


def add_parser(sub: Any) -> Any:
    """Add ``tips-gym teachers`` to the subcommands ``sub`` of the CLI's parser."""
    parser = sub.add_parser(
        "teachers",
        help="measure what the intention teachers know (--check)",
        description="With --check: run each task a few hundred steps and, on the states it "
        "visits, compare the intention teachers' answers (noise-free) with the expert's: "
        "the action interface's believed action against the expert's, the state "
        "interface's signs against sign(expert next - agent next), the action interface's "
        "against sign(a* - a), and how often each answers, per competence.",
    )
    parser.add_argument(
        "--check", action="store_true", help="measure and print the table (required)"
    )
    parser.add_argument(
        "--envs", nargs="+", metavar="ENV_ID",
        help=f"tasks, comma- or space-separated (default: {','.join(CHECK_TASKS)})",
    )  # fmt: skip
    parser.add_argument(
        "--competence", nargs="+", metavar="C",
        help="competences of the action interface (default: "
        f"{','.join(f'{c:g}' for c in COMPETENCES)})",
    )  # fmt: skip
    parser.add_argument(
        "--steps", type=int, default=200, help="steps of the run per task (default 200)"
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the run (default 0)")
    parser.add_argument("--quiet", action="store_true", help="no progress bars")
    return parser


def main(args: Any) -> int:
    """``tips-gym teachers``: 0 when measured, 2 for bad input."""
    if not args.check:
        raise ValueError("tips-gym teachers needs --check (the only action it has)")
    envs = parse_list(args.envs, list(CHECK_TASKS))
    competences = [float(c) for c in parse_list(args.competence, [f"{c:g}" for c in COMPETENCES])]
    check(envs, competences, args.steps, args.seed, progress=not args.quiet, echo=print)
    return 0
