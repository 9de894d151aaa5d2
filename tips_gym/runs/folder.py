"""The run folder: its file names, ``config.json`` and ``metrics.csv``, checkpoint payloads."""

from __future__ import annotations

import csv
import io
import json
import math
import os
from pathlib import Path
from typing import Any

from tips_gym.core import atomic

__all__ = [
    "CHECKPOINT",
    "CONFIG",
    "FIGURE",
    "LOG",
    "METRICS",
    "METRICS_FILE",
    "MetricsFile",
    "check_positive",
    "checkpoint_payload",
    "feedback_names",
    "read_config",
    "slug",
]

CONFIG, METRICS_FILE, LOG, CHECKPOINT, FIGURE = (
    "config.json",
    "metrics.csv",
    "feedback.jsonl",
    "checkpoint.pt",
    "learning_curve.png",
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
        """The rows of the file at ``path`` (none when it does not exist)."""
        if not path.exists():
            return []
        with path.open(newline="") as handle:
            return list(csv.DictReader(handle))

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
    missing = [key for key in ("env_id", "teacher", "episodes", "seed") if key not in config]
    if missing:
        raise ValueError(f"{path} lacks the entries {missing}")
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


def checkpoint_payload(wrapper: Any, config: dict[str, Any]) -> dict[str, Any]:
    """The wrapper's state, the run's description and, if it has one, the source's state."""
    run = {key: config[key] for key in ("env_id", "teacher", "seed")}
    run["method"] = config.get("method", "tips")
    if config.get("preset"):
        run["preset"] = config["preset"]  # where a preset from outside tips_gym comes from
    source_state = getattr(wrapper.feedback, "state_dict", None)
    if callable(source_state):
        run["feedback_state"] = source_state()
    return {**wrapper.state_dict(), "run": run}
