"""Teaching runs: the loop behind ``tips-gym teach``, its run folder, resuming, evaluating."""

from __future__ import annotations

import contextlib
import csv
import inspect
import json
import math
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator
from datetime import datetime, timezone
from pathlib import Path
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np
from tqdm.auto import tqdm

from tips_gym import presets
from tips_gym.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from tips_gym.demonstrations import FOLDER as DEMONSTRATIONS
from tips_gym.demonstrations import TrajectoryRecorder, find_recorder, truncate_episodes
from tips_gym.feedback.base import FeedbackSource, NoFeedback
from tips_gym.feedback.replay import FeedbackLog, ReplayFeedback
from tips_gym.feedback.teachers import NOISE_PRESETS
from tips_gym.wrapper import TIPSWrapper

if TYPE_CHECKING:
    from tips_gym.session import TeachingWindow

__all__ = [
    "METHODS",
    "METRICS",
    "compare_metrics",
    "evaluate",
    "evaluate_policy",
    "load_run",
    "plot_learning_curve",
    "read_config",
    "replay",
    "resume",
    "teach",
]

#: Methods a run can use: TIPS (feedback in state space), D-COACH (feedback in action
#: space), and the tele-operation baselines (the demonstrator commands the action, or the
#: desired change of state; nothing is learnt).
METHODS = ("tips", "dcoach", "teleop-action", "teleop-state")
TELEOP = ("teleop-action", "teleop-state")

#: Wrapper arguments a run sets itself, which ``overrides`` cannot replace.
_RESERVED = {"self", "env", "feedback", "demonstrator", "space", "seed", "fdm", "progress",
             "kwargs"}  # fmt: skip

CONFIG, METRICS_FILE, LOG, CHECKPOINT, FIGURE = (
    "config.json",
    "metrics.csv",
    "feedback.jsonl",
    "checkpoint.pt",
    "learning_curve.png",
)
METRICS = [
    "episode", "return", "normalised_return", "steps", "feedback_steps", "feedback_rate",
    "fdm_loss", "policy_loss", "demonstrations", "skipped_nonfinite", "seconds",
    "eval_return_mean", "eval_return_std", "eval_normalised_return",
]  # fmt: skip


def episode_seed(seed: int, episode: int) -> int:
    """The reset seed of a teaching episode, so a resumed run starts where it would have."""
    return int(np.random.SeedSequence([seed, episode]).generate_state(1)[0])


def teach(
    env_id: str,
    *,
    teacher: str = "non_expert",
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
) -> Path:
    """Teach ``env_id`` with its preset and a simulated teacher, writing a run folder.

    Args:
        env_id: An id with a preset (:func:`tips_gym.presets.names`).
        teacher: The simulated teacher's noise preset (``expert``, ``non_expert``).
        episodes: Teaching episodes.
        seed: Seeds the env, the wrapper and the teacher.
        out: The run folder; default ``runs/<env>-<teacher>-seed<seed>``. It must not
            already hold a run (resume that one with :func:`resume`).
        eval_episodes: After every teaching episode, evaluate the policy alone this often.
        feedback: Another feedback source instead of the simulated teacher.
        window: A :class:`~tips_gym.session.TeachingWindow` to teach in (a person's
            input); the env then renders ``rgb_array`` frames into it.
        method: ``"tips"`` (feedback in state space), ``"dcoach"`` (feedback in action
            space, :class:`~tips_gym.dcoach.DCOACHWrapper`, with the action-space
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

    Returns:
        The run folder. Every finished episode is also recorded in
        ``<run>/demonstrations/`` (see :mod:`tips_gym.demonstrations`).

    Raises:
        ValueError: Bad counts, an unknown method or env, an existing run, an
            evaluation asked of a tele-operation run (it has no policy), unknown or
            invalid overrides.

    """
    _check_positive("episodes", episodes)
    _check_positive("eval_episodes", eval_episodes, minimum=0)
    if method not in METHODS:
        raise ValueError(f"method must be one of {list(METHODS)}, got {method!r}")
    if method in TELEOP and eval_episodes:
        raise ValueError(
            f"{method} runs have no policy to evaluate (the demonstrator acts; its returns "
            "are in metrics.csv): use eval_episodes=0"
        )
    overrides = _check_overrides(method, overrides)
    preset = presets.get(env_id)
    name = f"{_slug(env_id)}-{'' if method == 'tips' else method + '-'}{teacher}-seed{seed}"
    run = Path(out) if out is not None else Path("runs") / name
    if (run / CONFIG).exists() or (run / CHECKPOINT).exists():
        raise ValueError(
            f"{run} already holds a run; continue it with `tips-gym teach --resume {run}` "
            "or choose another --out"
        )
    render_mode = "rgb_array" if window is not None else None
    wrapper = _make_wrapper(method, env_id, teacher, seed, feedback, render_mode, quiet, overrides)
    run.mkdir(parents=True, exist_ok=True)
    config = {
        "env_id": env_id,
        "method": method,
        "teacher": teacher if feedback is None else type(feedback).__name__,
        "episodes": episodes,
        "seed": seed,
        "eval_episodes": eval_episodes,
        "feedback_space": list(_feedback_names(wrapper)),
        "return_range": list(preset.return_range),
        "overrides": overrides,
        "wrapper": wrapper.config,
        "tips_gym_version": _version(),
        "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
    }
    _write_json(run / CONFIG, config)
    return _loop(run, wrapper, config, start=0, quiet=quiet, echo=echo, window=window)


