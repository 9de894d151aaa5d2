"""Teaching runs: the loop behind ``tips-gym teach``, its run folder, resuming, evaluating."""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import shutil
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from datetime import datetime, timezone
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from tqdm.auto import tqdm

from tips_gym import presets
from tips_gym.core import numerics
from tips_gym.core.atomic import write_json
from tips_gym.core.checkpoint import CheckpointError, load_checkpoint
from tips_gym.core.config import SEED
from tips_gym.core.folder_lock import LOCK
from tips_gym.core.progress import bar as progress_bar
from tips_gym.core.protocol import FeedbackSource
from tips_gym.core.version import __version__
from tips_gym.data.demonstrations import FOLDER as DEMONSTRATIONS
from tips_gym.data.demonstrations import TrajectoryRecorder, find_recorder, truncate_episodes
from tips_gym.feedback.demonstrators import ReplayDemonstrator
from tips_gym.feedback.labels import LabelProbe
from tips_gym.feedback.replay import FeedbackLog, ReplayFeedback, read_log
from tips_gym.feedback.teachers import NOISE_PRESETS, NoiseModel
from tips_gym.methods import registry as methods
from tips_gym.runs.callbacks import Callbacks, TensorBoardCallback
from tips_gym.runs.episode_end import EpisodeEnd, writer
from tips_gym.runs.evaluation import check_preset, evaluate_policy
from tips_gym.runs.figures import plot_learning_curve
from tips_gym.runs.folder import (
    CHECKPOINT,
    CONFIG,
    FIGURE,
    LOG,
    METRICS,
    METRICS_FILE,
    MetricsFile,
    check_history,
    check_out,
    check_positive,
    feedback_names,
    read_config,
    read_metrics,
    slug,
    unexpected_files,
    writing,
)
from tips_gym.runs.labels import (
    LABELS_FILE,
    LabelsFile,
    check_label_share,
    label_columns,
    probe_source,
    probe_teacher,
    probed_wrapper,
)

if TYPE_CHECKING:
    from tips_gym.runs.window import TeachingWindow

__all__ = ["compare_metrics", "config_noise", "episode_seed", "replay", "resume", "teach"]


def episode_seed(seed: int, episode: int) -> int:
    """The reset seed of a teaching episode, so a resumed run starts where it would have."""
    return int(np.random.SeedSequence([seed, episode]).generate_state(1)[0])


