"""One writer per run folder: a second command on a folder in use exits 2 naming the first."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from tips_gym.cli.main import main
from tips_gym.core.folder_lock import LOCK, FolderLockedError, folder_lock


def teach_command(run: Path, episodes: int) -> list[str]:
    return [
        sys.executable, "-m", "tips_gym.cli", "teach", "CartPole-v1", "--quiet",
        "--episodes", str(episodes), "--seed", "5", "--out", str(run),
    ]  # fmt: skip


def wait_for_lock(process: subprocess.Popen[str], run: Path) -> dict[str, object]:
    """The holder's record in the lock file, once the process has written it (<= 180 s)."""
    deadline = time.monotonic() + 180
    while time.monotonic() < deadline:
        assert process.poll() is None, process.communicate()
        try:
            return dict(json.loads((run / LOCK).read_text()))
        except (OSError, ValueError):
            time.sleep(0.05)
    raise AssertionError("the first process took no lock within 180 s")


def wait_for(process: subprocess.Popen[str], path: Path) -> None:
    """Return once ``path`` exists, while ``process`` runs (<= 180 s)."""
    deadline = time.monotonic() + 180
    while not path.exists():
        assert process.poll() is None, process.communicate()
        assert time.monotonic() < deadline, f"{path} was not written within 180 s"
        time.sleep(0.01)


def test_a_second_writer_of_a_run_folder_exits_2_naming_the_first(
    tmp_path: Path, taught_run: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = tmp_path / "run"
    first = subprocess.Popen(
        teach_command(run, 3), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    try:
        holder = wait_for_lock(first, run)
        # stopped once its run folder has a config (what --resume reads first), the holder
        # keeps its lock for as long as the checks below take, however busy the machine
        # (a 3-episode teach holds it for a few seconds only)
        wait_for(first, run / "config.json")
        first.send_signal(signal.SIGSTOP)
        assert holder["pid"] == first.pid and holder["operation"] == "teach"
        assert "teach CartPole-v1" in str(holder["command"])

        # the same command in a second real process
        second = subprocess.run(teach_command(run, 3), capture_output=True, text=True, timeout=300)
        assert second.returncode == 2, second.stderr
        lines = second.stderr.strip().splitlines()
        assert len(lines) == 1 and f"pid {first.pid}" in lines[0], second.stderr
        assert "teach CartPole-v1" in lines[0] and "started" in lines[0]

        # --resume, replay --out and reproduce --out on the folder in use (from this process)
        for argv in (
            ["teach", "--resume", str(run), "--quiet"],
            ["replay", str(taught_run), "--out", str(run), "--quiet"],
            ["reproduce", "--quick", "--envs", "CartPole-v1", "--methods", "tips",
             "--out", str(run), "--quiet"],
        ):  # fmt: skip
            assert main(argv) == 2, argv
            err = capsys.readouterr().err.strip().splitlines()
            assert len(err) == 1 and f"pid {first.pid}" in err[0], (argv, err)

        first.send_signal(signal.SIGCONT)
        out, err = first.communicate(timeout=600)
    finally:
        if first.poll() is None:
            first.kill()
            first.wait()
    assert first.returncode == 0, err
    with (run / "metrics.csv").open(newline="") as handle:
        assert [int(r["episode"]) for r in csv.DictReader(handle)] == [0, 1, 2]
    ends = [
        json.loads(line)["episode"] for line in (run / "feedback.jsonl").open() if '"end"' in line
    ]
    assert ends == [0, 1, 2]  # one writer: nothing interleaved
    assert not (run / LOCK).exists()  # released and removed by the holder
    assert not (run / "plan.json").exists()  # the refused study wrote nothing


def test_the_lock_is_released_when_its_holder_is_killed(tmp_path: Path) -> None:
    folder = tmp_path / "run"
    holder = subprocess.Popen(
        [sys.executable, "-c",
         "import sys, time; from tips_gym.core.folder_lock import folder_lock\n"
         f"with folder_lock({str(folder)!r}, operation='teach'):\n"
         "    print('held', flush=True); time.sleep(600)"],
        stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "held"
        with pytest.raises(FolderLockedError, match=f"pid {holder.pid}"):
            with folder_lock(folder, operation="resume"):
                pass
        holder.kill()
        holder.wait(timeout=30)
    finally:
        if holder.poll() is None:
            holder.kill()
            holder.wait()
        assert holder.stdout is not None
        holder.stdout.close()
    assert (folder / LOCK).exists()  # a stale file: SIGKILL deletes nothing
    with folder_lock(folder, operation="resume"):  # ...but the OS released the lock
        assert json.loads((folder / LOCK).read_text())["pid"] == os.getpid()
    assert not (folder / LOCK).exists()


def test_the_lock_is_reentrant_in_one_process_and_leaves_no_trace(tmp_path: Path) -> None:
    folder = tmp_path / "new" / "run"
    with folder_lock(folder, operation="replay"), folder_lock(folder, operation="teach"):
        assert (folder / LOCK).exists()
    assert not (tmp_path / "new").exists()  # created for the lock, empty: removed


def test_a_waiting_lock_says_it_waits_takes_the_lock_once_free_and_has_a_bound(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = tmp_path / "study"
    holder = subprocess.Popen(
        [sys.executable, "-c",
         "import sys, time; from tips_gym.core.folder_lock import folder_lock\n"
         f"with folder_lock({str(folder)!r}, operation='assign'):\n"
         "    print('held', flush=True); sys.stdin.readline()"],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "held"
        started = time.monotonic()
        with pytest.raises(FolderLockedError, match=r"after waiting 0\.3 s"):
            with folder_lock(folder, operation="assign", wait=0.3):
                pass
        assert 0.3 <= time.monotonic() - started < 5
        assert holder.stdin is not None
        threading.Timer(1.5, lambda: (holder.stdin.write("go\n"), holder.stdin.flush())).start()
        with folder_lock(folder, operation="assign", wait=30):  # taken once the holder ends
            assert json.loads((folder / LOCK).read_text())["pid"] == os.getpid()
        assert "tips-gym: waiting up to 30 s for" in capsys.readouterr().err
    finally:
        if holder.poll() is None:
            holder.kill()
        holder.wait()
        for stream in (holder.stdin, holder.stdout):
            if stream is not None:
                stream.close()