def resume(
    run: str | os.PathLike[str],
    *,
    episodes: int | None = None,
    feedback: FeedbackSource | None = None,
    window: TeachingWindow | None = None,
    quiet: bool = False,
    echo: Callable[[str], None] | None = None,
) -> Path:
    """Continue a run from its last checkpoint (an interrupted episode is taught again).

    Args:
        run: The run folder.
        episodes: A new total number of teaching episodes (default: the run's own).
        feedback: Another feedback source instead of the run's simulated teacher.
        window: A teaching window for a person's input (see :func:`teach`).
        quiet: No progress bars.
        echo: Where episode lines go.

    """
    run = Path(run)
    config = read_config(run)
    if episodes is not None:
        _check_positive("episodes", episodes)
        config["episodes"] = episodes
        _write_json(run / CONFIG, config)
    env_id = config["env_id"]
    method = str(config.get("method", "tips"))
    overrides = _check_overrides(method, config.get("overrides"))
    render_mode = "rgb_array" if window is not None else None
    if not (run / CHECKPOINT).exists():
        if feedback is None and config["teacher"] not in NOISE_PRESETS:
            raise ValueError(
                f"{run} was taught with {config['teacher']}; pass that feedback source to resume it"
            )
        wrapper = _make_wrapper(
            method, env_id, config["teacher"], config["seed"], feedback, render_mode, quiet,
            overrides,
        )  # fmt: skip
        return _loop(run, wrapper, config, start=0, quiet=quiet, echo=echo, window=window)
    saved = load_checkpoint(run / CHECKPOINT)
    done = int(saved["counters"]["episodes"])
    if feedback is None and config["teacher"] not in NOISE_PRESETS:
        replayer = "ReplayDemonstrator" if method == "teleop-action" else "ReplayFeedback"
        raise ValueError(
            f"{run} was taught with {config['teacher']}, not a simulated teacher; pass that "
            f"feedback source to resume it (e.g. a {replayer} with first_episode={done})"
        )
    feedback_state = saved.get("run", {}).get("feedback_state")
    if method in ("dcoach", "teleop-action"):
        rebuilt = _make_wrapper(
            method, env_id, config["teacher"], config["seed"], feedback, render_mode, quiet,
            overrides,
        )  # fmt: skip
        if feedback is None and feedback_state is not None:
            rebuilt.feedback.load_state_dict(feedback_state)
        rebuilt.load_state_dict(saved)
        return _loop(run, rebuilt, config, start=done, quiet=quiet, echo=echo, window=window)
    env = presets.get(env_id).make_env(render_mode)
    if feedback is None:
        feedback = presets.make_teacher(env, env_id, config["teacher"], seed=config["seed"] + 7919)
        if feedback_state is not None:
            feedback.load_state_dict(feedback_state)  # type: ignore[attr-defined]
    cls = TIPSWrapper
    if method == "teleop-state":
        from tips_gym.baselines.teleoperation import StateTeleopWrapper

        cls = StateTeleopWrapper
    wrapper = cls.load(
        run / CHECKPOINT,
        TrajectoryRecorder(env),
        feedback,
        presets.get(env_id).space(),
        progress=not quiet,
    )
    return _loop(run, wrapper, config, start=done, quiet=quiet, echo=echo, window=window)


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
    original = _Metrics.read(run / METRICS_FILE)
    if not original:
        raise ValueError(f"{run} has no finished episode to replay")
    out = Path(out) if out is not None else run.with_name(f"{run.name}-replay")
    method = str(config.get("method", "tips"))
    source: Any = ReplayFeedback(run / LOG)
    if method == "teleop-action":  # the commands are actions: replay the recorded ones
        from tips_gym.baselines.teleoperation import ReplayDemonstrator

        source = ReplayDemonstrator(run)
    replayed = teach(
        config["env_id"],
        episodes=len(original),
        seed=int(config["seed"]),
        out=out,
        eval_episodes=int(config.get("eval_episodes", 0)),
        feedback=source,
        method=method,
        quiet=quiet,
        echo=echo,
        overrides=config.get("overrides"),
    )
    if read_config(replayed)["wrapper"] != config["wrapper"]:
        raise ValueError(
            f"{run} was taught with other wrapper settings than its preset has now; "
            "its replay cannot match"
        )
    return replayed, compare_metrics(original, _Metrics.read(replayed / METRICS_FILE))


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
    wrapper: TIPSWrapper,
    config: dict[str, Any],
    *,
    start: int,
    quiet: bool,
    echo: Callable[[str], None] | None,
    window: TeachingWindow | None = None,
) -> Path:
    """Teach episodes ``start .. config['episodes'] - 1``, checkpointing after each."""
    preset = presets.get(config["env_id"])
    metrics = _Metrics(run / METRICS_FILE, keep=start)
    log = FeedbackLog(run / LOG, _feedback_names(wrapper))
    log.truncate(start)
    truncate_episodes(run / DEMONSTRATIONS, start)
    recorder = find_recorder(wrapper)
    say = echo or tqdm.write
    total = config["episodes"]
    if not wrapper.model_ready:
        wrapper.learn_model()
    if recorder is not None:
        recorder.recording = True  # after model learning: its random steps are no demonstrations
    if window is not None:
        window.run = run
    bar = tqdm(range(start, total), desc="teaching", unit="episode", disable=quiet, initial=0)
    try:
        for episode in bar:
            t0 = time.perf_counter()
            seed = episode_seed(config["seed"], episode)
            if window is None:
                _run_episode(wrapper, log, episode, seed=seed)
            else:
                window.hud["episode"] = f"{episode + 1}/{total}"
                if not window.run_episode(wrapper, log, episode, seed=seed):
                    break
            row = {**wrapper.last_episode, "seconds": time.perf_counter() - t0}
            row["normalised_return"] = preset.normalise(row["return"])
            if config.get("eval_episodes"):
                row.update(_eval_columns(wrapper, config, preset))
            with _interrupts_deferred():  # a finished episode is written whole
                metrics.append(row)
                log.end_episode(episode, row["steps"])
                if recorder is not None and recorder.steps:
                    recorder.save(run / DEMONSTRATIONS, episode)
                save_checkpoint(run / CHECKPOINT, _checkpoint(wrapper, config))
            say(_episode_line(row, total))
            if window is not None:
                window.after_episode(wrapper, row, preset.normalise)
            if wrapper.quit_requested or (window is not None and window.quit):
                break
    except KeyboardInterrupt:
        print(
            f"\ninterrupted: {run} keeps its {wrapper.episodes} finished episodes; continue "
            f"with `tips-gym teach --resume {run}`",
            file=sys.stderr,
        )
        raise
    finally:
        bar.close()
        wrapper.close()
        if window is not None:
            window.close()
        plot_learning_curve(run)
    return run


