"""One writer per folder: an exclusive lock on a file in the folder, held for a whole command.

A run folder (or a study folder) has one writer at a time. :func:`folder_lock` takes an
exclusive ``fcntl.flock`` on ``<folder>/.tips_gym.lock`` and writes who holds it (process
id, command line, start time) into that file; a second process that asks for the lock is
refused with :class:`FolderLockedError` naming the first: at once, or after waiting up to
``wait`` seconds for it (a lock held only for a moment, such as a study's assignments,
says on stderr that it waits when the wait grows past a second). The operating system
releases the lock when the holder's process ends, however it ends (SIGKILL included), so
a stale lock file never blocks anyone: the next command takes the lock over. On a normal
release the lock file is deleted, and a folder the lock itself created is removed again
when it stayed empty, so a command that fails before writing anything leaves no trace.

Within one process the lock is re-entrant (a replay teaching into its folder holds it
once). Where ``fcntl`` does not exist (Windows), no lock is taken.

>>> import tempfile
>>> from pathlib import Path
>>> folder = Path(tempfile.mkdtemp()) / "run"
>>> with folder_lock(folder, operation="teach"):
...     (folder / LOCK).exists()
True
>>> folder.exists()  # created for the lock, left empty: removed again
False
"""

from __future__ import annotations

import contextlib
import json
import os
import shlex
import sys
import time
from collections.abc import Iterator
from datetime import datetime, timezone
from pathlib import Path

try:
    import fcntl
except ImportError:  # pragma: no cover - Windows
    fcntl = None  # type: ignore[assignment]

__all__ = ["LOCK", "FolderLockedError", "folder_lock"]

#: The lock file's name inside the locked folder.
LOCK = ".tips_gym.lock"

_held: dict[Path, int] = {}


class FolderLockedError(ValueError):
    """Another process is writing the folder (the message names it)."""


@contextlib.contextmanager
def folder_lock(
    folder: str | os.PathLike[str], *, operation: str, wait: float = 0.0
) -> Iterator[Path]:
    """Hold the folder's exclusive lock for the block (creating the folder when missing).

    Args:
        folder: The run or study folder.
        operation: What the holder does (``"teach"``, ``"resume"``, ...), written into
            the lock file for whoever is refused.
        wait: Seconds to wait for a lock another process holds (default: refuse at once).

    Yields:
        The folder.

    Raises:
        FolderLockedError: When another process holds the lock (past ``wait``).

    """
    folder = Path(folder)
    key = folder.absolute()
    if key in _held:
        _held[key] += 1
        try:
            yield folder
        finally:
            _held[key] -= 1
        return
    created = _make_folder(folder)
    try:
        fd = _acquire(folder, operation, wait)
    except BaseException:
        _remove_empty(created)
        raise
    _held[key] = 1
    try:
        yield folder
    finally:
        del _held[key]
        _release(folder, fd)
        _remove_empty(created)


def _make_folder(folder: Path) -> list[Path]:
    """Create ``folder`` and its missing parents; return the ones created, deepest first."""
    missing = [p for p in (folder, *folder.parents) if not p.exists()]
    folder.mkdir(parents=True, exist_ok=True)
    return missing


def _remove_empty(created: list[Path]) -> None:
    for path in created:
        try:
            path.rmdir()
        except OSError:
            return  # not empty: something was written, keep it


def _acquire(folder: Path, operation: str, wait: float = 0.0) -> int:
    path = folder / LOCK
    if fcntl is None:  # pragma: no cover - Windows
        return -1
    deadline = time.monotonic() + wait
    for _ in range(100):
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
        except FileNotFoundError:  # the holder we waited for removed the folder it made
            folder.mkdir(parents=True, exist_ok=True)
            continue
        _lock(fd, folder, wait, deadline)
        try:
            current = os.stat(path).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            current = False
        if current:  # not a file a releasing holder deleted meanwhile
            _describe(fd, operation)
            return fd
        os.close(fd)
    raise FolderLockedError(f"{folder}: could not take its lock {path}")  # pragma: no cover


def _lock(fd: int, folder: Path, wait: float, deadline: float) -> None:
    """Lock ``fd``, waiting until ``deadline``; past it, close ``fd`` and refuse."""
    said = False
    while True:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            return
        except BlockingIOError:
            left = deadline - time.monotonic()
        if left <= 0:
            holder = _holder(fd)
            os.close(fd)
            waited = f" after waiting {wait:g} s" if wait > 0 else ""
            raise FolderLockedError(
                f"{folder} is being written by another process ({holder}){waited}; one "
                "folder takes one writer at a time: wait until that command ends, or stop it"
            )
        if not said and wait - left > 1.0:
            said = True
            print(
                f"tips-gym: waiting up to {wait:g} s for {folder}, which another process is "
                f"writing ({_holder(fd)})",
                file=sys.stderr,
            )
        time.sleep(min(0.02, left))


def _describe(fd: int, operation: str) -> None:
    record = {
        "pid": os.getpid(),
        "operation": operation,
        "command": shlex.join([Path(sys.argv[0]).name, *sys.argv[1:]]) if sys.argv else "",
        "started": datetime.now(timezone.utc).isoformat(timespec="seconds"),
    }
    os.ftruncate(fd, 0)
    os.pwrite(fd, (json.dumps(record) + "\n").encode(), 0)


def _holder(fd: int) -> str:
    """Who holds the lock, from the lock file (written right after it was taken)."""
    for _ in range(50):
        try:
            record = json.loads(os.pread(fd, 4096, 0).decode())
            return (
                f"pid {record['pid']}, {record['operation']}, `{record['command']}`, "
                f"started {record['started']}"
            )
        except (ValueError, KeyError, TypeError):
            time.sleep(0.02)  # the holder has not written its record yet
    return "a process that has not said who it is"


def _release(folder: Path, fd: int) -> None:
    if fd < 0:  # pragma: no cover - Windows
        return
    try:
        (folder / LOCK).unlink(missing_ok=True)  # while still holding it: see _acquire
    finally:
        os.close(fd)
