"""``tips-gym study``: run a user study's participants and report the study."""

from __future__ import annotations

import os
import shlex
import sys
from typing import Any

__all__ = ["add_parser", "main"]

#: Exit status of a session the participant stopped (Esc): resumable.
PAUSED = 3


def add_parser(sub: Any) -> Any:
    """Add ``tips-gym study run`` and ``tips-gym study report`` to the CLI's parser."""
    parser = sub.add_parser(
        "study",
        help="run a user study from a protocol file (participants, counterbalanced "
        "conditions, NASA-TLX) and report it",
        description="A user study: `study run PROTOCOL --participant ID` walks one "
        "participant through their conditions in the teaching window; `study run PROTOCOL "
        "--simulate N` runs N simulated participants headless; `study report DIR` writes "
        "the study's page.",
    )
    verbs = parser.add_subparsers(dest="verb", required=True, metavar="VERB")
    run = verbs.add_parser("run", help="run a participant (or simulated participants)")
    run.add_argument("protocol", help="the study's protocol file (TOML)")
    who = run.add_mutually_exclusive_group(required=True)
    who.add_argument("--participant", metavar="ID", help="the participant's ID (never a name)")
    who.add_argument(
        "--simulate", type=int, metavar="N", help="run N simulated participants (S01 ... SN)"
    )
    run.add_argument("--resume", action="store_true", help="continue a stopped session")
    run.add_argument("--root", default="studies", help="folder of studies (default studies)")
    run.add_argument(
        "--workers", type=int, default=1, help="--simulate: participants at once (default 1)"
    )
    run.add_argument("--quiet", action="store_true", help="no progress bars")
    report = verbs.add_parser("report", help="write a study's report page and figures")
    report.add_argument("dir", help="the study folder (studies/<name>)")
    report.add_argument("--out", default=None, help="where the report goes (default DIR/report)")
    report.add_argument(
        "--copy-inputs",
        metavar="DEST",
        default=None,
        help="also copy the files the report reads (no checkpoints) into DEST, with the "
        "commit and machine, so that the report can be built again from DEST",
    )
    report.add_argument(
        "--include-keys",
        action="store_true",
        help="also write the participants' raw key events (keys.csv); left out by default",
    )
    return parser


def main(args: Any) -> int:
    """``tips-gym study``: 0 done, 2 bad input, 3 a participant stopped (resumable)."""
    if args.verb == "report":
        from tips_gym.study import user_report

        built = user_report.build(args.dir, args.out, include_keys=args.include_keys)
        if args.copy_inputs is not None:
            command = shlex.join(["tips-gym", *sys.argv[1:]])
            copied = user_report.copy_inputs(args.dir, args.copy_inputs, command)
            print(f"copied {len(copied)} input files into {args.copy_inputs}")
        print(
            f"{built['participants']} participants, {built['incomplete']} incomplete blocks; "
            f"report: {built['page']}"
        )
        return 0
    from tips_gym.study import session

    if args.simulate is not None:
        folders = session.simulate(
            args.protocol, args.simulate, root=args.root, resume=args.resume,
            workers=args.workers, quiet=args.quiet,
        )  # fmt: skip
        print(f"{len(folders)} simulated participants in {folders[0].parent}")
        return 0
    _check_display()
    try:
        folder = session.run_participant(
            args.protocol, args.participant, root=args.root, resume=args.resume,
            quiet=args.quiet,
        )  # fmt: skip
    except session.Paused as stop:
        print(
            f"tips-gym: the session stopped ({stop}); everything so far is kept. Continue "
            f"with `tips-gym study run {args.protocol} --participant {args.participant} "
            f"--root {args.root} --resume`",
            file=sys.stderr,
        )
        return PAUSED
    print(f"participant folder: {folder}")
    return 0


def _check_display() -> None:
    from tips_gym.runs.person import has_display

    if has_display() or os.environ.get("SDL_VIDEODRIVER") in ("dummy", "offscreen"):
        return
    raise ValueError(
        "a participant's session needs a display, and none is set (DISPLAY or "
        "WAYLAND_DISPLAY); run on a desktop or under `xvfb-run`, or --simulate participants"
    )
