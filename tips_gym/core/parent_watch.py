"""Worker processes that end with their parent, and whether a recorded process still lives.

A pool's worker waits for jobs from its parent. When the parent is killed (``kill -9``,
an out-of-memory kill, a closed terminal), the operating system gives the worker to
another parent and it would wait forever. :func:`exit_with_parent`, called when a worker
starts, runs a daemon thread that looks at the worker's parent twice a second and ends
the worker at once when the parent it started with is gone.

:func:`identity` and :func:`is_gone` name a process by its id and start time, so that a
folder a process left behind can be proven orphaned: its process is gone, or its id now
belongs to another process (the ids are reused).

>>> me = identity()
>>> is_gone(me)
False
"""

from __future__ import annotations

import os
import threading
import time
from pathlib import Path
from typing import Any

__all__ = ["POLL_SECONDS", "exit_with_parent", "identity", "is_gone"]

#: How often a worker looks at its parent.
POLL_SECONDS = 0.5
#: The exit status of a worker whose parent died.
ORPHANED = 70

_watching = False


def exit_with_parent(parent: int | None = None) -> None:
    """End this process (status 70) soon after its parent dies; idempotent.

    Args:
        parent: The parent's process id as the parent gave it (``os.getpid()`` passed to
            the worker), so that a parent killed before the worker got here is seen too;
            default: the parent now.

    The watch is a daemon thread: it does not keep the process alive, and costs a
    wake-up twice a second.

    """
    global _watching
    if _watching:
        return
    _watching = True
    parent = os.getppid() if parent is None else int(parent)
    thread = threading.Thread(target=_watch, args=(parent,), name="tips-gym-parent", daemon=True)
    thread.start()


def _watch(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(POLL_SECONDS)
    os._exit(ORPHANED)  # no clean-up: the parent that would take the results is gone


def identity(pid: int | None = None) -> dict[str, Any]:
    """``{"pid", "started"}`` of a process (default: this one); ``started`` may be ``None``.

    ``started`` is the kernel's start time of the process (Linux: ``/proc/<pid>/stat``),
    ``None`` where the system does not tell it.
    """
    pid = os.getpid() if pid is None else int(pid)
    return {"pid": pid, "started": _start_time(pid)}


def is_gone(record: Any) -> bool:
    """Whether the process of an :func:`identity` record has certainly ended.

    ``True`` when no process has its id, or one does with another start time (the id
    was reused); ``False`` when it lives or that cannot be told (a record of another
    form, a system without start times).
    """
    if not isinstance(record, dict) or type(record.get("pid")) is not int or record["pid"] <= 0:
        return False
    pid = record["pid"]
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    except OSError:  # it exists, owned by another user
        pass
    started = _start_time(pid)
    return (
        started is not None and record.get("started") is not None and (started != record["started"])
    )


def _start_time(pid: int) -> int | None:
    """The start time of ``pid`` in clock ticks after boot (Linux), else ``None``."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = text[text.rfind(")") + 2 :].split()  # after the command, which may hold spaces
    try:
        return int(fields[19])  # field 22 of the file: starttime
    except (IndexError, ValueError):
        return None
