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
    run.add_argument(
        "--ui",
        choices=("window", "web"),
        default="window",
        help="--participant: where the session is shown, a pygame window (default) or one "
        "web page served by this command for the whole session (prints its URL; needs the "
        "web extra: pip install tips_gym[web])",
    )
    run.add_argument(
        "--host",
        default="127.0.0.1",
        help="with --ui web: the address to listen on (default 127.0.0.1, this machine "
        "only; another one is reachable from the network, see docs/web.md)",
    )
    run.add_argument(
        "--port", type=int, default=0, help="with --ui web: the port (default 0: a free one)"
    )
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

    _check_ui(args)
    if args.simulate is not None:
        folders = session.simulate(
            args.protocol, args.simulate, root=args.root, resume=args.resume,
            workers=args.workers, quiet=args.quiet,
        )  # fmt: skip
        print(f"{len(folders)} simulated participants in {folders[0].parent}")
        return 0
    if args.ui == "web":
        return _participant_web(args)
    _check_display()
    return _participant(args)


def _participant(args: Any, **shown: Any) -> int:
    """Run the participant's session (``shown``: where it is shown); its exit status."""
    from tips_gym.study import session

    try:
        folder = session.run_participant(
            args.protocol, args.participant, root=args.root, resume=args.resume,
            quiet=args.quiet, **shown,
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


def _check_ui(args: Any) -> None:
    """Refuse ``--ui web`` for simulated participants, ``--host``/``--port`` without it."""
    if args.ui == "web" and args.simulate is not None:
        raise ValueError("--ui web shows a person's session; simulated participants have none")
    if args.ui != "web" and (args.host != "127.0.0.1" or args.port != 0):
        raise ValueError("--host and --port are for --ui web (the page the session is shown in)")


def _participant_web(args: Any) -> int:
    """The participant's session in one web page, served for the whole session."""
    try:
        from tips_gym.runs.web.display import WebDisplay
    except ImportError as exc:
        raise ValueError(
            f"--ui web needs the web extra ({exc.name} is missing): pip install 'tips_gym[web]'"
        ) from None
    from tips_gym.study.protocol import load
    from tips_gym.study.session import check_start

    protocol = load(args.protocol)  # refusals come before the page is served
    check_start(protocol, args.root, args.participant, resume=args.resume, simulated=False)
    if protocol.device != "keyboard":
        raise ValueError(
            f"--ui web takes the page's keys: the protocol's [window] input must be keyboard "
            f"(a gamepad at the browser presses keys through the page), got {protocol.device!r}"
        )
    display = WebDisplay(host=args.host, port=args.port, title=f"tips_gym: {protocol.name}")
    with display:
        return _participant(args, display=display, window_options=display.window_options())


def _check_display() -> None:
    from tips_gym.runs.person import has_display

    if has_display() or os.environ.get("SDL_VIDEODRIVER") in ("dummy", "offscreen"):
        return
    raise ValueError(
        "a participant's session needs a display, and none is set (DISPLAY or "
        "WAYLAND_DISPLAY); run on a desktop or under `xvfb-run`, or --simulate participants"
    )
