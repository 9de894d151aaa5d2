r"""Atomic file writes: a synced temporary file beside the target, renamed over it.

Every writer of a run folder, a checkpoint or a study's outputs goes through here, so a
crash (or Ctrl+C) leaves either the old file or the new one, never half of one:

1. the content goes to ``.<name>.<random>.tmp`` in the target's folder,
2. which is flushed and synced (``os.fsync``),
3. renamed over the target (``os.replace``, atomic on POSIX and Windows),
4. and the folder is synced so that the rename itself survives a power cut (where the
   operating system can open a folder; Windows cannot).

On any exception, ``KeyboardInterrupt`` included, the temporary file is removed and the
target is left as it was. Appending (:func:`append_text`) is not a replace: the appended
text is synced, and the folder too when the append created the file.

>>> import tempfile
>>> from pathlib import Path
>>> folder = Path(tempfile.mkdtemp())
>>> write_json(folder / "config.json", {"seed": 0})
>>> (folder / "config.json").read_text()
'{\n  "seed": 0\n}\n'
>>> with atomic_file(folder / "table.csv", "w", newline="") as handle:
...     _ = handle.write("a,b\r\n")
>>> sorted(p.name for p in folder.iterdir())
['config.json', 'table.csv']
"""

from __future__ import annotations

import contextlib
import json
import os
import secrets
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO, Any, Literal

__all__ = [
    "append_text",
    "atomic_file",
    "remove_temporaries",
    "save_figure",
    "write_bytes",
    "write_json",
    "write_text",
]

_FLAGS = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0)


@contextlib.contextmanager
def atomic_file(
    path: str | os.PathLike[str],
    mode: Literal["wb", "w"] = "wb",
    *,
    encoding: str = "utf-8",
    newline: str | None = None,
) -> Iterator[IO[Any]]:
    """A handle on a temporary file that replaces ``path`` when the block ends without error.

    For writers that stream into a file object (``np.savez``, ``csv``, ``torch.save``,
    ``Figure.savefig`` with an explicit ``format``).

    Args:
        path: The file to write; its folder must exist.
        mode: ``"wb"`` for bytes, ``"w"`` for text.
        encoding: The text encoding (text mode only).
        newline: As for :func:`open` (text mode only): ``""`` for ``csv``.

    Yields:
        The open temporary file.

    Raises:
        FileNotFoundError: When the folder of ``path`` does not exist.
        ValueError: For a mode other than ``"wb"`` and ``"w"``.

    """
    if mode not in ("wb", "w"):
        raise ValueError(f"mode must be 'wb' or 'w', got {mode!r}")
    path = Path(path)
    _check_folder(path)
    fd, tmp = _create_temporary(path)
    try:
        handle: IO[Any] = (
            os.fdopen(fd, "wb")
            if mode == "wb"
            else os.fdopen(fd, "w", encoding=encoding, newline=newline)
        )
    except BaseException:
        os.close(fd)
        tmp.unlink(missing_ok=True)
        raise
    try:
        with handle:
            yield handle
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException as exc:
        tmp.unlink(missing_ok=True)
        _name(exc, path)
        raise
    _sync_folder(path.parent)


def _name(exc: BaseException, path: Path) -> None:
    """Let an ``OSError`` (a full disk: ``ENOSPC``) name the file it failed to write."""
    if isinstance(exc, OSError) and exc.errno is not None and exc.filename is None:
        exc.filename = os.fspath(path)


def write_bytes(path: str | os.PathLike[str], data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (see the module doc)."""
    with atomic_file(path, "wb") as handle:
        handle.write(data)


def write_text(
    path: str | os.PathLike[str],
    text: str,
    *,
    encoding: str = "utf-8",
    newline: str | None = None,
) -> None:
    """Write ``text`` to ``path`` atomically; ``newline`` as for :func:`open`."""
    with atomic_file(path, "w", encoding=encoding, newline=newline) as handle:
        handle.write(text)


def write_json(
    path: str | os.PathLike[str],
    obj: Any,
    *,
    indent: int | None = 2,
    default: Callable[[Any], Any] | None = None,
) -> None:
    """Write ``obj`` as JSON (``indent`` spaces, a final newline) to ``path`` atomically.

    ``default`` converts what JSON cannot hold, as for :func:`json.dumps`.
    """
    write_text(path, json.dumps(obj, indent=indent, default=default) + "\n")


def save_figure(figure: Any, path: str | os.PathLike[str], **savefig: Any) -> None:
    """Save a matplotlib figure to ``path`` atomically.

    The format comes from the suffix of ``path``, as when ``savefig`` gets a file name
    (matplotlib's ``savefig.format`` setting without one).

    Args:
        figure: A :class:`matplotlib.figure.Figure` (anything with its ``savefig``).
        path: The image file; its folder must exist.
        **savefig: Passed on to ``figure.savefig`` (``dpi``, ...).

    """
    path = Path(path)
    with atomic_file(path) as handle:
        figure.savefig(handle, format=path.suffix[1:].lower() or None, **savefig)


def append_text(
    path: str | os.PathLike[str],
    text: str,
    *,
    encoding: str = "utf-8",
    newline: str | None = None,
) -> None:
    """Append ``text`` to ``path`` (created when missing) and sync it to disk.

    Not atomic: a crash can leave part of the text. Readers of appended files (the
    feedback log, ``metrics.csv``) treat a torn last line as never written.

    Raises:
        FileNotFoundError: When the folder of ``path`` does not exist.

    """
    path = Path(path)
    _check_folder(path)
    created = not path.exists()
    try:
        with path.open("a", encoding=encoding, newline=newline) as handle:
            handle.write(text)
            handle.flush()
            os.fsync(handle.fileno())
    except OSError as exc:
        _name(exc, path)
        raise
    if created:
        _sync_folder(path.parent)


def remove_temporaries(folder: str | os.PathLike[str], name: str | None = None) -> None:
    """Delete the temporary files a killed writer left in ``folder``.

    These are ``.<name>.<random>.tmp`` (this module's) and ``.<name>.tmp.<suffix>``
    (what releases before 0.2 left beside a figure).

    Args:
        folder: The folder to clean; nothing happens when it does not exist.
        name: Only the temporaries of this file name; all of them when ``None``.

    """
    folder = Path(folder)
    if not folder.is_dir():
        return
    stem = f".{name}." if name else ".*."
    for pattern in (f"{stem}*.tmp", f"{stem}tmp.*"):
        for stale in folder.glob(pattern):
            if stale.is_file():
                stale.unlink(missing_ok=True)


def _check_folder(path: Path) -> None:
    if not path.parent.is_dir():
        raise FileNotFoundError(
            f"cannot write {path}: its folder {path.parent} does not exist (create it first)"
        )


def _create_temporary(path: Path) -> tuple[int, Path]:
    """A new file ``.<name>.<random>.tmp`` beside ``path``, with the usual file mode."""
    for _ in range(100):
        tmp = path.with_name(f".{path.name}.{secrets.token_hex(4)}.tmp")
        try:
            return os.open(tmp, _FLAGS, 0o666), tmp  # the umask applies, as for open()
        except FileExistsError:
            continue
    raise FileExistsError(f"no free temporary file name beside {path}")


def _sync_folder(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:
        return  # Windows cannot open a folder; its renames are durable enough
    try:
        os.fsync(fd)
    except OSError:
        pass  # some file systems cannot sync a folder
    finally:
        os.close(fd)
