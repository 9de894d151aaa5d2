"""Killed at each write of an episode's end, a run resumes to exactly the uninterrupted run.

A child process teaches with the atomic-write helpers patched so that the process dies
(``os._exit``, no cleanup, as SIGKILL) at the chosen write: halfway through an append
(``metrics.csv``, ``feedback.jsonl``: a torn line) or after the temporary file is
written but before it replaces the target (demonstrations, checkpoint, figure: a
temporary file is left). The next command must resume to the same files as a run that
was never interrupted and leave no temporary file behind.
"""

from __future__ import annotations

import csv
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tips_gym import runs
from tips_gym.core.checkpoint import load_checkpoint

SETTINGS: dict[str, Any] = {
    "env_id": "CartPole-v1",
    "episodes": 2,
    "seed": 11,
    "quiet": True,
    "overrides": {"n_exploration_steps": 100, "fdm_initial_updates": 20,
                  "fdm_updates_per_episode": 5},
}  # fmt: skip

CHILD = textwrap.dedent(
    """
    import contextlib, os, sys
    from pathlib import Path
    from tips_gym import runs
    from tips_gym.core import atomic

    target, nth, out, settings = sys.argv[1], int(sys.argv[2]), sys.argv[3], eval(sys.argv[4])
    seen = []
    real_append, real_atomic = atomic.append_text, atomic.atomic_file

    def due(path):
        seen.append(Path(path).name)
        return seen.count(target) == nth and Path(path).name == target

    def append_text(path, text, **kw):
        if due(path):
            real_append(path, text[: len(text) // 2], **kw)
            os._exit(9)
        return real_append(path, text, **kw)

    @contextlib.contextmanager
    def atomic_file(path, mode="wb", **kw):
        kill = due(path)
        with real_atomic(path, mode, **kw) as handle:
            yield handle
            if kill:
                handle.flush()
                os._exit(9)

    atomic.append_text, atomic.atomic_file = append_text, atomic_file
    runs.teach(out=out, **settings)
    """
)

#: (the file whose write is killed, which write of it): each write of the second
#: episode's end, then the figure drawn when the command ends.
KILLS = [
    ("metrics.csv", 3),  # the rewrite at the start, episode 0's row, episode 1's row
    ("feedback.jsonl", 3),  # the header, episode 0, episode 1
    ("episode-000001.npz", 1),
    ("checkpoint.pt", 2),
    ("learning_curve.png", 1),
]


@pytest.fixture(scope="module")
def straight(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return runs.teach(out=tmp_path_factory.mktemp("straight") / "run", **SETTINGS)


def rows(run: Path) -> list[dict[str, str]]:
    with (run / "metrics.csv").open(newline="") as handle:
        return [{k: v for k, v in r.items() if k != "seconds"} for r in csv.DictReader(handle)]


def temporaries(run: Path) -> list[str]:
    return [p.name for p in run.rglob("*") if ".tmp" in p.name or p.name == ".tips_gym.lock"]


@pytest.mark.parametrize(("target", "nth"), KILLS, ids=[k[0] for k in KILLS])
def test_a_kill_at_each_write_resumes_identically(
    target: str, nth: int, straight: Path, tmp_path: Path
) -> None:
    run = tmp_path / "run"
    child = subprocess.run(
        [sys.executable, "-c", CHILD, target, str(nth), str(run), repr(SETTINGS)],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert child.returncode == 9, child.stderr  # killed where it was meant to be
    if target not in ("metrics.csv", "feedback.jsonl"):
        assert temporaries(run), "the kill left no temporary file to clean up"

    said: list[str] = []
    runs.resume(run, quiet=True, echo=said.append)

    assert temporaries(run) == []
    assert rows(run) == rows(straight)
    assert (run / "feedback.jsonl").read_bytes() == (straight / "feedback.jsonl").read_bytes()
    for episode in (0, 1):
        name = f"demonstrations/episode-{episode:06d}.npz"
        with np.load(run / name) as got, np.load(straight / name) as want:
            assert sorted(got.files) == sorted(want.files)
            for key in want.files:
                np.testing.assert_array_equal(got[key], want[key])
    got, want = load_checkpoint(run / "checkpoint.pt"), load_checkpoint(straight / "checkpoint.pt")
    assert got["counters"] == want["counters"]
    assert (run / "learning_curve.png").exists()
    if target in ("metrics.csv", "feedback.jsonl"):
        assert any(line.startswith("repaired") for line in said), said