@contextlib.contextmanager
def _interrupts_deferred() -> Iterator[None]:
    """Hold back Ctrl-C (SIGINT) until the block is done; raise it afterwards."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    received: list[int] = []
    previous = signal.signal(signal.SIGINT, lambda number, frame: received.append(number))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if received:
        raise KeyboardInterrupt


def _run_episode(wrapper: TIPSWrapper, log: FeedbackLog, episode: int, *, seed: int) -> None:
    obs, _ = wrapper.reset(seed=seed)
    step, done = 0, False
    while not done:
        obs, _, terminated, truncated, info = wrapper.step(wrapper.predict(obs))
        log.record(episode, step, info["tips"])
        step += 1
        done = terminated or truncated


def _eval_columns(wrapper: TIPSWrapper, config: dict[str, Any], preset: Any) -> dict[str, float]:
    result = evaluate_policy(
        wrapper.predict,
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
    return line


def evaluate_policy(
    predict: Callable[[Any], Any], env_id: str, *, episodes: int = 10, seed: int = 0
) -> dict[str, Any]:
    """Run a policy alone (no feedback, no learning) for ``episodes`` on ``env_id``."""
    _check_positive("episodes", episodes)
    env = presets.get(env_id).make_env() if env_id in presets.names() else gym.make(env_id)
    returns = []
    try:
        for i in range(episodes):
            obs, _ = env.reset(seed=seed + i)
            total, done = 0.0, False
            while not done:
                obs, reward, terminated, truncated, _ = env.step(predict(obs))
                total += float(reward)
                done = terminated or truncated
            returns.append(total)
    finally:
        env.close()
    return {
        "returns": returns,
        "return_mean": float(np.mean(returns)),
        "return_std": float(np.std(returns)),
    }


def load_run(path: str | os.PathLike[str]) -> tuple[TIPSWrapper, dict[str, Any]]:
    """A wrapper (with no feedback) rebuilt from a run folder or a checkpoint file."""
    path = Path(path)
    checkpoint = path / CHECKPOINT if path.is_dir() else path
    if path.is_dir() and not checkpoint.exists():
        raise CheckpointError(
            f"run {path} has no {CHECKPOINT} yet (no episode finished); nothing to load"
        )
    info = load_checkpoint(checkpoint).get("run")
    if not isinstance(info, dict) or "env_id" not in info:
        raise CheckpointError(f"checkpoint {checkpoint} does not say which env it was made on")
    env_id = str(info["env_id"])
    if info.get("method") in TELEOP:
        raise ValueError(
            f"{path} is a {info['method']} run: tele-operation learns no policy, so there is "
            "nothing to load or evaluate; the episodes' returns are the demonstrator's own "
            f"(in {METRICS_FILE}), and its demonstrations are in {DEMONSTRATIONS}/"
        )
    if info.get("method") == "dcoach":
        saved = load_checkpoint(checkpoint)
        action = saved["spaces"]["action"]
        k = 1 if action["type"] == "Discrete" else int(np.prod(action["shape"]))
        dcoach = presets.make_dcoach(env_id, feedback=NoFeedback(k))
        dcoach.load_state_dict(saved)
        return dcoach, {**info, "checkpoint": str(checkpoint)}
    space = presets.get(env_id).space()
    wrapper = TIPSWrapper.load(
        checkpoint, presets.get(env_id).make_env(), NoFeedback(space.k), space, progress=False
    )
    return wrapper, {**info, "checkpoint": str(checkpoint)}


def evaluate(
    path: str | os.PathLike[str], *, episodes: int = 10, seed: int = 10_000
) -> dict[str, Any]:
    """Evaluate the policy of a run folder or checkpoint; returns returns and their summary."""
    wrapper, info = load_run(path)
    result = evaluate_policy(wrapper.predict, info["env_id"], episodes=episodes, seed=seed)
    preset = presets.get(info["env_id"])
    result.update(
        env_id=info["env_id"],
        teaching_episodes=wrapper.episodes,
        normalised_return=preset.normalise(result["return_mean"]),
        return_range=list(preset.return_range),
    )
    return result


def plot_learning_curve(run: str | os.PathLike[str]) -> Path | None:
    """Draw return and feedback rate per episode from ``metrics.csv`` into the run folder."""
    run = Path(run)
    rows = _Metrics.read(run / METRICS_FILE)
    if not rows:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    episodes = [int(r["episode"]) + 1 for r in rows]
    fig, (top, bottom) = plt.subplots(2, 1, sharex=True, figsize=(6.4, 5.2))
    top.plot(episodes, [float(r["return"]) for r in rows], "o-", label="teaching episode")
    evals = [(e, float(r["eval_return_mean"]), float(r["eval_return_std"]))
             for e, r in zip(episodes, rows, strict=True) if r.get("eval_return_mean")]  # fmt: skip
    if evals:
        x, mean, std = (np.array(v) for v in zip(*evals, strict=True))
        top.errorbar(x, mean, yerr=std, fmt="s--", capsize=3, label="evaluation (policy alone)")
    top.set_ylabel("return")
    config_path = run / CONFIG
    if config_path.exists():
        low, high = json.loads(config_path.read_text()).get("return_range", (None, None))
        if low is not None and high is not None:
            margin = 0.05 * (high - low)
            top.set_ylim(
                min(low, top.get_ylim()[0]) - margin, max(high, top.get_ylim()[1]) + margin
            )
    top.legend(loc="best")
    top.grid(alpha=0.3)
    bottom.plot(episodes, [100 * float(r["feedback_rate"]) for r in rows], "o-", color="C2")
    bottom.set_ylabel("feedback rate (% of steps)")
    bottom.set_ylim(bottom=0)
    bottom.set_xlabel("episode")
    bottom.grid(alpha=0.3)
    fig.suptitle(run.name)
    fig.tight_layout()
    tmp = run / f".{FIGURE}.tmp.png"
    fig.savefig(tmp, dpi=100)
    plt.close(fig)
    os.replace(tmp, run / FIGURE)
    return run / FIGURE


class _Metrics:
    """``metrics.csv``: one row per finished episode, flushed to disk as it is written."""

    def __init__(self, path: Path, keep: int) -> None:
        self.path = path
        rows = self.read(path)[:keep]
        self._rewrite(rows)

    @staticmethod
    def read(path: Path) -> list[dict[str, str]]:
        if not path.exists():
            return []
        with path.open(newline="") as handle:
            return list(csv.DictReader(handle))

    def _rewrite(self, rows: list[dict[str, str]]) -> None:
        tmp = self.path.with_suffix(".tmp")
        with tmp.open("w", newline="") as handle:
            writer = csv.DictWriter(handle, METRICS)
            writer.writeheader()
            writer.writerows(rows)
        os.replace(tmp, self.path)

    def append(self, row: dict[str, Any]) -> None:
        values = {key: _cell(row.get(key)) for key in METRICS}
        with self.path.open("a", newline="") as handle:
            csv.DictWriter(handle, METRICS).writerow(values)
            handle.flush()
            os.fsync(handle.fileno())


def _cell(value: Any) -> Any:
    if value is None:
        return ""
    if isinstance(value, float):
        return "" if math.isnan(value) else f"{value:.6g}"
    return value


def _checkpoint(wrapper: TIPSWrapper, config: dict[str, Any]) -> dict[str, Any]:
    """The wrapper's state, the run's description and, if it has one, the source's state."""
    run = {key: config[key] for key in ("env_id", "teacher", "seed")}
    run["method"] = config.get("method", "tips")
    source_state = getattr(wrapper.feedback, "state_dict", None)
    if callable(source_state):
        run["feedback_state"] = source_state()
    return {**wrapper.state_dict(), "run": run}


