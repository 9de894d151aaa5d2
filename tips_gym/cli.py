"""The ``tips-gym`` command: teach, evaluate, bench."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

__all__ = ["main"]

TEACHERS = ("expert", "non_expert")


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="tips-gym",
        description="Teach Gymnasium agents with corrective feedback in state space (TIPS).",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    teach = sub.add_parser("teach", help="teach an env with a simulated teacher; writes a run")
    teach.add_argument("env_id", nargs="?", help="a Gymnasium id with a preset, e.g. CartPole-v1")
    teach.add_argument(
        "--teacher",
        choices=TEACHERS,
        default=None,
        help="the simulated teacher's noise preset (default: non_expert)",
    )
    teach.add_argument(
        "--episodes",
        type=int,
        default=None,
        help="teaching episodes (default 10; with --resume: the new total)",
    )
    teach.add_argument(
        "--seed", type=int, default=None, help="seed of env, wrapper and teacher (default 0)"
    )
    teach.add_argument("--out", help="run folder (default runs/<env>-<teacher>-seed<seed>)")
    teach.add_argument("--resume", metavar="RUN", help="continue the run in folder RUN")
    teach.add_argument(
        "--eval-episodes",
        type=int,
        default=None,
        help="evaluate the policy alone this many episodes after each episode",
    )
    teach.add_argument("--quiet", action="store_true", help="no progress bars")

    evaluate = sub.add_parser("evaluate", help="run a taught policy alone and report its return")
    evaluate.add_argument("run", metavar="RUN_OR_CHECKPOINT")
    evaluate.add_argument("--episodes", type=int, default=10)
    evaluate.add_argument(
        "--seed",
        type=int,
        default=10_000,
        help="seed of the first evaluation episode (default 10000)",
    )

    bench = sub.add_parser("bench", help="measure the wrapper's own time per step")
    bench.add_argument("--out", default="bench.json", help="JSON file (default bench.json)")
    bench.add_argument("--steps", type=int, default=2000, help="steps per configuration")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit status (0 ok, 2 bad input, 130 interrupted)."""
    parser = _parser()
    args = parser.parse_args(argv)
    _single_thread()
    try:
        if args.command == "teach":
            return _teach(parser, args)
        if args.command == "evaluate":
            return _evaluate(args)
        return _bench(args)
    except KeyboardInterrupt:
        print("tips-gym: interrupted", file=sys.stderr)
        return 130
    except (ValueError, TypeError, OSError) as exc:
        print(f"tips-gym: error: {exc}", file=sys.stderr)
        return 2


def _teach(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    from tips_gym import runs

    if args.resume:
        given = [
            name
            for name in ("env_id", "out", "teacher", "seed", "eval_episodes")
            if getattr(args, name) is not None
        ]
        if given:
            flags = ", ".join(
                "ENV_ID" if n == "env_id" else "--" + n.replace("_", "-") for n in given
            )
            parser.error(f"--resume RUN keeps the run's own settings; drop {flags}")
        run = runs.resume(args.resume, episodes=args.episodes, quiet=args.quiet)
    else:
        if not args.env_id:
            parser.error("teach needs ENV_ID (or --resume RUN)")
        run = runs.teach(
            args.env_id,
            teacher=args.teacher or "non_expert",
            episodes=10 if args.episodes is None else args.episodes,
            seed=0 if args.seed is None else args.seed,
            out=args.out,
            eval_episodes=args.eval_episodes or 0,
            quiet=args.quiet,
        )
    print(f"run folder: {run}")
    return 0


def _evaluate(args: argparse.Namespace) -> int:
    from tips_gym import runs

    result = runs.evaluate(args.run, episodes=args.episodes, seed=args.seed)
    low, high = result["return_range"]
    print(
        f"{result['env_id']} after {result['teaching_episodes']} teaching episodes, "
        f"{args.episodes} evaluation episodes:\n"
        f"  return {result['return_mean']:.1f} ± {result['return_std']:.1f} (mean ± std)\n"
        f"  normalised return {result['normalised_return']:.3f} (range {low:g} to {high:g})"
    )
    return 0


def _bench(args: argparse.Namespace) -> int:
    from tips_gym import bench

    result = bench.run_benchmark(steps=args.steps, out=args.out)
    print(bench.format_table(result))
    print(f"written to {args.out}")
    return 0


def _single_thread() -> None:
    """Run torch on one thread: the networks are small, and more threads only contend."""
    import torch

    torch.set_num_threads(1)


if __name__ == "__main__":
    raise SystemExit(main())
