"""Progress bars fit for a terminal and for a log: one constructor for every bar.

On a terminal (or in a notebook) a bar is tqdm's usual animated one. When the stream
is not a terminal (a CI log, a file, a pipe), a bar writes plain lines instead: one
every :data:`LOG_INTERVAL` seconds while it runs and a summary line when it closes,
each with the count, the total, the elapsed time and the estimate of the time left.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Iterable
from typing import IO, Any

from tqdm import auto as tqdm_auto
from tqdm import autonotebook as tqdm_notebook
from tqdm import std as tqdm_std

__all__ = ["LOG_INTERVAL", "bar", "is_terminal"]

#: Seconds between two lines of a bar written into a log.
LOG_INTERVAL = 30.0


def is_terminal(stream: Any) -> bool:
    """Whether ``stream`` is an interactive terminal (False for files, pipes, captures)."""
    isatty = getattr(stream, "isatty", None)
    try:
        return bool(isatty()) if callable(isatty) else False
    except (ValueError, OSError):  # a closed stream
        return False


def bar(
    iterable: Iterable[Any] | None = None,
    *,
    total: float | None = None,
    desc: str | None = None,
    unit: str = "it",
    enabled: bool = True,
    leave: bool = True,
    initial: float = 0,
    file: IO[str] | None = None,
) -> Any:
    """A tqdm bar over ``iterable`` (or updated by hand up to ``total``).

    Args:
        iterable: What to iterate over; its length is the total when it has one.
        total: The expected count when ``iterable`` has no length (or is None).
        desc: The bar's label.
        unit: What one count is (``"episode"``, ``"step"``).
        enabled: False shows nothing (a ``quiet`` or ``progress=False`` option).
        leave: Keep the finished bar on a terminal (a log always keeps its summary line).
        initial: The count to start from.
        file: The stream to write to (default ``sys.stderr``).

    Returns:
        A ``tqdm`` instance: iterate it, or call ``update``, ``set_postfix`` and ``close``.

    """
    stream = sys.stderr if file is None else file
    options: dict[str, Any] = {
        "total": total,
        "desc": desc,
        "unit": unit,
        "disable": not enabled,
        "initial": initial,
    }
    notebook = tqdm_notebook.tqdm is not tqdm_std.tqdm and file is None  # a Jupyter kernel
    if notebook or is_terminal(stream):
        return tqdm_auto.tqdm(iterable, leave=leave, file=file, **options)
    return _LogBar(iterable, file=_Lines(stream), **options)


class _Lines:
    """A stream for a log: tqdm's carriage-return redraws become whole lines."""

    def __init__(self, stream: IO[str]) -> None:
        self._stream = stream

    def write(self, text: str) -> int:
        line = text.replace("\r", "").strip()
        if line:
            self._stream.write(line + "\n")
        return len(text)

    def flush(self) -> None:
        flush = getattr(self._stream, "flush", None)
        if callable(flush):
            flush()


class _LogBar(tqdm_std.tqdm):
    """A bar that writes a line every LOG_INTERVAL seconds and a summary when closed."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self._last_line = time.monotonic()
        self._written = kwargs.get("initial", 0)  # the count of the last line written
        self._closing = False
        super().__init__(*args, ascii=True, leave=True, mininterval=1.0, **kwargs)

    def display(self, msg: str | None = None, pos: int | None = None) -> bool:
        """Write the bar as one line: at most every LOG_INTERVAL seconds, and at the end."""
        if msg is not None:  # tqdm clearing its line: nothing to clear in a log
            return True
        if self.n == self._written:  # nothing new since the last line (or the start)
            return True
        now = time.monotonic()
        if not self._closing and now - self._last_line < LOG_INTERVAL:
            return True
        self._last_line, self._written = now, self.n
        return bool(super().display(msg, pos))

    def close(self) -> None:
        """Write the summary line and close."""
        self._closing = True
        super().close()
