"""A killed study leaves no process running, and its store of shared fits goes next time."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tips_gym.core import fit_memo, parent_watch

linux = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads /proc (Linux)")

PROTOCOL = """
name = "orphans"
tasks = ["CartPole-v1"]

[[conditions]]
name = "tips"
method = "tips"
episodes = 20

[[conditions]]
name = "teleop"
method = "teleop-action"
episodes = 20
"""


def stat_fields(pid: int) -> list[str] | None:
    """``/proc/<pid>/stat`` after the command: state, parent, ... (None: no such process)."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return text[text.rfind(")") + 2 :].split()


def running(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie that nobody reaped has ended)."""
    fields = stat_fields(pid)
    return fields is not None and fields[0] not in ("Z", "X")


def children(pid: int) -> list[int]:
    """The processes whose parent is ``pid``."""
    out = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            fields = stat_fields(int(entry.name))
            if fields is not None and fields[1] == str(pid):
                out.append(int(entry.name))
    return out


def pool_workers(pid: int) -> list[int]:
    """The children of ``pid`` that multiprocessing spawned (pool workers, its tracker)."""
    found = []
    for child in children(pid):
        try:
            command = Path(f"/proc/{child}/cmdline").read_bytes()
        except OSError:
            continue
        if b"multiprocessing" in command:
            found.append(child)
    return found


def start(argv: list[str], tmp_path: Path) -> subprocess.Popen[bytes]:
    env = {**os.environ, "TMPDIR": str(tmp_path / "tmp")}
    (tmp_path / "tmp").mkdir(exist_ok=True)
    return subprocess.Popen(
        [sys.executable, "-m", "tips_gym.cli", *argv],
        cwd=tmp_path,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )


@linux
@pytest.mark.parametrize("command", ["reproduce", "study"])
def test_kill_9_of_a_two_worker_study_leaves_no_process_after_10_s(
    command: str, tmp_path: Path
) -> None:
    (tmp_path / "p.toml").write_text(PROTOCOL)
    argv = {
        "reproduce": ["reproduce", "--quick", "--workers", "2", "--out", "r", "--quiet"],
        "study": ["study", "run", "p.toml", "--simulate", "4", "--workers", "2", "--quiet"],
    }[command]
    parent = start(argv, tmp_path)
    try:
        deadline = time.monotonic() + 120
        workers: list[int] = []
        while time.monotonic() < deadline:  # two workers at their jobs, and the tracker
            assert parent.poll() is None, "the study ended before its workers were seen"
            time.sleep(0.2)
            workers = pool_workers(parent.pid)
            if len(workers) >= 3 and len(list(tmp_path.glob("*/**/config.json"))) >= 2:
                break
        assert len(workers) >= 3, workers
    finally:
        parent.send_signal(signal.SIGKILL)
        parent.wait()
    deadline = time.monotonic() + 10
    while any(running(p) for p in workers) and time.monotonic() < deadline:
        time.sleep(0.2)
    left = [p for p in workers if running(p)]
    for pid in left:  # leave nothing behind for the next test, then fail
        os.kill(pid, signal.SIGKILL)
    assert not left, f"still running 10 s after the parent was killed: {left}"
    if command == "reproduce":  # the killed study's store of fits is proven orphaned
        stores = list((tmp_path / "tmp").glob(fit_memo.PREFIX + "*"))
        assert len(stores) == 1
        assert fit_memo.remove_orphaned(tmp_path / "tmp") == stores
        assert not stores[0].exists()


@linux
def test_a_worker_ends_soon_after_its_parent_dies() -> None:
    child = (
        "import sys, time\n"
        "from tips_gym.core.parent_watch import exit_with_parent\n"
        "exit_with_parent(int(sys.argv[1]))\n"
        "time.sleep(60)\n"
    )
    middle = (  # starts the worker and ends at once: often before the worker's watch starts
        "import os, subprocess, sys\n"
        f"p = subprocess.Popen([sys.executable, '-c', {child!r}, str(os.getpid())],\n"
        "                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)\n"
        "print(p.pid, flush=True)\n"
    )
    out = subprocess.run([sys.executable, "-c", middle], capture_output=True, text=True, timeout=60)
    pid = int(out.stdout.strip())
    deadline = time.monotonic() + 30  # the worker imports tips_gym first
    while running(pid) and time.monotonic() < deadline:
        time.sleep(0.1)
    if running(pid):
        os.kill(pid, signal.SIGKILL)
        pytest.fail("the worker outlived its parent by 30 s")


def test_only_stores_whose_maker_is_gone_are_removed(tmp_path: Path) -> None:
    ended = subprocess.Popen([sys.executable, "-c", "pass"])
    ended.wait()
    gone = parent_watch.identity()
    gone["pid"] = ended.pid  # a process that has ended (and was reaped)
    stores = {}
    for name, record in {"gone": gone, "mine": parent_watch.identity(), "unsigned": None}.items():
        stores[name] = tmp_path / f"{fit_memo.PREFIX}{name}"
        stores[name].mkdir()
        (stores[name] / "fit.pt").write_bytes(b"x")
        if record is not None:
            (stores[name] / fit_memo.OWNER).write_text(json.dumps(record))
    reused = dict(parent_watch.identity(), started=-1)  # this pid, another start time
    stores["reused"] = tmp_path / f"{fit_memo.PREFIX}reused"
    stores["reused"].mkdir()
    (stores["reused"] / fit_memo.OWNER).write_text(json.dumps(reused))
    removed = fit_memo.remove_orphaned(tmp_path)
    # a reused id is told only where the system gives start times
    told = parent_watch.identity()["started"] is not None
    assert sorted(removed) == sorted([stores["gone"], *([stores["reused"]] if told else [])])
    assert stores["mine"].exists() and stores["unsigned"].exists()


def test_a_temporary_store_names_its_maker_and_is_removed_after(tmp_path: Path) -> None:
    with fit_memo.temporary_store() as folder:
        record = json.loads((Path(folder) / fit_memo.OWNER).read_text())
        assert record == parent_watch.identity()
        assert Path(folder).name.startswith(fit_memo.PREFIX)
    assert not Path(folder).exists()
