"""The run folder: its file names, ``config.json`` and ``metrics.csv``, checkpoint payloads."""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import os
import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from tips_gym.core import atomic
from tips_gym.core.config import SEED
from tips_gym.core.folder_lock import LOCK, folder_lock
from tips_gym.data.demonstrations import FOLDER as DEMONSTRATIONS
from tips_gym.feedback.replay import read_log

__all__ = [
    "CHECKPOINT",
    "CONFIG",
    "FIGURE",
    "LOG",
    "METRICS",
    "METRICS_FILE",
    "MODEL",
    "MetricsFile",
    "check_history",
    "check_out",
    "check_positive",
    "checkpoint_payload",
    "feedback_names",
    "model_payload",
    "read_config",
    "read_metrics",
    "slug",
    "source_state",
    "unexpected_files",
    "writing",
]

CONFIG, METRICS_FILE, LOG, CHECKPOINT, FIGURE, MODEL = (
    "config.json",
    "metrics.csv",
    "feedback.jsonl",
    "checkpoint.pt",
    "learning_curve.png",
    "model.json",
)

#: The columns of ``metrics.csv``, one row per finished episode.
METRICS = [
    "episode", "return", "normalised_return", "steps", "feedback_steps", "feedback_rate",
    "fdm_loss", "policy_loss", "demonstrations", "skipped_nonfinite", "seconds",
    "eval_return_mean", "eval_return_std", "eval_normalised_return",
]  # fmt: skip


class MetricsFile:
    """``metrics.csv``: one row per finished episode, flushed to disk as it is written."""

    def __init__(self, path: Path, keep: int) -> None:
        self.path = path
        rows = self.read(path)[:keep]
        self._rewrite(rows)

    @staticmethod
    def read(path: Path) -> list[dict[str, str]]:
        """The checked rows of ``path`` (``read_metrics``; none when it is missing)."""
        if not path.exists():
            return []
        return read_metrics(path, torn_last=True)[0]

    def _rewrite(self, rows: list[dict[str, str]]) -> None:
        with atomic.atomic_file(self.path, "w", newline="") as handle:
            writer = csv.DictWriter(handle, METRICS)
            writer.writeheader()
            writer.writerows(rows)

    def append(self, row: dict[str, Any]) -> None:
        """Write one episode's row and sync it to disk."""
        values = {key: _cell(row.get(key)) for key in METRICS}
        line = io.StringIO()
        csv.DictWriter(line, METRICS).writerow(values)
        atomic.append_text(self.path, line.getvalue(), newline="")


def _cell(value: Any) -> Any:
    if value is None:
        return ""
    if isinstance(value, float):
        return "" if math.isnan(value) else f"{value:.6g}"
    return value


def read_config(run: str | os.PathLike[str]) -> dict[str, Any]:
    """A run folder's ``config.json``, checked for the entries a run needs."""
    path = Path(run) / CONFIG
    if not path.is_file():
        raise ValueError(f"{run} is not a run folder: it has no {CONFIG}")
    try:
        config = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path} is not valid JSON: {exc}") from exc
    if not isinstance(config, dict):
        raise ValueError(f"{path} is not a run's configuration (not a JSON object)")
    missing = [key for key in ("env_id", "teacher", "episodes", "seed") if key not in config]
    if missing:
        raise ValueError(f"{path} lacks the entries {missing}")
    for key in ("env_id", "teacher"):
        if not isinstance(config[key], str) or not config[key]:
            raise ValueError(f"{path}: {key} must be a non-empty string, got {config[key]!r}")
    try:
        check_positive("episodes", config["episodes"])
        SEED("seed", config["seed"])
        check_positive("eval_episodes", config.get("eval_episodes", 0), minimum=0)
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from exc
    names = config.get("feedback_space", [])
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        raise ValueError(f"{path}: feedback_space must be a list of names, got {names!r}")
    return dict(config)


def check_positive(name: str, value: Any, minimum: int = 1) -> None:
    """Raise ``ValueError`` naming ``name`` unless ``value`` is an int >= ``minimum``."""
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ValueError(f"{name} must be an int >= {minimum}, got {value!r}")


def slug(env_id: str) -> str:
    """``env_id`` as a file name (``/`` and ``:`` become ``_``)."""
    return env_id.replace("/", "_").replace(":", "_")


def feedback_names(wrapper: Any) -> tuple[str, ...]:
    """The names of a teaching wrapper's feedback coordinates."""
    names = getattr(wrapper, "feedback_names", None)
    return tuple(names) if names is not None else tuple(wrapper.space.names)


