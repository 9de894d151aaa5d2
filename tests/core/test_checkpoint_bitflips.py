"""Flipped bits and unsafe payloads in checkpoint files: refused, or harmless.

A checkpoint is a zip (torch's format) holding a pickle and the tensors' bytes. The
digest covers every tensor's dtype, shape and bytes and every other value. What it
does not cover carries no content (zip headers that torch's reader ignores, the
alignment padding, the pickle's memo numbers), except one flag, ``requires_grad``,
which :func:`load_checkpoint` refuses instead.
"""

from __future__ import annotations

import io
import os
import pickletools
import struct
import zipfile
from pathlib import Path
from typing import Any

import pytest
import torch

from tips_gym.core.checkpoint import CheckpointError, load_checkpoint, save_checkpoint

CONTENT = {"w": torch.arange(6.0).reshape(2, 3), "b": torch.zeros(2), "n": 3, "name": "tip"}


def same(a: Any, b: Any) -> bool:
    if isinstance(a, torch.Tensor):
        return (
            isinstance(b, torch.Tensor)
            and a.dtype == b.dtype
            and a.shape == b.shape
            and torch.equal(a, b)
            and a.requires_grad == b.requires_grad
        )
    if isinstance(a, dict):
        return isinstance(b, dict) and set(a) == set(b) and all(same(a[k], b[k]) for k in a)
    return type(a) is type(b) and a == b


def pickle_span(data: bytes) -> tuple[int, int]:
    """Where the pickle ``data.pkl`` lies in the checkpoint file."""
    info = next(
        i for i in zipfile.ZipFile(io.BytesIO(data)).infolist() if i.filename.endswith("data.pkl")
    )
    name, extra = struct.unpack("<HH", data[info.header_offset + 26 : info.header_offset + 30])
    start = info.header_offset + 30 + name + extra
    return start, start + info.compress_size


@pytest.mark.filterwarnings("ignore:TypedStorage is deprecated")
def test_no_single_bit_flip_changes_the_content_silently(tmp_path: Path) -> None:
    path = save_checkpoint(tmp_path / "ck.pt", CONTENT)
    data = path.read_bytes()
    flipped = tmp_path / "flipped.pt"
    loaded = refused = 0
    for offset in range(len(data)):  # every byte, one of its bits
        damaged = bytearray(data)
        damaged[offset] ^= 1 << (offset % 8)
        flipped.write_bytes(bytes(damaged))
        try:
            back = load_checkpoint(flipped)
        except CheckpointError:
            refused += 1
            continue
        loaded += 1
        assert same(back, CONTENT), f"a flip at byte {offset} changed the content unnoticed"
    assert refused and loaded  # headers, padding and memo numbers carry no content


def test_a_flipped_requires_grad_flag_is_refused(tmp_path: Path) -> None:
    path = save_checkpoint(tmp_path / "ck.pt", CONTENT)
    data = bytearray(path.read_bytes())
    start, end = pickle_span(bytes(data))
    flags = [
        pos for op, _, pos in pickletools.genops(bytes(data[start:end])) if op.name == "NEWFALSE"
    ]
    assert flags
    data[start + flags[0]] ^= 0x01  # NEWFALSE (0x89) -> NEWTRUE (0x88): one bit
    path.write_bytes(bytes(data))
    with pytest.raises(CheckpointError, match="requiring gradients"):
        load_checkpoint(path)


class Payload:
    def __reduce__(self) -> tuple[Any, ...]:
        return (os.system, (f"touch {MARKER}",))


MARKER = Path("/tmp") / f"tips-gym-payload-{os.getpid()}"


def test_an_unsafe_checkpoint_is_refused_in_one_line_without_advice_to_load_it(
    tmp_path: Path,
) -> None:
    path = tmp_path / "ck.pt"
    torch.save({"format": "tips_gym.checkpoint", "content": Payload()}, path)
    with pytest.raises(CheckpointError) as refused:
        load_checkpoint(path)
    message = str(refused.value)
    assert "never holds" in message and "not loaded" in message and "unsafely" in message
    assert "weights_only" not in message and "\n" not in message
    assert refused.value.__cause__ is None  # torch's advice is not chained either
    assert not MARKER.exists()