def _make_wrapper(
    method: str,
    env_id: str,
    teacher: str,
    seed: int,
    feedback: FeedbackSource | None,
    render_mode: str | None,
    quiet: bool,
    overrides: dict[str, Any] | None = None,
) -> Any:
    """The method's wrapper with the task's preset (and its simulated teacher).

    A :class:`~tips_gym.demonstrations.TrajectoryRecorder` goes directly on the env,
    under the method's wrapper.
    """
    common: dict[str, Any] = {
        "seed": seed,
        "feedback": feedback,
        "render_mode": render_mode,
        "wrap_env": TrajectoryRecorder,
        **(overrides or {}),
    }
    if method == "dcoach":
        return presets.make_dcoach(env_id, teacher, **common)
    if method == "teleop-action":
        return presets.make_teleop(env_id, "action", teacher, **common)
    if method == "teleop-state":
        return presets.make_teleop(env_id, "state", teacher, progress=not quiet, **common)
    return presets.make_wrapper(env_id, teacher, progress=not quiet, **common)


def _check_overrides(method: str, overrides: Any) -> dict[str, Any] | None:
    """Wrapper settings as plain JSON values, with their names checked for ``method``.

    Raises:
        ValueError: Not a dict of JSON values, or a setting the method's wrapper lacks.

    """
    if overrides is None:
        return None
    if not isinstance(overrides, dict) or not all(isinstance(k, str) for k in overrides):
        raise ValueError(f"overrides must be a dict of wrapper settings, got {overrides!r}")
    accepted = _accepted_settings(method)
    unknown = sorted(set(overrides) - accepted)
    if unknown:
        reserved = sorted(set(unknown) & _RESERVED)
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