def model_payload(wrapper: Any) -> dict[str, Any] | None:
    """``model.json``: the wrapper's model-learning report with ``e`` (``None``: no FDM)."""
    report = getattr(wrapper, "model_report", None)
    if report is None:
        return None
    return report.to_dict(wrapper.error_constant)


def checkpoint_payload(
    wrapper: Any, config: dict[str, Any], feedback_state: Any = None
) -> dict[str, Any]:
    """The wrapper's state, the run's description and, if it has one, the source's state.

    ``feedback_state``: the source's state taken earlier (default: the source's now).
    """
    run = {key: config[key] for key in ("env_id", "teacher", "seed")}
    run["method"] = config.get("method", "tips")
    if config.get("preset"):
        run["preset"] = config["preset"]  # where a preset from outside tips_gym comes from
    if feedback_state is None:
        feedback_state = source_state(wrapper)
    if feedback_state is not None:
        run["feedback_state"] = feedback_state
    return {**wrapper.state_dict(), "run": run}


def source_state(wrapper: Any) -> Any:
    """The feedback source's ``state_dict()``, or ``None`` when it has none."""
    state_dict = getattr(wrapper.feedback, "state_dict", None)
    return state_dict() if callable(state_dict) else None


def read_metrics(
    path: str | os.PathLike[str], *, torn_last: bool = False
) -> tuple[list[dict[str, str]], str | None]:
    """The rows of a ``metrics.csv``, every line checked; and a torn last line, if any.

    Args:
        path: The file.
        torn_last: Accept a last line cut short by a crash (it does not end the file
            with a line break) and return its text instead of refusing it.

    Raises:
        ValueError: Naming the file and line: no header or another one, a row with
            another number of fields, an ``episode`` out of order, a count or a
            number that does not parse.

    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"no {METRICS_FILE} at {path}")
    with path.open(newline="") as handle:
        text = handle.read()
    lines = text.splitlines(keepends=True)
    if not lines or next(csv.reader([lines[0]]), None) != METRICS:
        raise ValueError(
            f"{path}, line 1: not the header of {METRICS_FILE} (expected the columns "
            f"{','.join(METRICS)})"
        )
    rows: list[dict[str, str]] = []
    torn = None
    for number, line in enumerate(lines[1:], start=2):
        if torn_last and number == len(lines) and not line.endswith("\n"):
            torn = line
            break
        fields = next(csv.reader([line]), [])
        if len(fields) != len(METRICS):
            raise ValueError(
                f"{path}, line {number} has {len(fields)} fields, expected {len(METRICS)}: "
                f"{line.strip()[:80]!r}"
            )
        row = dict(zip(METRICS, fields, strict=True))
        problem = _row_problem(row, len(rows))
        if problem:
            raise ValueError(f"{path}, line {number}: {problem}")
        rows.append(row)
    return rows, torn


_COUNTS = ("episode", "steps", "feedback_steps", "demonstrations", "skipped_nonfinite")
_NUMBERS = ("return", "normalised_return", "feedback_rate", "seconds")


def _row_problem(row: dict[str, str], index: int) -> str | None:
    for key in _COUNTS:
        if not row[key].isdigit():
            return f"{key} must be a count, got {row[key]!r}"
    if int(row["episode"]) != index:
        return f"episode {row['episode']} where episode {index} comes next"
    if int(row["steps"]) < 1 or int(row["feedback_steps"]) > int(row["steps"]):
        return f"steps {row['steps']} and feedback_steps {row['feedback_steps']} do not fit"
    for key in METRICS:
        if key in _COUNTS or (not row[key] and key not in _NUMBERS):
            continue
        try:
            value = float(row[key])
        except ValueError:
            return f"{key} must be a number, got {row[key]!r}"
        if not math.isfinite(value):
            return f"{key} must be finite, got {row[key]!r}"
    return None


def check_out(out: Any) -> Path:
    """A new run folder's path: not empty text, not a file, not a folder of other files.

    Raises:
        ValueError: Saying what ``out`` is and what is accepted.

    """
    if not isinstance(out, str | os.PathLike) or not os.fspath(out).strip():
        raise ValueError(
            f"the run folder must be a path, got {out!r} (an empty path would write the run "
            "into the current folder)"
        )
    run = Path(out)
    if run.exists() and not run.is_dir():
        raise ValueError(f"{run} is a file, not a run folder; choose another --out")
    return run


def unexpected_files(run: Path) -> list[str]:
    """What a folder holds besides its lock file and temporaries (a fresh run has none)."""
    if not run.is_dir():
        return []
    return sorted(
        p.name for p in run.iterdir() if p.name != LOCK and not _TEMPORARY.fullmatch(p.name)
    )


_TEMPORARY = re.compile(r"\..+\.tmp(\.\w+)?")


def check_history(run: Path, done: int, names: list[str] | None) -> list[str]:
    """Check that a run's files hold the history of its checkpoint's ``done`` episodes.

    Nothing is written. What resuming will drop (rows, log lines and recorded episodes of
    an episode interrupted before its checkpoint, a torn last line) is returned, one
    sentence each.

    Raises:
        ValueError: When history is lost: rows or log lines of checkpointed episodes
            are missing, or finished episodes are recorded without a checkpoint.

    """
    repairs: list[str] = []
    metrics, log = run / METRICS_FILE, run / LOG
    rows, torn = read_metrics(metrics, torn_last=True) if metrics.exists() else ([], None)
    if len(rows) > done + 1:  # more than the one episode a crash may interrupt while saved
        held = f"holds {done} episode(s)" if (run / CHECKPOINT).exists() else "is missing"
        raise ValueError(
            f"{run} has {len(rows)} finished episodes in {METRICS_FILE}, but its {CHECKPOINT} "
            f"{held}: the models and the policy of the later episodes are lost, and resuming "
            f"would teach them again over their records. Restore {CHECKPOINT}, or teach a new run"
        )
    if done and not metrics.exists():
        raise ValueError(
            f"{run} has no {METRICS_FILE}, but its checkpoint holds {done} episode(s): their "
            f"rows are lost; restore {METRICS_FILE} from a copy to resume it"
        )
    if len(rows) < done:
        raise ValueError(
            f"{metrics} has {len(rows)} row(s), but the checkpoint holds {done} episodes: rows "
            f"are lost; restore {METRICS_FILE} from a copy to resume it"
        )
    if torn is not None:
        repairs.append(f"dropped the torn last line of {METRICS_FILE}: {torn.strip()!r}")
    if len(rows) > done:
        repairs.append(
            f"dropped the {METRICS_FILE} row(s) of episode(s) {done}..{len(rows) - 1}, written "
            "before an interruption while their checkpoint was saved"
        )
    repairs += _check_log(run, log, done, names, [int(r["steps"]) for r in rows[:done]])
    later = [
        p.name
        for p in (run / DEMONSTRATIONS).glob("episode-*.npz")
        if p.stem[len("episode-") :].isdigit() and int(p.stem[len("episode-") :]) >= done
    ]
    if later:
        repairs.append(f"dropped the recorded episode(s) {', '.join(sorted(later))}")
    return repairs


def _check_log(
    run: Path, log: Path, done: int, names: list[str] | None, steps: list[int]
) -> list[str]:
    if not log.exists():
        if done:
            raise ValueError(
                f"{run} has no {LOG}, but its checkpoint holds {done} episode(s): their "
                f"feedback is lost (the run could not be replayed); restore {LOG} to resume it"
            )
        return []
    parsed = read_log(log, names)
    ended = len(parsed["ended"])
    if ended < done:
        raise ValueError(
            f"{log} ends {ended} episode(s), but the checkpoint holds {done}: feedback is lost; "
            f"restore {LOG} to resume the run"
        )
    read_log(log, names, [*steps, *(parsed["ended"][e] for e in range(done, ended))])
    repairs = []
    if ended > done:
        repairs.append(f"dropped the {LOG} lines of episode(s) {done}..{ended - 1}")
    if parsed["unfinished"]:
        repairs.append(
            f"dropped {len(parsed['unfinished'])} line(s) of an unfinished episode from {LOG} "
            f"(lines {parsed['unfinished'][0]}..{parsed['unfinished'][-1]})"
        )
    return repairs


@contextlib.contextmanager
def writing(run: Path, operation: str) -> Iterator[Path]:
    """Hold the run folder's lock for the block (one writer).

    What killed writers left (temporary files of the run's atomic writes) is deleted
    first: with the lock held, nobody else is writing them.

    Raises:
        tips_gym.core.folder_lock.FolderLockedError: Naming the process that writes it.

    """
    with folder_lock(run, operation=operation):
        for folder in (run, run / DEMONSTRATIONS):
            atomic.remove_temporaries(folder)
        yield run