def teach(
    env_id: str,
    *,
    teacher: str | NoiseModel = "non_expert",
    episodes: int = 10,
    seed: int = 0,
    out: str | os.PathLike[str] | None = None,
    eval_episodes: int = 0,
    feedback: FeedbackSource | None = None,
    window: TeachingWindow | None = None,
    method: str = "tips",
    quiet: bool = False,
    echo: Callable[[str], None] | None = None,
    overrides: dict[str, Any] | None = None,
    preset: str | None = None,
    callbacks: Sequence[Any] | None = None,
    tensorboard: str | os.PathLike[str] | None = None,
    teacher_model: str = "oracle",
    figure: bool = True,
    practice: int = 0,
    label_share: float | None = None,
    perfect_model: bool = False,
) -> Path:
    """Teach ``env_id`` with its preset and a simulated teacher, writing a run folder.

    Args:
        env_id: An id with a preset (:func:`tips_gym.presets.names`).
        teacher: The simulated teacher's noise preset (``expert``, ``non_expert``), or a
            :class:`~tips_gym.feedback.teachers.NoiseModel` of its own (recorded in
            ``config.json`` as ``"teacher": "custom"`` with its ``"noise"`` fields, and
            used again by :func:`resume`).
        episodes: Teaching episodes.
        seed: Seeds the env, the wrapper and the teacher.
        out: The run folder; default ``runs/<env>-<teacher>-seed<seed>``. It must be new
            or empty (resume a run with :func:`resume`). The folder is locked for the
            whole call: one writer at a time (:mod:`tips_gym.core.folder_lock`).
        eval_episodes: After every teaching episode, evaluate the policy alone this often.
        feedback: Another feedback source instead of the simulated teacher.
        window: A :class:`~tips_gym.runs.window.TeachingWindow` to teach in (a person's
            input); the env then renders ``rgb_array`` frames into it.
        method: ``"tips"`` (feedback in state space), ``"dcoach"`` (feedback in action
            space, :class:`~tips_gym.methods.dcoach.DCOACHWrapper`, with the action-space
            teacher), ``"teleop-action"`` (the demonstrator commands the action:
            :func:`tips_gym.presets.make_teleop`'s simulated demonstrator, or ``feedback``,
            an ``obs -> action`` input such as ``KeyboardTeleop``) or ``"teleop-state"``
            (the demonstrator commands the desired change of the feedback coordinates,
            the FDM picks the action, no policy is learnt).
        quiet: No progress bars.
        echo: Where episode lines go (default: above the progress bar).
        overrides: Wrapper settings replacing the preset's (e.g.
            ``{"n_exploration_steps": 200}``); stored in ``config.json`` and used again
            by :func:`resume` and :func:`replay`. JSON values only.
        preset: ``"module:function"`` that registers the preset of ``env_id`` or
            returns it (:func:`tips_gym.presets.load`); a preset that came from such an
            entry point is recorded in ``config.json`` (``"preset"``) as provenance only:
            :func:`resume`, :func:`replay`, :func:`~tips_gym.runs.evaluate` and the
            exports never import it, and refuse the run until the caller has loaded the
            same entry point (:func:`tips_gym.presets.require`).
        callbacks: Objects with ``on_step`` and/or ``on_episode``
            (:class:`~tips_gym.runs.callbacks.TeachingCallback`), called in order.
        tensorboard: A folder to write each episode's metrics to as TensorBoard scalars,
            in a subfolder per run, ``<run folder's name>_<n>``
            (:class:`~tips_gym.runs.callbacks.TensorBoardCallback`).
        teacher_model: The simulated teacher: ``"oracle"`` (the expert's own answer) or
            ``"fair"`` (knows only where the state should go; :mod:`tips_gym.feedback.fair`).
            Recorded in ``config.json``; ignored when ``feedback`` is given.
        figure: Draw ``learning_curve.png`` when the call ends. ``False`` leaves it out:
            a study's runs, whose study draws them together (matplotlib takes about a
            third of a second per figure). :func:`~tips_gym.runs.figures.plot_learning_curve`,
            or resuming the finished run, draws it later.
        practice: With a ``window``: this many practice episodes after model learning,
            before the first teaching episode (the window's ``practise``): the person's
            feedback acts, but nothing of them reaches the run (metrics, feedback log,
            demonstrations, the learnt models).
        label_share: Check this share of the feedback steps, in ``(0, 1]``, for label
            quality (:mod:`tips_gym.runs.labels`): whether the FDM chose what the true
            dynamics would, through the task's exact look-ahead. Each episode's
            agreement goes to ``labels.csv``, its episode line, the episode
            callbacks' row and the window's model readings (Tab). TIPS only, with a
            simulated teacher or a person's ``feedback``; ``None``: off. Recorded in
            ``config.json``; :func:`resume` keeps checking.
        perfect_model: With ``label_share``: TIPS chooses each label with the true
            dynamics instead of its FDM
            (:class:`~tips_gym.feedback.labels.TrueDynamicsSelector`): the rule without
            model error; the label checks still measure the FDM's choice. A simulated
            teacher that answers at once. Recorded in ``config.json``; :func:`resume`
            keeps it.

    Returns:
        The run folder. Every finished episode is also recorded in
        ``<run>/demonstrations/`` (see :mod:`tips_gym.data.demonstrations`).

    Raises:
        ValueError: Bad counts, an unknown method or env, an existing run, an
            evaluation asked of a tele-operation run (it has no policy), unknown or
            invalid overrides.

    """
    return _teach(
        env_id, teacher=teacher, episodes=episodes, seed=seed, out=out,
        eval_episodes=eval_episodes, feedback=feedback, window=window, method=method,
        quiet=quiet, echo=echo, overrides=overrides, preset=preset, callbacks=callbacks,
        tensorboard=tensorboard, teacher_model=teacher_model, figure=figure, practice=practice,
        label_share=label_share, perfect_model=perfect_model,
    )  # fmt: skip