def _accepted_settings(method: str) -> set[str]:
    from tips_gym.baselines.teleoperation import ActionTeleopWrapper, StateTeleopWrapper
    from tips_gym.dcoach import DCOACHWrapper

    classes: dict[str, tuple[Any, ...]] = {
        "tips": (TIPSWrapper,),
        "dcoach": (DCOACHWrapper,),
        "teleop-action": (ActionTeleopWrapper,),
        "teleop-state": (StateTeleopWrapper,),
    }
    names: set[str] = set()
    for cls in classes[method]:
        for klass in cls.__mro__:  # StateTeleopWrapper passes TIPS's on as **kwargs
            if klass in (TIPSWrapper, DCOACHWrapper, ActionTeleopWrapper, StateTeleopWrapper):
                names |= set(inspect.signature(klass.__init__).parameters)
    return names - _RESERVED


def _feedback_names(wrapper: Any) -> tuple[str, ...]:
    names = getattr(wrapper, "feedback_names", None)
    return tuple(names) if names is not None else tuple(wrapper.space.names)


def read_config(run: str | os.PathLike[str]) -> dict[str, Any]:
    """A run folder's ``config.json``, checked for the entries a run needs."""
    path = Path(run) / CONFIG
    if not path.is_file():
        raise ValueError(f"{run} is not a run folder: it has no {CONFIG}")
    try:
        config = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path} is not valid JSON: {exc}") from exc
    missing = [key for key in ("env_id", "teacher", "episodes", "seed") if key not in config]
    if missing:
        raise ValueError(f"{path} lacks the entries {missing}")
    return dict(config)


def _write_json(path: Path, data: dict[str, Any]) -> None:
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(data, indent=2) + "\n")
    os.replace(tmp, path)


def _check_positive(name: str, value: Any, minimum: int = 1) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ValueError(f"{name} must be an int >= {minimum}, got {value!r}")


def _slug(env_id: str) -> str:
    return env_id.replace("/", "_").replace(":", "_")


def _version() -> str:
    from tips_gym import __version__

    return __version__
