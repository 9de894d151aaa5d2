"""The ``tips-gym`` command: teach, replay, evaluate, plot, export, imitate, bench, ..."""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from typing import Any

__all__ = ["main"]

TEACHERS = ("expert", "non_expert")
FEEDBACK = ("keyboard", "gamepad", "teacher")
PRESET_HELP = (
    "module:function that registers the env's preset or returns one (a task of your own); "
    "a run records it as provenance only: commands that read the run need the same --preset"
)


def _parser() -> argparse.ArgumentParser:
    from tips_gym.core.version import __version__
    from tips_gym.methods import registry as methods

    parser = argparse.ArgumentParser(
        prog="tips-gym",
        description="Teach Gymnasium agents with corrective feedback in state space (TIPS).",
    )
    parser.add_argument("--version", action="version", version=f"tips-gym {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    teach = sub.add_parser(
        "teach",
        help="teach an env (keyboard, gamepad or simulated teacher); writes a run",
        description="Teach a policy on ENV_ID with the environment's preset, from a person at "
        "the keyboard or gamepad in a window or from a simulated teacher. Writes a run folder "
        "(config.json, metrics.csv, feedback.jsonl, checkpoint.pt after every episode, "
        "learning_curve.png); --resume RUN continues one.",
    )
    teach.add_argument("env_id", nargs="?", help="a Gymnasium id with a preset, e.g. CartPole-v1")
    teach.add_argument(
        "--feedback",
        choices=FEEDBACK,
        default=None,
        help="who gives feedback: keyboard or gamepad in a window, or a simulated teacher "
        "(default: keyboard when a display exists and no --teacher is named, else teacher)",
    )
    teach.add_argument(
        "--method",
        choices=tuple(methods.names()),
        default=None,
        help="tips (feedback in state space, default), dcoach (feedback in action space), "
        "teleop-action (the demonstrator commands the action) or teleop-state (it commands "
        "the change of state, the model picks the action; nothing is learnt)",
    )
    teach.add_argument(
        "--teacher",
        choices=TEACHERS,
        default=None,
        help="the simulated teacher's noise preset (default: non_expert)",
    )
    teach.add_argument(
        "--teacher-model",
        choices=("oracle", "fair", "intention"),
        default=None,
        help="the simulated teacher: oracle (the expert's own answer, default), fair "
        "(knows only where the state should go, as a person does) or intention (one "
        "intention, a state and an action interface; see --competence)",
    )
    teach.add_argument(
        "--competence",
        type=float,
        default=None,
        metavar="C",
        help="with --teacher-model intention: the action interface's model, 0 (naive) to "
        "1 (the exact inverse of the dynamics; default)",
    )
    teach.add_argument(
        "--reaction-time",
        metavar="MEAN[,SPREAD]",
        default=None,
        help="the simulated teacher answers like a person, this many seconds late (mean and "
        "standard deviation, e.g. 0.3,0.075; default: at once); it watches at --fps, "
        "default the task's pace for people",
    )
    teach.add_argument(
        "--no-credit-assignment",
        action="store_true",
        help="every signal labels the step it arrives at, however late (default: credited "
        "to the steps it answers, for sources with a reaction time)",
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
    teach.add_argument(
        "--labels",
        type=float,
        default=None,
        metavar="SHARE",
        help="check this share (0 < SHARE <= 1) of the feedback steps for label quality "
        "through the task's exact look-ahead; per episode in labels.csv and, in a window, "
        "behind Tab (TIPS; a simulated teacher or a person's keys)",
    )
    teach.add_argument("--preset", metavar="MODULE:FUNCTION", help=PRESET_HELP)
    teach.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="a wrapper setting replacing the preset's, e.g. batch_size=16 or "
        "fdm_hidden=[64,64] (VALUE as JSON, else as text); repeat for more",
    )
    teach.add_argument(
        "--config",
        metavar="FILE",
        help="teach again as a run's config.json (or run folder) records it; ENV_ID, "
        "other flags and --set change it",
    )
    teach.add_argument(
        "--tensorboard",
        metavar="DIR",
        help="also write each episode's metrics as TensorBoard scalars into DIR "
        "(needs the tensorboard package)",
    )
    window = teach.add_argument_group("teaching window (--feedback keyboard or gamepad)")
    window.add_argument(
        "--fps",
        type=float,
        default=None,
        help="steps per second at the start (default: the task's pace for people, e.g. "
        "CartPole 10; - and = change it in the window)",
    )
    window.add_argument(
        "--practice",
        type=int,
        default=0,
        metavar="N",
        help="N practice episodes after model learning: the feedback acts, nothing of them "
        "is recorded or learnt (default 0)",
    )
    window.add_argument(
        "--countdown",
        type=float,
        default=3.0,
        help="seconds of countdown before each episode (default 3)",
    )
    window.add_argument("--no-countdown", action="store_true", help="start every episode at once")
    window.add_argument(
        "--keys",
        default=None,
        metavar="SPEC",
        help="remap keys: 'name=minus_key,plus_key;...' with pygame key names",
    )
    window.add_argument(
        "--hold-key",
        default=None,
        metavar="KEY",
        help="with --feedback keyboard (tips): a key that asks to keep the state where it is "
        "(HOLD), e.g. return",
    )
    window.add_argument(
        "--window-size", default="960x560", metavar="WxH", help="window size (default 960x560)"
    )
    window.add_argument(
        "--ui",
        choices=("window", "web"),
        default="window",
        help="where the person teaches: a pygame window (default) or a web page served "
        "by this command (prints its URL; needs the web extra: pip install tips_gym[web])",
    )
    window.add_argument(
        "--host",
        default="127.0.0.1",
        help="with --ui web: the address to listen on (default 127.0.0.1, this machine "
        "only; another one is reachable from the network, see docs/web.md)",
    )
    window.add_argument(
        "--port", type=int, default=0, help="with --ui web: the port (default 0: a free one)"
    )

    replay = sub.add_parser(
        "replay",
        help="re-teach a run headless from its feedback log and compare its metrics",
        description="Teach the run in RUN again, headless, from its feedback log "
        "(feedback.jsonl), with its environment, preset and seed, then compare every column "
        "of metrics.csv but the wall time. Exit status 0 when all match, 1 when some differ.",
    )
    replay.add_argument("run", metavar="RUN", help="the run folder to replay")
    replay.add_argument("--out", help="the replay's run folder (default RUN-replay)")
    replay.add_argument("--quiet", action="store_true", help="no progress bars")
    replay.add_argument("--preset", metavar="MODULE:FUNCTION", help=PRESET_HELP)

    evaluate = sub.add_parser(
        "evaluate",
        help="run a taught policy alone and report its return",
        description="Run the learnt policy of a run (or of a checkpoint.pt) on its own: no "
        "feedback, no learning, no change to the run. Prints the return (mean ± std) and the "
        "normalised return with the task's return range.",
    )
    evaluate.add_argument(
        "run", metavar="RUN_OR_CHECKPOINT", help="a run folder or the path of a checkpoint.pt"
    )
    evaluate.add_argument(
        "--episodes", type=int, default=10, help="evaluation episodes (default 10)"
    )
    evaluate.add_argument(
        "--seed",
        type=int,
        default=10_000,
        help="seed of the first evaluation episode (default 10000)",
    )
    evaluate.add_argument("--preset", metavar="MODULE:FUNCTION", help=PRESET_HELP)

    plot = sub.add_parser(
        "plot",
        help="draw runs side by side: learning curves banded over seeds, feedback rate, "
        "model error, and a table",
        description="Draw the runs side by side: runs that differ only in their seed form one "
        "group, drawn as its mean with a band of one standard deviation: the return per "
        "episode (and the policy alone where the runs evaluated it), the feedback rate and "
        "the forward model's error in units of e. Writes the figure, the table beside it "
        "(same name, .csv) and prints the table.",
    )
    plot.add_argument("runs", nargs="+", metavar="RUN", help="run folders")
    plot.add_argument(
        "--out",
        default="compare.png",
        help="the figure, its format by the suffix (.png, .svg, .pdf; default compare.png); "
        "the table is written beside it as .csv",
    )

    export = sub.add_parser(
        "export",
        help="write a run's policy as TorchScript or ONNX (--policy), or its recorded "
        "episodes as a Minari dataset (--minari)",
        description="Write the learnt policy of RUN as one self-contained module (--policy "
        "FILE: .pt for TorchScript, .onnx for ONNX), and/or the episodes the run recorded "
        "(RUN/demonstrations/) as the Minari dataset NAME under --dir, with the env's spec "
        "and the task's return range, so that minari.load_dataset and the BC and GAIL "
        "baselines read it.",
    )
    export.add_argument("run", metavar="RUN", help="the run folder")
    export.add_argument("--minari", metavar="NAME", help="dataset id: [namespace/]name-v<version>")
    export.add_argument(
        "--policy",
        metavar="FILE",
        help="write the policy (input standardisation and action decoding inside) to FILE: "
        ".pt for TorchScript, .onnx for ONNX (needs the onnx package)",
    )
    export.add_argument("--preset", metavar="MODULE:FUNCTION", help=PRESET_HELP)
    export.add_argument(
        "--force",
        action="store_true",
        help="replace an existing --policy FILE (never a file inside a run folder)",
    )
    export.add_argument(
        "--dir", default=None, help="datasets folder (default MINARI_DATASETS_PATH or ~/.minari)"
    )
    export.add_argument(
        "--successful-only",
        action="store_true",
        help="only episodes whose normalised return is at least 0.4",
    )

    imitate = sub.add_parser(
        "imitate",
        help="train behavioural cloning or GAIL on a Minari dataset's successful episodes",
        description="Train behavioural cloning (default) or GAIL on the episodes of a Minari "
        "dataset whose normalised return reaches --success-threshold, evaluate the policy "
        "alone and write DIR/result.json, the policy and the training log. GAIL needs the "
        "extra 'baselines' (pip install 'tips_gym[baselines]').",
    )
    imitate.add_argument("dataset", metavar="DATASET", help="a Minari dataset id or folder")
    imitate.add_argument("--env", required=True, metavar="ENV_ID", help="the task (a preset)")
    imitate.add_argument(
        "--method", choices=("bc", "gail"), default="bc", help="the learner (default bc)"
    )
    imitate.add_argument("--out", required=True, help="the output folder (must be new)")
    imitate.add_argument(
        "--seed", type=int, default=0, help="seed of training and evaluation (default 0)"
    )
    imitate.add_argument(
        "--dir", default=None, help="datasets folder (default MINARI_DATASETS_PATH or ~/.minari)"
    )
    imitate.add_argument(
        "--success-threshold",
        type=float,
        default=0.4,
        help="episodes below this normalised return are left out (default 0.4)",
    )
    imitate.add_argument(
        "--timesteps", type=int, default=None, help="GAIL: PPO steps (default: per task)"
    )
    imitate.add_argument(
        "--eval-episodes", type=int, default=10, help="evaluation episodes (default 10)"
    )
    imitate.add_argument("--quiet", action="store_true", help="no progress bars")
    imitate.add_argument(
        "--tensorboard",
        metavar="DIR",
        help="GAIL: also write PPO's and the discriminator's scalars into a subfolder of DIR",
    )

    bench = sub.add_parser(
        "bench",
        help="measure the wrapper's own time per step",
        description="Measure the time TIPSWrapper.step spends beyond the inner environment's "
        "step, with and without feedback, for several numbers of action candidates; with "
        "--selection the action selectors on a known model, with --envs the environments' "
        "own step time, with --robot a robot teaching step against the reference "
        "look-ahead. Prints a table and writes JSON.",
    )
    bench.add_argument("--out", default="bench.json", help="JSON file (default bench.json)")
    bench.add_argument(
        "--steps", type=int, default=None, help="steps per configuration (default 2000)"
    )
    bench.add_argument(
        "--envs",
        nargs="+",
        metavar="ENV_ID",
        help="time these environments' own steps instead, without rendering "
        "(default out: bench-envs.json; --steps default 300)",
    )
    bench.add_argument(
        "--selection",
        action="store_true",
        help="benchmark the action selectors on a known model instead "
        "(default out: bench-selection.json)",
    )
    bench.add_argument(
        "--labels",
        action="store_true",
        help="measure label quality on every preset task (or --envs): how often the FDM "
        "chooses what the true dynamics would on the states teaching visits, its error, "
        "and TIPS's and D-COACH's labels against the expert's action (default out: "
        "bench-labels.json)",
    )
    bench.add_argument(
        "--quick",
        action="store_true",
        help="with --labels: one short episode per task with a short model-learning phase",
    )
    bench.add_argument(
        "--tolerance",
        type=float,
        default=0.1,
        help="with --labels: agreement tolerance as a share of |h*e| (default 0.1)",
    )
    bench.add_argument(
        "--seed", type=int, default=0, help="with --labels: seed of every run (default 0)"
    )
    bench.add_argument(
        "--robot",
        action="store_true",
        help="time a Fishing teaching step with the simulated teacher, the look-ahead as it "
        "is against copying all of MjData at every step (default out: bench-robot.json; "
        "--steps default 300)",
    )
    bench.add_argument(
        "--suite",
        choices=("anyenv",),
        default=None,
        help="anyenv: teach the environments without a preset with TIPS's defaults and "
        "each one's feedback rule, and score the policy against the rule as a controller "
        "(writes runs.csv and summary.csv into --data; with --page, the table)",
    )
    bench.add_argument(
        "--seeds", type=int, default=5, help="with --suite: seeds per environment (default 5)"
    )
    bench.add_argument(
        "--episodes", type=int, default=20, help="with --suite: teaching episodes (default 20)"
    )
    bench.add_argument(
        "--workers", type=int, default=1, help="with --suite: runs at once (default 1)"
    )
    bench.add_argument(
        "--data", default="docs/data/anyenv", help="with --suite: where the tables go"
    )
    bench.add_argument(
        "--page", default=None, help="with --suite: also write the table into this page"
    )
    bench.add_argument(
        "--figure", default=None, help="with --suite: also draw the scores into this PNG"
    )
    bench.add_argument(
        "--error-scale",
        type=float,
        default=None,
        help="with --suite: e as this multiple of one step's rms change (default: chosen "
        "per seed between 1x and 3x by the teaching episodes' returns)",
    )
    bench.add_argument(
        "--settings",
        default=None,
        metavar="JSON",
        help="with --suite or --labels: wrapper settings replacing the defaults (the "
        "presets' with --labels), e.g. "
        "'{\"policy_hidden\": [64, 64]}'",
    )
    bench.add_argument(
        "--problems",
        type=int,
        default=50,
        help="with --selection: problems per action dimension (default 50)",
    )
    from tips_gym.cli.reproduce import add_parser as add_reproduce

    add_reproduce(sub)
    from tips_gym.cli.options import add_parser as add_options

    add_options(sub)
    from tips_gym.cli.user_study import add_parser as add_study

    add_study(sub)
    from tips_gym.cli.teachers import add_parser as add_teachers

    add_teachers(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit status.

    0 ok, 1 a replay that differs from its run, 2 bad input, 130 interrupted.
    """
    parser = _parser()
    args = parser.parse_args(argv)
    if args.command == "export" and not (args.minari or args.policy):
        parser.error("export needs --policy FILE, --minari NAME or both")
    if args.command == "imitate" and args.tensorboard and args.method != "gail":
        parser.error("imitate --tensorboard is for --method gail (BC writes training.csv)")
    _single_thread()
    try:
        _load_preset(args)
        if args.command == "teach":
            return _teach(parser, args)
        if args.command == "replay":
            return _replay(args)
        if args.command == "evaluate":
            return _evaluate(args)
        if args.command == "export":
            return _export(args)
        if args.command == "plot":
            return _plot(args)
        if args.command == "imitate":
            return _imitate(args)
        if args.command == "reproduce":
            from tips_gym.cli.reproduce import main as reproduce

            return reproduce(args, sys.argv[1:] if argv is None else list(argv))
        if args.command == "options":
            from tips_gym.cli.options import main as options

            return options(args, sys.argv[1:] if argv is None else list(argv))
        if args.command == "study":
            from tips_gym.cli.user_study import main as user_study

            return user_study(args)
        if args.command == "teachers":
            from tips_gym.cli.teachers import main as teachers

            return teachers(args)
        return _bench(args)
    except KeyboardInterrupt:
        print("tips-gym: interrupted", file=sys.stderr)
        return 130
    except (ValueError, TypeError, OSError, ImportError) as exc:
        print(f"tips-gym: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except Exception as exc:
        import gymnasium

        if not isinstance(exc, gymnasium.error.Error):
            raise
        print(f"tips-gym: error: {_one_line(exc)}", file=sys.stderr)  # an unknown env id, ...
        return 2


def _teacher_model(parser: argparse.ArgumentParser, model: str, competence: Any) -> str:
    """The teacher model with ``--competence`` folded in: ``intention-<c>``."""
    from tips_gym.tasks.intention import INTENTION, competence_of, intention_model

    if competence is not None and competence_of(model) is None:
        parser.error("--competence is for --teacher-model intention")
    if model == INTENTION or competence is not None:
        if competence is not None and not 0.0 <= competence <= 1.0:
            parser.error(f"--competence must be in [0, 1], got {competence}")
        return intention_model(1.0 if competence is None else float(competence))
    return model


def _one_line(exc: BaseException) -> str:
    """An error's message on one line (messages of other libraries can hold several)."""
    return " ".join(str(exc).split()) or type(exc).__name__


def _teach(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    from tips_gym import runs
    from tips_gym.cli.settings import rerun_arguments

    base: dict[str, Any] = {} if args.resume else rerun_arguments(parser, args)  # --config, --set
    recorded = "teacher" in base and args.feedback is None and args.teacher is None
    mode = "teacher" if recorded else _feedback_mode(parser, args)
    if args.resume:
        given = [
            name
            for name in (
                "env_id",
                "out",
                "teacher",
                "teacher_model",
                "competence",
                "seed",
                "eval_episodes",
                "method",
                "labels",
                "set",
                "config",
            )
            if getattr(args, name) is not None
        ]
        if given:
            flags = ", ".join(
                "ENV_ID" if n == "env_id" else "--" + n.replace("_", "-") for n in given
            )
            parser.error(f"--resume RUN keeps the run's own settings; drop {flags}")
        if args.practice:
            parser.error("--practice is for a new run (practice before its first episode)")
        saved = _run_config(args.resume)
        from tips_gym.runs.evaluation import check_preset

        check_preset(saved, args.resume)  # before a window is opened for its task
        source, window = _person(args, saved["env_id"], mode, saved.get("method", "tips"))
        run = runs.resume(
            args.resume,
            episodes=args.episodes,
            feedback=source,
            window=window,
            quiet=args.quiet,
            tensorboard=args.tensorboard,
        )
    else:
        env_id = args.env_id or base.get("env_id")
        if not env_id:
            parser.error("teach needs ENV_ID (or --resume RUN, or --config FILE)")
        method = args.method or base.get("method", "tips")
        source, window = _person(args, env_id, mode, method)
        named: dict[str, Any] = {
            key: getattr(args, key)
            for key in ("episodes", "seed", "eval_episodes", "teacher_model")
            if getattr(args, key) is not None
        }
        chosen: dict[str, Any] = {
            "episodes": 10, "seed": 0, "eval_episodes": 0, "teacher_model": "oracle",
        }  # fmt: skip
        chosen.update({k: base[k] for k in chosen if k in base}, **named)
        chosen["teacher_model"] = _teacher_model(parser, chosen["teacher_model"], args.competence)
        teacher = args.teacher or base.get("teacher", "non_expert")
        run = runs.teach(
            env_id,
            teacher=mode if source is not None else _teacher_noise(args, teacher),
            out=args.out,
            feedback=source,
            window=window,
            method=method,
            quiet=args.quiet,
            overrides=_credit(base.get("overrides"), args.no_credit_assignment),
            preset=args.preset,
            tensorboard=args.tensorboard,
            practice=args.practice,
            label_share=args.labels,
            **chosen,
        )
    if window is not None:
        _report_window(window.summary())
    print(f"run folder: {run}")
    return 0


def _credit(overrides: Any, off: bool) -> Any:
    """The run's overrides, with ``credit_assignment`` off for ``--no-credit-assignment``."""
    return {**(overrides or {}), "credit_assignment": False} if off else overrides


def _teacher_noise(args: argparse.Namespace, name: Any) -> Any:
    """The simulated teacher's noise ``name``; with ``--reaction-time``, one that is late.

    ``name`` is a preset's or a run's own (``--config``).

    Raises:
        ValueError: A ``--reaction-time`` that is not ``MEAN`` or ``MEAN,SPREAD`` seconds.

    """
    if args.reaction_time is None:
        return name
    import dataclasses

    from tips_gym.feedback.teachers import resolve_noise

    parts = args.reaction_time.split(",")
    try:
        if len(parts) > 2:
            raise ValueError
        mean, spread = float(parts[0]), float(parts[1]) if len(parts) == 2 else 0.0
        return dataclasses.replace(
            resolve_noise(name),
            reaction_time=mean,
            reaction_spread=spread,
            step_seconds=None if args.fps is None else 1.0 / args.fps,
        )
    except ValueError as exc:
        detail = f" ({exc})" if str(exc) else ""
        raise ValueError(
            f"--reaction-time must be MEAN or MEAN,SPREAD in seconds (numbers >= 0, e.g. "
            f"0.3,0.075), got {args.reaction_time!r}{detail}"
        ) from None


def _feedback_mode(parser: argparse.ArgumentParser, args: argparse.Namespace) -> str:
    """keyboard, gamepad or teacher, from the flags and whether a display exists."""
    if args.feedback in ("keyboard", "gamepad") and args.teacher is not None:
        parser.error(
            f"--teacher names a simulated teacher; drop it to teach with the {args.feedback}"
        )
    web = getattr(args, "ui", "window") == "web"
    if not web and (args.host != "127.0.0.1" or args.port != 0):
        parser.error("--host and --port are for --ui web (the page a browser teaches in)")
    if web and args.teacher is not None:
        parser.error("--ui web is for a person at the page; drop --teacher")
    if web and args.feedback not in (None, "keyboard"):
        parser.error(
            f"--ui web takes the page's keys: use --feedback keyboard (a gamepad on the "
            f"browser's machine presses the same keys), got --feedback {args.feedback}"
        )
    if web:
        return "keyboard"
    if args.feedback is not None:
        if args.feedback != "teacher" and not _has_display():
            if os.environ.get("SDL_VIDEODRIVER") not in ("dummy", "offscreen"):
                raise ValueError(
                    f"--feedback {args.feedback} needs a display, and none is set (DISPLAY or "
                    "WAYLAND_DISPLAY); run on a desktop, under `xvfb-run`, or with a simulated "
                    "--teacher"
                )
            print(
                "tips-gym: SDL_VIDEODRIVER is set to a driver without a screen; the window "
                "is invisible",
                file=sys.stderr,
            )
        return str(args.feedback)
    if args.teacher is None and _has_display() and args.resume is None:
        return "keyboard"
    return "teacher"


def _has_display() -> bool:
    from tips_gym.runs.person import has_display

    return has_display()


def _run_config(run: str) -> dict[str, Any]:
    from tips_gym import runs

    return runs.read_config(run)


def _person(args: argparse.Namespace, env_id: str, mode: str, method: str) -> tuple[Any, Any]:
    """The person's input source and the teaching window, or (None, None) for a teacher.

    For D-COACH the keys act on the action's dimensions instead of the feedback space;
    for action tele-operation the keys (or the stick) command the action itself.
    """
    hold_key = getattr(args, "hold_key", None)
    if hold_key is not None and (mode != "keyboard" or method != "tips"):
        raise ValueError(
            f"--hold-key is for --feedback keyboard with --method tips (HOLD keeps the state "
            f"through the forward model), got --feedback {mode} --method {method}"
        )
    if mode == "teacher":
        return None, None
    from tips_gym.runs.person import input_source, teaching_window

    source = input_source(env_id, method, mode, keys=args.keys, hold_key=hold_key)
    window = teaching_window(
        source,
        env_id,
        fps=args.fps,
        countdown=0.0 if args.no_countdown else args.countdown,
        size=_size(args.window_size),
        title=f"tips_gym: teaching {env_id} ({mode})",
        **_web(args),
    )
    return source, window


def _web(args: argparse.Namespace) -> dict[str, Any]:
    """The teaching window's class and options for ``--ui web``; nothing for the window."""
    if getattr(args, "ui", "window") != "web":
        return {}
    try:
        from tips_gym.runs.web.page import WebTeachingWindow
    except ImportError as exc:
        raise ValueError(
            f"--ui web needs the web extra ({exc.name} is missing): pip install 'tips_gym[web]'"
        ) from None
    return {"kind": WebTeachingWindow, "host": args.host, "port": args.port}


def _size(text: str) -> tuple[int, int]:
    width, sep, height = text.lower().partition("x")
    if not sep or not width.isdigit() or not height.isdigit():
        raise ValueError(f"--window-size must look like 960x560, got {text!r}")
    return int(width), int(height)


def _report_window(summary: dict[str, Any]) -> None:
    from tips_gym.runs.window import summary_line

    print(summary_line(summary))


def _replay(args: argparse.Namespace) -> int:
    from tips_gym import runs

    replayed, differences = runs.replay(args.run, out=args.out, quiet=args.quiet)
    print(f"replay folder: {replayed}")
    if differences:
        print(f"the replay differs from {args.run} in {len(differences)} values:")
        for line in differences[:20]:
            print(f"  {line}")
        return 1
    print(f"the replay reproduces every metric of {args.run} (wall time aside)")
    return 0


def _evaluate(args: argparse.Namespace) -> int:
    from tips_gym import runs

    result = runs.evaluate(args.run, episodes=args.episodes, seed=args.seed)
    low, high = result["return_range"]
    taught = result["teaching_episodes"]
    print(
        f"{result['env_id']} after {taught} teaching episode{'' if taught == 1 else 's'}, "
        f"{args.episodes} evaluation episode{'' if args.episodes == 1 else 's'}:\n"
        f"  return {result['return_mean']:.1f} ± {result['return_std']:.1f} (mean ± std)\n"
        f"  normalised return {result['normalised_return']:.3f} (range {low:g} to {high:g})"
    )
    if "success_rate" in result:
        print(
            f"  success rate {100 * result['success_rate']:.0f}% "
            f"({sum(result['successes'])} of {args.episodes} episodes)"
        )
    return 0


def _plot(args: argparse.Namespace) -> int:
    from tips_gym.runs.compare import compare_runs, format_table

    done = compare_runs(args.runs, args.out)
    print(format_table(done.rows))
    print(f"figure: {done.figure}\ntable: {done.table}")
    return 0


def _export(args: argparse.Namespace) -> int:
    from tips_gym.data.demonstrations import load_demonstrations
    from tips_gym.runs import POLICY_FORMATS, export_minari, export_policy
    from tips_gym.runs.export import check_minari_target, check_policy_target

    if args.policy:  # every output checked before any is written
        check_policy_target(args.run, args.policy, force=args.force)
    if args.minari:
        check_minari_target(
            args.run, args.minari, root=args.dir, successful_only=args.successful_only
        )
    if args.policy:
        written = export_policy(args.run, args.policy, force=args.force)
        print(f"policy of {args.run} as {POLICY_FORMATS[written.suffix]}: {written}")
    if not args.minari:
        return 0
    path = export_minari(args.run, args.minari, root=args.dir, successful_only=args.successful_only)
    dataset = load_demonstrations(path)
    print(
        f"Minari dataset {args.minari}: {dataset.total_episodes} episodes, "
        f"{dataset.total_steps} steps, in {path}"
    )
    return 0


def _bench(args: argparse.Namespace) -> int:
    if args.labels:
        return _bench_labels(args)
    if args.suite:
        return _bench_suite(args)
    if args.envs:
        return _bench_envs(args)
    if args.selection:
        return _bench_selection(args)
    if args.robot:
        return _bench_robot(args)
    from tips_gym.study import bench

    result = bench.run_benchmark(steps=2000 if args.steps is None else args.steps, out=args.out)
    print(bench.format_table(result))
    print(f"written to {args.out}")
    return 0


def _bench_labels(args: argparse.Namespace) -> int:
    from tips_gym import presets
    from tips_gym.study import labels

    unknown = [env_id for env_id in args.envs or () if env_id not in presets.names()]
    if unknown:
        raise ValueError(
            f"--labels measures preset tasks; {unknown} have no preset (accepted: "
            f"{', '.join(presets.names())})"
        )
    if not args.tolerance >= 0:
        raise ValueError(f"--tolerance must be a number >= 0, got {args.tolerance}")
    out = "bench-labels.json" if args.out == "bench.json" else args.out
    settings = _settings_json(args.settings)
    result = labels.run_labels(
        args.envs, quick=args.quick, tolerance=args.tolerance, seed=args.seed, out=out,
        overrides=settings,
    )  # fmt: skip
    print(labels.format_table(result))
    print(f"written to {out}")
    return 0


def _bench_suite(args: argparse.Namespace) -> int:
    from tips_gym.study import anyenv

    for name in ("seeds", "episodes", "workers"):
        if getattr(args, name) < 1:
            raise ValueError(f"--{name} must be at least 1, got {getattr(args, name)}")
    settings = _settings_json(args.settings)
    if args.error_scale is not None and not args.error_scale > 0:
        raise ValueError(f"--error-scale must be a number > 0, got {args.error_scale}")
    rows = anyenv.run_suite(
        args.envs, seeds=args.seeds, episodes=args.episodes, workers=args.workers,
        settings=settings, error_scale=args.error_scale,
    )  # fmt: skip
    import shlex

    command = shlex.join(["tips-gym", *sys.argv[1:]])
    written = anyenv.write_outputs(
        rows, args.data, page=args.page, figure=args.figure, command=command
    )
    for path in written:
        print(f"wrote {path}")
    print(anyenv.render_table(anyenv.summarise(rows)))
    return 0


def _settings_json(text: str | None) -> dict[str, Any] | None:
    """``--settings``: a JSON object of wrapper settings (``None`` when not given)."""
    import json

    try:
        settings = json.loads(text) if text else None
    except ValueError as exc:
        raise ValueError(f"--settings must be a JSON object of wrapper settings: {exc}") from None
    if settings is not None and not isinstance(settings, dict):
        raise ValueError(f"--settings must be a JSON object, got {text!r}")
    return settings


def _bench_selection(args: argparse.Namespace) -> int:
    from tips_gym.study import selection_bench

    if args.problems < 1:
        raise ValueError(f"--problems must be at least 1, got {args.problems}")
    out = "bench-selection.json" if args.out == "bench.json" else args.out
    result = selection_bench.run_benchmark(problems=args.problems, out=out)
    print(selection_bench.format_table(result))
    print(f"written to {out}")
    return 0


def _bench_robot(args: argparse.Namespace) -> int:
    from tips_gym.study import robot_bench

    out = "bench-robot.json" if args.out == "bench.json" else args.out
    result = robot_bench.run_benchmark(steps=300 if args.steps is None else args.steps, out=out)
    print(robot_bench.format_table(result))
    print(f"written to {out}")
    return 0


def _bench_envs(args: argparse.Namespace) -> int:
    import gymnasium

    from tips_gym import presets
    from tips_gym.study import env_bench

    for env_id in args.envs:
        if env_id not in presets.names():
            gymnasium.spec(env_id)  # an unknown id: refused before anything is timed
    steps = 300 if args.steps is None else args.steps
    out = "bench-envs.json" if args.out == "bench.json" else args.out
    records = env_bench.time_envs(args.envs, steps=steps, out=out)
    print(env_bench.format_table(records))
    print(f"written to {out}")
    return 0


def _load_preset(args: argparse.Namespace) -> None:
    """Register the presets of ``--preset module:function`` before the command runs."""
    if getattr(args, "preset", None):
        from tips_gym import presets

        presets.load(args.preset)


def _single_thread() -> None:
    """Run torch on one thread: the networks are small, and more threads only contend."""
    import torch

    torch.set_num_threads(1)


if __name__ == "__main__":
    raise SystemExit(main())


def _imitate(args: argparse.Namespace) -> int:
    from tips_gym.data.demonstrations import load_demonstrations

    dataset = load_demonstrations(args.dataset, root=args.dir)
    common = {
        "seed": args.seed,
        "out": args.out,
        "success_threshold": args.success_threshold,
        "eval_episodes": args.eval_episodes,
        "progress": not args.quiet,
    }
    if args.method == "bc":
        from tips_gym.baselines.bc import train_bc

        result = train_bc(dataset, args.env, **common).result
    else:
        from tips_gym.baselines.gail import train_gail

        result = train_gail(
            dataset, args.env, total_timesteps=args.timesteps, tensorboard=args.tensorboard,
            **common,
        ).result  # fmt: skip
    print(
        f"{args.method} on {result['episodes_used']} of {result['episodes_in_dataset']} episodes "
        f"({result['steps_used']} steps), {args.eval_episodes} evaluation episodes: return "
        f"{result['eval_return_mean']:.1f}, normalised {result['eval_normalised_return']:.3f}; "
        f"{args.out}"
    )
    return 0