def _teach(
    env_id: str,
    *,
    teacher: str | NoiseModel,
    episodes: int,
    seed: int,
    out: str | os.PathLike[str] | None,
    eval_episodes: int,
    feedback: FeedbackSource | None,
    window: TeachingWindow | None,
    method: str,
    quiet: bool,
    echo: Callable[[str], None] | None,
    overrides: dict[str, Any] | None,
    preset: str | None = None,
    callbacks: Sequence[Any] | None = None,
    tensorboard: str | os.PathLike[str] | None = None,
    replay_of: str | None = None,
    teacher_model: str = "oracle",
    figure: bool = True,
    practice: int = 0,
    label_share: float | None = None,
    perfect_model: bool = False,
) -> Path:
    """:func:`teach`; a replay names the run it replays (its earlier folder is replaced)."""
    check_positive("episodes", episodes)
    check_positive("practice", practice, minimum=0)
    if practice and window is None:
        raise ValueError(f"practice episodes are a person's, in a window; got practice={practice}")
    check_positive("eval_episodes", eval_episodes, minimum=0)
    SEED("seed", seed)
    spec = methods.get(method)
    if not spec.learns_policy and eval_episodes:
        raise ValueError(
            f"{method} runs have no policy to evaluate (the demonstrator acts; its returns "
            "are in metrics.csv): use eval_episodes=0"
        )
    overrides = _check_overrides(method, overrides)
    presets.check_teacher_model(teacher_model)
    check_label_share(label_share, method, feedback)
    if perfect_model and (label_share is None or feedback is not None):
        raise ValueError(
            "perfect_model chooses with the task's exact look-ahead, which the label "
            "checks set up: give label_share (e.g. 0.1) and a simulated teacher, not feedback"
        )
    if feedback is not None:
        teacher_model = "oracle"  # no simulated teacher: nothing to record
    if preset is not None:
        presets.load(preset)
    task = presets.get(env_id)
    model = "" if teacher_model == "oracle" else teacher_model + "-"
    teacher = presets.paced(teacher, env_id)  # a reaction time: the pace is recorded too
    noise = teacher if isinstance(teacher, NoiseModel) else None
    teacher_name = "custom" if noise is not None else str(teacher)
    label = f"{'' if method == 'tips' else method + '-'}{model}{teacher_name}"
    name = f"{slug(env_id)}-{label}-seed{seed}"
    run = check_out(out) if out is not None else Path("runs") / name
    hooks = _callbacks(callbacks, tensorboard, run.resolve())
    with writing(run, "replay" if replay_of else "teach"):  # first: a writer is named
        _claim(run, replay_of)
        render_mode = "rgb_array" if window is not None else None
        wrapper = _make_wrapper(
            method, env_id, teacher, seed, feedback, render_mode, quiet, overrides, teacher_model,
            label_share, perfect_model,
        )  # fmt: skip
        config = {
            "env_id": env_id,
            "method": method,
            "teacher": teacher_name if feedback is None else type(feedback).__name__,
            "teacher_model": teacher_model,
            "episodes": episodes,
            "seed": seed,
            "eval_episodes": eval_episodes,
            "feedback_space": list(feedback_names(wrapper)),
            "return_range": list(task.return_range),
            "overrides": overrides,
            "wrapper": wrapper.config,
            "tips_gym_version": __version__,
            "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        }
        config.update(_preset_origin(env_id))
        if numerics.requested():
            config["numerics"] = numerics.state()
        if noise is not None and feedback is None:
            config["noise"] = dataclasses.asdict(noise)
        if replay_of is not None:
            config["replay_of"] = replay_of
        if label_share is not None:
            config["label_share"] = label_share
            if perfect_model:
                config["perfect_model"] = True
            labels = LabelsFile(run / LABELS_FILE)
            hooks = _callbacks([*(callbacks or ()), labels], tensorboard, run.resolve())
        write_json(run / CONFIG, config)
        return _loop(
            run, wrapper, config, start=0, quiet=quiet, echo=echo, window=window,
            callbacks=hooks, figure=figure, practice=practice,
        )  # fmt: skip


def _claim(run: Path, replay_of: str | None) -> None:
    """Refuse a folder that holds a run or other files.

    An earlier replay of the same run is deleted: a replay is made again from its run.
    """
    if replay_of is not None and _replay_of(run) == replay_of:
        for path in run.iterdir():
            if path.is_dir():
                shutil.rmtree(path)
            elif path.name != LOCK:
                path.unlink()
        return
    if (run / CONFIG).exists() or (run / CHECKPOINT).exists():
        raise ValueError(
            f"{run} already holds a run; continue it with `tips-gym teach --resume {run}` "
            "or choose another --out"
        )
    other = unexpected_files(run)
    if other:
        shown = ", ".join(other[:5]) + (", ..." if len(other) > 5 else "")
        raise ValueError(
            f"{run} is not empty ({shown}) and holds no run; a run needs a new or empty "
            "folder: choose another --out"
        )


def _replay_of(run: Path) -> str | None:
    """The run a folder is a replay of (``config.json``'s ``replay_of``), if it is one."""
    try:
        config = json.loads((run / CONFIG).read_text())
    except (OSError, ValueError):
        return None
    return config.get("replay_of") if isinstance(config, dict) else None


def resume(
    run: str | os.PathLike[str],
    *,
    episodes: int | None = None,
    feedback: FeedbackSource | None = None,
    window: TeachingWindow | None = None,
    quiet: bool = False,
    echo: Callable[[str], None] | None = None,
    callbacks: Sequence[Any] | None = None,
    tensorboard: str | os.PathLike[str] | None = None,
) -> Path:
    """Continue a run from its last checkpoint (an interrupted episode is taught again).

    Args:
        run: The run folder.
        episodes: A new total number of teaching episodes (default: the run's own).
        feedback: Another feedback source instead of the run's simulated teacher.
        window: A teaching window for a person's input (see :func:`teach`).
        quiet: No progress bars.
        echo: Where episode lines go (and one line per repair, see below).
        callbacks: See :func:`teach`.
        tensorboard: See :func:`teach`; the run continues in its latest subfolder there.

    Everything is checked before anything is written: the configuration, the
    checkpoint, and that ``metrics.csv`` and the feedback log hold the checkpoint's
    episodes (``tips_gym.runs.folder.check_history``). The rows and log lines of an
    episode interrupted while it was saved, and a torn last line, are dropped, and each
    such repair is said.

    Raises:
        ValueError: Not a run folder, a damaged checkpoint (``CheckpointError``), lost
            history, ``episodes`` below the episodes done, a folder another process is
            writing (``FolderLockedError``).

    """
    run = Path(run)
    if not run.is_dir():
        read_config(run)  # not a run folder: refused before anything is touched
    with writing(run, "resume"):
        config = read_config(run)
        check_preset(config, run)
        hooks = _callbacks(callbacks, tensorboard, run.resolve(), resume=True)
        saved, done, repairs = _check_resume(run, config, episodes, feedback)
        wrapper = _resumed_wrapper(run, config, saved, feedback, window, quiet)
        if label_columns(wrapper, done):  # still checked: its file goes on
            labels = LabelsFile(run / LABELS_FILE)
            hooks = _callbacks(
                [*(callbacks or ()), labels], tensorboard, run.resolve(), resume=True
            )
        if episodes is not None and episodes != config["episodes"]:
            config["episodes"] = episodes
            write_json(run / CONFIG, config)
        say = echo or tqdm.write
        for repair in repairs:
            say(f"repaired {run}: {repair}")
        return _loop(
            run, wrapper, config, start=done, quiet=quiet, echo=echo, window=window,
            callbacks=hooks,
        )  # fmt: skip


def config_noise(config: dict[str, Any]) -> str | NoiseModel:
    """The simulated teacher's noise of a run: its preset's name or its own NoiseModel.

    Raises:
        ValueError: A ``"noise"`` entry that is not a NoiseModel's fields.

    """
    if "noise" not in config:
        return str(config["teacher"])
    try:
        return NoiseModel(**config["noise"])
    except (TypeError, ValueError) as exc:
        raise ValueError(f"config.json's noise is not a NoiseModel's fields: {exc}") from exc


def _check_resume(
    run: Path, config: dict[str, Any], episodes: int | None, feedback: FeedbackSource | None
) -> tuple[dict[str, Any] | None, int, list[str]]:
    """Everything resuming needs, checked before anything is written.

    Returns:
        The checkpoint (``None`` when no episode finished yet), its episode count, and
        what resuming will repair (see ``tips_gym.runs.folder.check_history``).

    """
    saved = load_checkpoint(run / CHECKPOINT) if (run / CHECKPOINT).exists() else None
    try:
        done = int(saved["counters"]["episodes"]) if saved is not None else 0
    except (KeyError, TypeError, ValueError) as exc:
        raise CheckpointError(f"{run / CHECKPOINT} has no episode counter: {exc!r}") from exc
    if episodes is not None:
        check_positive("episodes", episodes)
        if episodes < done:
            raise ValueError(
                f"{run} already has {done} finished episodes; the new total of episodes must "
                f"be at least {done}, got {episodes}"
            )
    if feedback is None and config["teacher"] not in NOISE_PRESETS and "noise" not in config:
        spec = methods.get(str(config.get("method", "tips")))
        replayer = "ReplayDemonstrator" if spec.replays_actions else "ReplayFeedback"
        raise ValueError(
            f"{run} was taught with {config['teacher']}, not a simulated teacher; pass that "
            f"feedback source to resume it (e.g. a {replayer} with first_episode={done})"
        )
    names = config.get("feedback_space") or None
    return saved, done, check_history(run, done, names)


def _resumed_wrapper(
    run: Path,
    config: dict[str, Any],
    saved: dict[str, Any] | None,
    feedback: FeedbackSource | None,
    window: TeachingWindow | None,
    quiet: bool,
) -> Any:
    """The run's wrapper, restored from its checkpoint (a new one when there is none)."""
    env_id = config["env_id"]
    method = str(config.get("method", "tips"))
    spec = methods.get(method)
    overrides = _check_overrides(method, config.get("overrides"))
    render_mode = "rgb_array" if window is not None else None
    teacher = config_noise(config)
    make = (method, env_id, teacher, config["seed"], feedback, render_mode, quiet)
    model = str(config.get("teacher_model", "oracle"))  # 0.1.0 runs: the oracle
    share = config.get("label_share")
    perfect = bool(config.get("perfect_model", False))
    if perfect and feedback is not None:
        raise ValueError(
            f"{run} chooses with a perfect model (config.json's perfect_model), which needs "
            "its simulated teacher: resume it without feedback"
        )
    if saved is None:
        return _make_wrapper(*make, overrides, model, share, perfect)
    feedback_state = saved.get("run", {}).get("feedback_state")
    if not spec.has_model:
        rebuilt = _make_wrapper(*make, overrides, model)
        if feedback is None and feedback_state is not None:
            rebuilt.feedback.load_state_dict(feedback_state)
        rebuilt.load_state_dict(saved)
        return rebuilt
    env = presets.get(env_id).make_env(render_mode)
    if feedback is None:
        feedback = presets.make_teacher(
            env, env_id, teacher, seed=config["seed"] + 7919, model=model
        )
        if feedback_state is not None:
            feedback.load_state_dict(feedback_state)  # type: ignore[attr-defined]
        if share is not None:
            feedback = probe_teacher(
                feedback, env, env_id, teacher, config["seed"], share, perfect_model=perfect
            )
    elif share is not None:
        feedback = probe_source(feedback, env, env_id, config["seed"], share)
    wrapper = spec.wrapper.load(
        run / CHECKPOINT,
        TrajectoryRecorder(env),
        feedback,
        presets.get(env_id).space(),
        progress=not quiet,
    )
    if isinstance(feedback, LabelProbe):
        feedback.attach(wrapper.realiser, first_episode=wrapper.episodes)
    return wrapper


def replay(
    run: str | os.PathLike[str],
    *,
    out: str | os.PathLike[str] | None = None,
    quiet: bool = False,
    echo: Callable[[str], None] | None = None,
) -> tuple[Path, list[str]]:
    """Teach a run again, headless, from its feedback log; compare the metrics.

    The replay uses the run's env, preset and seed and gives, step by step, the feedback
    (and the episode ends and quits) the log recorded, for as many episodes as the run
    finished.

    Args:
        run: The run folder to replay.
        out: The replay's run folder (default: ``<run>-replay`` beside it).
        quiet: No progress bars.
        echo: Where episode lines go.

    Returns:
        The replay's folder and the differences from the run's metrics (empty when
        every column but the wall time matches exactly).

    """
    run = Path(run)
    config = read_config(run)
    check_preset(config, run)
    original = read_metrics(run / METRICS_FILE)[0] if (run / METRICS_FILE).exists() else []
    if not original:
        raise ValueError(f"{run} has no finished episode to replay")
    out = check_out(out) if out is not None else run.with_name(f"{run.name}-replay")
    if out.absolute() == run.absolute():
        raise ValueError(f"a replay cannot be written into the run it replays ({run})")
    names = config.get("feedback_space") or None
    read_log(run / LOG, names, [int(row["steps"]) for row in original])  # line-numbered errors
    method = str(config.get("method", "tips"))
    source: Any = ReplayFeedback(run / LOG)
    if methods.get(method).replays_actions:  # the commands are actions: replay them
        source = ReplayDemonstrator(run)
    replayed = _teach(
        config["env_id"],
        teacher=config_noise(config),
        episodes=len(original),
        seed=int(config["seed"]),
        out=out,
        eval_episodes=int(config.get("eval_episodes", 0)),
        feedback=source,
        window=None,
        method=method,
        quiet=quiet,
        echo=echo,
        overrides=config.get("overrides"),
        replay_of=os.fspath(run.absolute()),
    )
    now = read_config(replayed)["wrapper"]  # settings added since the run: at their defaults
    if {key: now.get(key) for key in config["wrapper"]} != config["wrapper"]:
        raise ValueError(
            f"{run} was taught with other wrapper settings than its preset has now; "
            "its replay cannot match"
        )
    return replayed, compare_metrics(original, MetricsFile.read(replayed / METRICS_FILE))


def compare_metrics(
    expected: list[dict[str, str]],
    got: list[dict[str, str]],
    *,
    ignore: tuple[str, ...] = ("seconds",),
) -> list[str]:
    """The differences between two runs' metrics rows, one sentence each."""
    out = []
    if len(expected) != len(got):
        out.append(f"{len(expected)} episodes expected, {len(got)} replayed")
    for want, have in zip(expected, got, strict=False):
        for key in METRICS:
            if key not in ignore and want.get(key, "") != have.get(key, ""):
                out.append(
                    f"episode {want['episode']}: {key} was {want.get(key)!r}, "
                    f"replayed {have.get(key)!r}"
                )
    return out


def _loop(
    run: Path,
    wrapper: Any,
    config: dict[str, Any],
    *,
    start: int,
    quiet: bool,
    echo: Callable[[str], None] | None,
    window: TeachingWindow | None = None,
    callbacks: Callbacks | None = None,
    figure: bool = True,
    practice: int = 0,
) -> Path:
    """Teach episodes ``start .. config['episodes'] - 1``, checkpointing after each.

    ``figure``: redraw the learning curve at the end; ``practice``: practice episodes
    in the window first (see :func:`teach`).
    """
    metrics = MetricsFile(run / METRICS_FILE, keep=start)
    feedback_log = FeedbackLog(run / LOG, feedback_names(wrapper), wrapper.feedback)
    feedback_log.truncate(start)
    truncate_episodes(run / DEMONSTRATIONS, start)
    if start >= config["episodes"]:
        if not (run / FIGURE).exists():
            _draw(run)  # stopped before its figure, or taught with figure=False
        (echo or print)(
            f"the run is complete: {run} has all its {config['episodes']} episodes; to teach "
            f"more, give a larger total (`tips-gym teach --resume {run} --episodes N`)"
        )
        wrapper.close()
        return run
    preset = presets.get(config["env_id"])
    hooks = callbacks if callbacks is not None else Callbacks(None)
    log: Any = _StepCallbackLog(feedback_log, wrapper, hooks) if hooks.per_step else feedback_log
    recorder = find_recorder(wrapper)
    say = echo or tqdm.write
    total = config["episodes"]
    if window is not None:
        window.run = run
    files = writer(wrapper)
    end: EpisodeEnd | None = None  # the last episode, its files not yet handed over

    def completed(row: dict[str, Any]) -> dict[str, Any]:
        row["normalised_return"] = preset.normalise(row["return"])
        row.update(label_columns(wrapper, row["episode"]))
        if row.get("model_error") is not None:  # the FDM's miss, in units of e
            row["model_error_e"] = float(np.max(row["model_error"] / wrapper.error_constant))
        if config.get("eval_episodes"):
            row.update(_eval_columns(wrapper, config, preset))
        return row

    evaluate = True  # whether the window may run its evaluation episodes on the env now

    def report(row: dict[str, Any]) -> bool:
        say(_episode_line(row, total))
        if window is not None:
            window.after_episode(wrapper, row, preset.normalise, evaluate=evaluate)
        if not hooks.per_episode:
            return True
        files.join()  # a callback sees the episode written
        return bool(hooks.episode(wrapper, row))

    def finish(before_steps: bool = False) -> bool:  # the last episode's files handed over
        nonlocal evaluate
        evaluate = not before_steps  # the next episode has reset: its env is not free
        return end is None or end.finish(metrics, log, files, _written)

    def before() -> bool:
        return finish(before_steps=True)

    bar = progress_bar(range(start, total), desc="teaching", unit="episode", enabled=not quiet)
    try:
        if not wrapper.model_ready:
            if window is None:
                wrapper.learn_model()
            else:
                window.learn_model(wrapper)  # its progress in the window
            model = getattr(wrapper, "model_report", None)
            if model is not None and model.rounds and not quiet:
                say(f"model learning: {model.explored} steps explored, "
                    f"{model.line(wrapper.error_constant)}")  # fmt: skip
        if window is not None:
            window.practise(wrapper, practice, seed=config["seed"])  # before recording
        if recorder is not None:
            recorder.recording = True  # after model learning: its steps are no demonstrations
        for episode in bar:
            t0 = time.perf_counter()
            seed = episode_seed(config["seed"], episode)
            if window is None:
                ran = _run_episode(wrapper, log, episode, seed=seed, before=before)
            else:
                window.hud["episode"] = f"{episode + 1}/{total}"
                ran = window.run_episode(wrapper, log, episode, seed=seed, before=before)
            if not ran:
                break
            seconds = time.perf_counter() - t0
            end = EpisodeEnd(run, wrapper, config, episode, seconds, recorder, completed, report)
            stop = wrapper.quit_requested or (window is not None and window.quit)
            if stop or (window is not None and window.evaluating):  # finished before going on
                if not finish() or stop:
                    break
    except KeyboardInterrupt:
        when = "" if wrapper.model_ready else " during model learning"
        print(
            f"\ninterrupted{when}: {run} keeps its {wrapper.episodes} finished episodes; "
            f"continue with `tips-gym teach --resume {run}`",
            file=sys.stderr,
        )
        raise
    finally:
        try:
            try:
                finish()  # the last finished episode is written whatever stopped the run
            finally:
                files.close()
        finally:
            bar.close()
            wrapper.close()
            hooks.close()
            if window is not None:
                window.close()
            if figure:
                _draw(run)
    return run


@contextlib.contextmanager
def _written(run: Path, done: int) -> Iterator[None]:
    """Name the file and the way to continue when an episode's files cannot be written."""
    try:
        yield
    except OSError as exc:
        raise OSError(
            exc.errno,
            f"cannot write {exc.filename or run}: {exc.strerror or exc}. The run keeps its "
            f"{done} checkpointed episodes; free space (or fix the folder) and continue with "
            f"`tips-gym teach --resume {run}`",
        ) from exc


def _draw(run: Path) -> None:
    """Redraw the learning curve; when that fails during another error, only say so."""
    try:
        plot_learning_curve(run)
    except (OSError, ValueError) as exc:
        if exc.__context__ is None:  # no other error on its way out: this one is the news
            raise
        print(f"tips-gym: the learning curve of {run} was not drawn: {exc}", file=sys.stderr)


class _StepCallbackLog:
    """The feedback log, calling the step callbacks after each step is recorded."""

    def __init__(self, log: FeedbackLog, wrapper: Any, callbacks: Callbacks) -> None:
        self._log, self._wrapper, self._callbacks = log, wrapper, callbacks

    def record(self, episode: int, step: int, tips: Any) -> None:
        self._log.record(episode, step, tips)
        self._callbacks.step(self._wrapper, episode, step, tips)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._log, name)


