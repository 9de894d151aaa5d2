"""Atomic writes: the content arrives whole or not at all, synced, and nothing is left over."""

from __future__ import annotations

import csv
import json
import os
import stat
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from tips_gym.core import atomic

OLD = b"the old content\n"

WRITERS: dict[str, Callable[[Path], None]] = {
    "write_bytes": lambda p: atomic.write_bytes(p, b"\x00new bytes\xff"),
    "write_text": lambda p: atomic.write_text(p, "new text\n"),
    "write_json": lambda p: atomic.write_json(p, {"new": [1, 2]}),
    "atomic_file": lambda p: _stream(p),
}


def _stream(path: Path) -> None:
    with atomic.atomic_file(path) as handle:
        handle.write(b"streamed ")
        handle.write(b"bytes")


def _names(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


def test_write_bytes_writes_the_bytes(tmp_path: Path) -> None:
    atomic.write_bytes(tmp_path / "f.bin", b"\x00\x01\xff")
    assert (tmp_path / "f.bin").read_bytes() == b"\x00\x01\xff"


def test_write_text_writes_the_text_as_utf8(tmp_path: Path) -> None:
    atomic.write_text(tmp_path / "page.md", "mean ± s.e.\n")
    assert (tmp_path / "page.md").read_bytes() == "mean ± s.e.\n".encode()


def test_write_json_writes_what_json_dumps_with_indent_2_and_a_newline(tmp_path: Path) -> None:
    data = {"env_id": "CartPole-v1", "seed": 0, "range": [0.0, 500.0], "nested": {"a": None}}
    atomic.write_json(tmp_path / "config.json", data)
    assert (tmp_path / "config.json").read_text() == json.dumps(data, indent=2) + "\n"


def test_write_json_passes_default_and_indent_on(tmp_path: Path) -> None:
    atomic.write_json(tmp_path / "a.json", {"path": Path("x")}, default=str, indent=None)
    assert (tmp_path / "a.json").read_text() == '{"path": "x"}\n'


def test_atomic_file_in_text_mode_keeps_the_csv_line_ends(tmp_path: Path) -> None:
    with atomic.atomic_file(tmp_path / "t.csv", "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["a", "b"])
        writer.writerow([1, 2])
    assert (tmp_path / "t.csv").read_bytes() == b"a,b\r\n1,2\r\n"


def test_writing_again_replaces_the_whole_file(tmp_path: Path) -> None:
    path = tmp_path / "f.txt"
    atomic.write_text(path, "a long first version\n")
    atomic.write_text(path, "short\n")
    assert path.read_text() == "short\n"
    assert _names(tmp_path) == ["f.txt"]


def test_the_temporary_file_is_hidden_beside_the_target_and_unique(tmp_path: Path) -> None:
    path = tmp_path / "f.bin"
    with atomic.atomic_file(path), atomic.atomic_file(path):
        temporaries = [n for n in _names(tmp_path) if n != "f.bin"]
    assert len(temporaries) == 2
    assert all(n.startswith(".f.bin.") and n.endswith(".tmp") for n in temporaries)
    assert _names(tmp_path) == ["f.bin"]


def test_the_file_has_the_usual_mode(tmp_path: Path) -> None:
    atomic.write_bytes(tmp_path / "f.bin", b"x")
    mask = os.umask(0)
    os.umask(mask)
    assert stat.S_IMODE((tmp_path / "f.bin").stat().st_mode) == 0o666 & ~mask


@pytest.mark.parametrize("error", [RuntimeError("disk full"), KeyboardInterrupt()])
def test_a_failure_inside_the_block_keeps_the_old_file(
    tmp_path: Path, error: BaseException
) -> None:
    path = tmp_path / "f.bin"
    path.write_bytes(OLD)
    with pytest.raises(type(error)), atomic.atomic_file(path) as handle:
        handle.write(b"half of the new")
        raise error
    assert path.read_bytes() == OLD
    assert _names(tmp_path) == ["f.bin"]


@pytest.mark.parametrize("writer", WRITERS, ids=list(WRITERS))
def test_a_failed_rename_keeps_the_old_file_and_leaves_no_temporary(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, writer: str
) -> None:
    path = tmp_path / "f"
    path.write_bytes(OLD)

    def crash(src: Any, dst: Any) -> None:
        raise OSError("power cut")

    monkeypatch.setattr(os, "replace", crash)
    with pytest.raises(OSError, match="power cut"):
        WRITERS[writer](path)
    assert path.read_bytes() == OLD
    assert _names(tmp_path) == ["f"]


@pytest.mark.parametrize("writer", WRITERS, ids=list(WRITERS))
def test_a_failed_sync_keeps_the_old_file_and_leaves_no_temporary(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, writer: str
) -> None:
    path = tmp_path / "f"
    path.write_bytes(OLD)

    def crash(fd: int) -> None:
        raise OSError("I/O error")

    monkeypatch.setattr(os, "fsync", crash)
    with pytest.raises(OSError, match="I/O error"):
        WRITERS[writer](path)
    assert path.read_bytes() == OLD
    assert _names(tmp_path) == ["f"]


def _record_fsync(monkeypatch: pytest.MonkeyPatch) -> list[tuple[int, int]]:
    """Make ``os.fsync`` note the (device, inode) of every descriptor it syncs."""
    synced: list[tuple[int, int]] = []
    real = os.fsync

    def fsync(fd: int) -> None:
        info = os.fstat(fd)
        synced.append((info.st_dev, info.st_ino))
        real(fd)

    monkeypatch.setattr(os, "fsync", fsync)
    return synced


def _identity(path: Path) -> tuple[int, int]:
    info = path.stat()
    return info.st_dev, info.st_ino


@pytest.mark.parametrize("writer", WRITERS, ids=list(WRITERS))
def test_the_file_then_its_folder_are_synced(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, writer: str
) -> None:
    synced = _record_fsync(monkeypatch)
    WRITERS[writer](tmp_path / "f")
    file, folder = _identity(tmp_path / "f"), _identity(tmp_path)
    assert file in synced
    if os.name == "posix":  # Windows cannot open a folder to sync it
        assert synced.index(file) < synced.index(folder)


def test_a_folder_that_cannot_be_synced_is_no_error(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    real = os.fsync

    def fsync(fd: int) -> None:
        if stat.S_ISDIR(os.fstat(fd).st_mode):
            raise OSError("not supported on this file system")
        real(fd)

    monkeypatch.setattr(os, "fsync", fsync)
    atomic.write_bytes(tmp_path / "f", b"x")
    assert (tmp_path / "f").read_bytes() == b"x"


@pytest.mark.parametrize("writer", [*WRITERS, "append_text"])
def test_a_missing_folder_is_a_clear_error(tmp_path: Path, writer: str) -> None:
    path = tmp_path / "nowhere" / "f"
    write = WRITERS.get(writer, lambda p: atomic.append_text(p, "line\n"))
    with pytest.raises(FileNotFoundError, match="does not exist") as exc:
        write(path)
    assert str(tmp_path / "nowhere") in str(exc.value)
    assert _names(tmp_path) == []


def test_an_unknown_mode_is_refused(tmp_path: Path) -> None:
    mode: Any = "ab"
    with pytest.raises(ValueError, match="'ab'"), atomic.atomic_file(tmp_path / "f", mode):
        pass
    assert _names(tmp_path) == []


def test_append_text_appends_and_syncs_the_folder_only_when_it_creates_the_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    synced = _record_fsync(monkeypatch)
    path = tmp_path / "log.jsonl"
    atomic.append_text(path, "one\n")
    assert _identity(path) in synced
    if os.name == "posix":
        assert _identity(tmp_path) in synced
    synced.clear()
    atomic.append_text(path, "a,b\r\n", newline="")
    assert synced == [_identity(path)]
    assert path.read_bytes() == b"one\na,b\r\n"


def test_remove_temporaries_removes_those_of_the_name_or_all(tmp_path: Path) -> None:
    for name in (".c.pt.1a2b.tmp", ".c.pt.3c4d.tmp", ".other.npz.5e6f.tmp", "c.pt", "keep.tmp"):
        (tmp_path / name).write_bytes(b"x")
    atomic.remove_temporaries(tmp_path, "c.pt")
    assert _names(tmp_path) == [".other.npz.5e6f.tmp", "c.pt", "keep.tmp"]
    atomic.remove_temporaries(tmp_path)
    assert _names(tmp_path) == ["c.pt", "keep.tmp"]
    atomic.remove_temporaries(tmp_path / "missing")  # no folder, nothing to do


def test_save_figure_writes_the_bytes_savefig_writes_to_a_file_name(tmp_path: Path) -> None:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(2, 2))
    fig.subplots().plot([0, 1], [1, 0])
    fig.savefig(tmp_path / "direct.png", dpi=50)
    atomic.save_figure(fig, tmp_path / "atomic.png", dpi=50)
    assert (tmp_path / "atomic.png").read_bytes() == (tmp_path / "direct.png").read_bytes()
    assert _names(tmp_path) == ["atomic.png", "direct.png"]
