"""``tips-gym reproduce --suite competence``: TIPS against D-COACH across competences."""

from __future__ import annotations

import os
import shlex
import shutil
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from tips_gym.cli.report_folder import given, report_folder
from tips_gym.core.folder_lock import folder_lock
from tips_gym.study import competence_sweep as sweep
from tips_gym.study import suite
from tips_gym.study.competence_page import BEGIN, END, results_section, write_section
from tips_gym.study.reproduce import parse_list

__all__ = ["add_arguments", "check_paper_arguments", "main"]

#: Options of the other suites that the competence sweep has no use for.
_OTHERS = ("teacher", "teacher_models", "methods", "backend", "address", "characters",
           "reaction_times", "paces")  # fmt: skip
#: Options that choose what runs (refused with ``--report``).
_RUNNING = ("envs", "seeds", "workers", "out", "competences")


def add_arguments(parser: Any) -> None:
    """Add the competence sweep's ``--competences`` and ``--data`` to ``reproduce``."""
    parser.add_argument(
        "--competences", nargs="+", metavar="C",
        help="with --suite competence: the action interface's competences in [0, 1], comma- "
        f"or space-separated (default: {','.join(f'{c:g}' for c in sweep.COMPETENCES)})",
    )  # fmt: skip
    parser.add_argument(
        "--data", metavar="DIR", default=None,
        help="with --suite competence: also write competence.csv and competence.png into DIR "
        "(e.g. docs/data/results) and copy what they are built from to DIR/competence",
    )  # fmt: skip


def check_paper_arguments(args: Any) -> None:
    """Refuse the competence sweep's options in the other suites."""
    for name in ("competences", "data"):
        if getattr(args, name) is not None:
            raise ValueError(f"--{name} is for --suite competence")


def main(args: Any, argv: Sequence[str] | None = None) -> int:
    """Run (or with ``--report`` rebuild) the sweep; 0 ok, 1 a job failed."""
    other = given(args, _OTHERS)
    if other:
        raise ValueError(
            f"--suite competence has its own methods, teachers and backend; drop {', '.join(other)}"
        )
    if args.page is not None:
        _check_page(args)
    out = report_folder(args, _RUNNING) if args.report is not None else _run(args, argv)
    built = sweep.build(out)
    for row in built["comparisons"]:
        crossing = f", crosses 0 at c={row['crossover']}" if row["crossover"] else ""
        print(
            f"{row['env_id']} c={row['competence']:g} {row['measure']}: TIPS "
            f"{row['tips_mean']:.3f}, D-COACH {row['dcoach_mean']:.3f}, "
            f"{row['difference']:+.3f} [{row['low']:+.3f}, {row['high']:+.3f}] n={row['n']} "
            f"{row['verdict']}{crossing}"
        )
    print(f"\nstudy folder: {out}  (competence.csv, jobs.csv, figures/{sweep.FIGURE})")
    if args.data is not None:
        _write_data(out, Path(args.data))
    if args.page is not None:
        _write_page(Path(args.data), Path(args.page))
    bad = [r for r in built["rows"] if r["status"] != "ok"]
    if bad:
        print(f"{len(bad)} job(s) failed or did not finish", file=sys.stderr)
        return 1
    return 0


def _check_page(args: Any) -> None:
    """Refuse ``--page`` without ``--data``, or a page without the results markers."""
    if args.data is None:
        raise ValueError("--page with --suite competence needs --data: the page shows that data")
    page = Path(args.page)
    text = page.read_text() if page.is_file() else ""
    if text.count(BEGIN) != 1 or text.count(END) != 1:
        raise ValueError(
            f"--page {page}: the page must exist and hold the lines {BEGIN!r} and {END!r} "
            "once each, where the sweep's results go"
        )


def _write_page(data: Path, page: Path) -> None:
    """The page's results section, from the sweep's copy in ``data``."""
    inputs = data / "competence"
    command = f"tips-gym reproduce --suite competence --report {inputs} --data {data} --page {page}"
    figure = os.path.relpath(data / sweep.FIGURE, page.parent)
    section = results_section(sweep.build(inputs), inputs, command, figure)
    write_section(page, section)
    print(f"competence page: {page}")


def _write_data(out: Path, data: Path) -> None:
    """The sweep's CSV and figure in ``data``, built from a copy of its inputs there."""
    inputs = data / "competence"
    if inputs.resolve() != out.resolve():
        suite.copy_inputs(out, inputs)
        sweep.build(inputs)
    shutil.copyfile(inputs / "competence.csv", data / "competence.csv")
    shutil.copyfile(inputs / "figures" / sweep.FIGURE, data / sweep.FIGURE)
    print(f"competence data: {data / 'competence.csv'}, {data / sweep.FIGURE} (inputs: {inputs})")


def _competences(values: Any) -> list[float]:
    try:
        return [float(c) for c in parse_list(values, ())] or list(sweep.COMPETENCES)
    except ValueError:
        raise ValueError(f"--competences must be numbers in [0, 1], got {values}") from None


def _run(args: Any, argv: Sequence[str] | None) -> Path:
    if args.out is not None and not str(args.out).strip():
        raise ValueError("--out must name a folder, got ''")
    jobs = sweep.plan(
        tasks=parse_list(args.envs, sweep.TASKS),
        competences=_competences(args.competences),
        seeds=(1 if args.quick else 10) if args.seeds is None else args.seeds,
        quick=args.quick,
    )
    out = Path(args.out or ("runs/reproduce-competence" + ("-quick" if args.quick else "")))
    workers = 1 if args.workers is None else args.workers
    cost = sum(job.cost() for job in jobs)
    print(f"{len(jobs)} jobs, projected {cost / 3600:.1f} CPU hours with {workers} worker(s)")
    with folder_lock(out, operation="reproduce"):
        sweep.run(
            jobs, out, workers=workers, progress=not args.quiet,
            command=shlex.join(["tips-gym", *(sys.argv[1:] if argv is None else argv)]),
        )  # fmt: skip
    return out