def _callbacks(
    callbacks: Sequence[Any] | None, tensorboard: Any, run: Path, *, resume: bool = False
) -> Callbacks:
    """The run's callbacks, TensorBoard's last (in ``tensorboard/<run's name>_<n>``)."""
    extra = (
        [] if tensorboard is None else [TensorBoardCallback(tensorboard, run.name, resume=resume)]
    )
    return Callbacks([*(callbacks or ()), *extra])


def _preset_origin(env_id: str) -> dict[str, str]:
    """``{"preset": "module:function"}`` for a preset from outside tips_gym, else ``{}``."""
    entry = presets.origin(env_id)
    if entry is None or entry.startswith("tips_gym."):
        return {}
    return {"preset": entry}


def _run_episode(
    wrapper: Any, log: FeedbackLog, episode: int, *, seed: int, before: Callable[[], bool]
) -> bool:
    """Reset, ``before()`` (False: stop), then the episode's steps; whether it ran."""
    obs, _ = wrapper.reset(seed=seed)
    if not before():
        return False
    step, done = 0, False
    while not done:
        obs, _, terminated, truncated, info = wrapper.step(wrapper.predict(obs)[0])
        log.record(episode, step, info["tips"])
        step += 1
        done = terminated or truncated
    return True


def _eval_columns(wrapper: Any, config: dict[str, Any], preset: Any) -> dict[str, float]:
    result = evaluate_policy(
        wrapper,
        config["env_id"],
        episodes=config["eval_episodes"],
        seed=10_000 + config["seed"],
    )
    return {
        "eval_return_mean": result["return_mean"],
        "eval_return_std": result["return_std"],
        "eval_normalised_return": preset.normalise(result["return_mean"]),
    }


def _episode_line(row: dict[str, Any], total: int) -> str:
    line = (
        f"episode {row['episode'] + 1:>3}/{total}  return {row['return']:8.1f}  "
        f"feedback {100 * row['feedback_rate']:5.1f}%  {row['seconds']:6.1f} s"
    )
    if "eval_return_mean" in row:
        line += f"  eval {row['eval_return_mean']:.1f} ± {row['eval_return_std']:.1f}"
    if row.get("model_error_e") is not None:
        line += f"  model error {row['model_error_e']:.2f} e"
    if row.get("label_agreement") is not None:
        line += f"  labels agree {100 * row['label_agreement']:.0f}% of {row['label_steps']}"
    return line


def _make_wrapper(
    method: str,
    env_id: str,
    teacher: str | NoiseModel,
    seed: int,
    feedback: FeedbackSource | None,
    render_mode: str | None,
    quiet: bool,
    overrides: dict[str, Any] | None = None,
    teacher_model: str = "oracle",
    label_share: float | None = None,
    perfect_model: bool = False,
) -> Any:
    """The method's wrapper with the task's preset (and its simulated teacher).

    A :class:`~tips_gym.data.demonstrations.TrajectoryRecorder` goes directly on the env,
    under the method's wrapper. With ``label_share`` (TIPS, a simulated teacher) the
    teacher (or the person's ``feedback``) is inside a label probe
    (:func:`tips_gym.runs.labels.probed_wrapper`).
    """
    if label_share is not None:
        return probed_wrapper(
            env_id, teacher, seed=seed, share=label_share, render_mode=render_mode,
            wrap_env=TrajectoryRecorder, teacher_model=teacher_model, progress=not quiet,
            source=feedback, perfect_model=perfect_model, **(overrides or {}),
        )  # fmt: skip
    common: dict[str, Any] = {
        "seed": seed,
        "feedback": feedback,
        "render_mode": render_mode,
        "wrap_env": TrajectoryRecorder,
        **(overrides or {}),
    }
    if feedback is None:
        common["teacher_model"] = teacher_model
    return presets.make_method(method, env_id, teacher, progress=not quiet, **common)


def _check_overrides(method: str, overrides: Any) -> dict[str, Any] | None:
    """Wrapper settings as plain JSON values, with their names checked for ``method``.

    Raises:
        ValueError: Not a dict of JSON values, or a setting the method's wrapper lacks.

    """
    if overrides is None:
        return None
    if not isinstance(overrides, dict) or not all(isinstance(k, str) for k in overrides):
        raise ValueError(f"overrides must be a dict of wrapper settings, got {overrides!r}")
    accepted = methods.get(method).settings()
    unknown = sorted(set(overrides) - accepted)
    if unknown:
        reserved = sorted(set(unknown) & methods.RESERVED)
        why = f" ({reserved} are set by the run itself)" if reserved else ""
        raise ValueError(
            f"unknown wrapper setting(s) {unknown} for method {method!r}{why}; accepted "
            f"are {sorted(accepted)}"
        )
    try:
        plain = json.loads(json.dumps(overrides))
    except (TypeError, ValueError) as exc:
        raise ValueError(f"overrides must be JSON values (numbers, lists, ...): {exc}") from exc
    return dict(plain)
