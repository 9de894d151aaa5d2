"""Checkpoint files: written atomically, read without executing code, checked by a digest."""

from __future__ import annotations

import hashlib
import io
import json
import os
import pickle
import re
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import torch

from tips_gym.core import atomic

__all__ = ["CheckpointError", "load_checkpoint", "plain", "save_checkpoint"]

FORMAT = "tips_gym.checkpoint"
VERSION = 1


class CheckpointError(ValueError):
    """A checkpoint file is missing, truncated, corrupted or of another format."""


def save_checkpoint(path: str | os.PathLike[str], content: dict[str, Any]) -> Path:
    """Write ``content`` (tensors, arrays, numbers, strings, lists, dicts) atomically.

    The file is written beside its destination, synced to disk and renamed over it
    (:func:`tips_gym.core.atomic.write_bytes`), so a crash leaves either the old or the new
    checkpoint, never half of one. numpy arrays
    are stored as tensors. A SHA-256 digest of the content is stored with it.
    """
    path = Path(path)
    content = _to_tensors(content)
    payload = {"format": FORMAT, "version": VERSION, "digest": _digest(content), "content": content}
    buffer = io.BytesIO()
    torch.save(payload, buffer)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic.remove_temporaries(path.parent, path.name)  # left by a killed writer
    atomic.write_bytes(path, buffer.getvalue())
    return path


def load_checkpoint(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read a checkpoint written by :func:`save_checkpoint`.

    Uses ``torch.load(weights_only=True)``: nothing in the file is executed.

    Raises:
        CheckpointError: Naming the file, when it is missing, truncated, corrupted (its
            digest does not match) or not a tips_gym checkpoint.

    """
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"no checkpoint file at {path}")
    if path.stat().st_size == 0:
        raise CheckpointError(f"checkpoint {path} is empty (0 bytes): not a tips_gym checkpoint")
    if _is_torchscript(path):
        raise CheckpointError(
            f"{path} is a TorchScript module (such as `tips-gym export --policy` writes), not "
            "a tips_gym checkpoint: run it with torch.jit.load; a run's checkpoint is "
            "RUN/checkpoint.pt"
        )
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as exc:
        found = re.search(r"GLOBAL ([\w.]+)", str(exc))
        if found is not None:
            raise CheckpointError(
                f"{path} holds objects a tips_gym checkpoint never holds ({found.group(1)}): "
                "it was not loaded, and must not be loaded unsafely (it could run code it "
                "carries)"
            ) from None
        raise CheckpointError(
            f"checkpoint {path} cannot be read (truncated or corrupted): {_reason(exc)}"
        ) from None
    except Exception as exc:
        raise CheckpointError(
            f"checkpoint {path} cannot be read (truncated or corrupted): {_reason(exc)}"
        ) from None
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise CheckpointError(f"{path} is not a tips_gym checkpoint")
    if payload.get("version") != VERSION:
        raise CheckpointError(
            f"checkpoint {path} has format version {payload.get('version')}; this tips_gym "
            f"reads version {VERSION}"
        )
    content = payload.get("content")
    try:
        digest = _digest(content)
    except Exception as exc:
        raise CheckpointError(f"checkpoint {path} is corrupted: {exc}") from exc
    if digest != payload.get("digest"):
        raise CheckpointError(
            f"checkpoint {path} is corrupted: its content does not match the stored digest"
        )
    if not isinstance(content, dict):
        raise CheckpointError(f"{path} is not a tips_gym checkpoint (its content is not a dict)")
    marked = _requiring_grad(content)
    if marked is not None:  # a flag outside the digest: a flipped bit can set it
        raise CheckpointError(
            f"checkpoint {path} is corrupted: its tensor {marked} is marked as requiring "
            "gradients, which a tips_gym checkpoint never stores"
        )
    return content


def _is_torchscript(path: Path) -> bool:
    """Whether ``path`` is a TorchScript archive (a zip file with compiled code in it)."""
    try:
        if not zipfile.is_zipfile(path):
            return False
        with zipfile.ZipFile(path) as archive:
            names = archive.namelist()
    except Exception:  # a damaged zip directory (its errors vary): torch.load says what is wrong
        return False
    return any(n.endswith("/constants.pkl") or "/code/__torch__" in n for n in names)


def _requiring_grad(obj: Any, where: str = "") -> str | None:
    """The key path of the first tensor with ``requires_grad`` set, if any."""
    if isinstance(obj, torch.Tensor):
        return (where or "/") if obj.requires_grad else None
    if isinstance(obj, dict):
        items: Any = obj.items()
    else:
        items = enumerate(obj) if isinstance(obj, list) else ()
    for key, value in items:
        found = _requiring_grad(value, f"{where}/{key}")
        if found is not None:
            return found
    return None


def _reason(exc: Exception) -> str:
    """The reason torch gives for refusing a file, without its advice on loading it unsafely."""
    paragraphs = [p.strip() for p in str(exc).split("\n\n") if p.strip()]
    kept = [
        p for p in paragraphs
        if not p.startswith(("Weights only load failed", "Check the documentation"))
    ]  # fmt: skip
    reason = " ".join(" ".join(kept or paragraphs[:1]).split())
    return reason if len(reason) > 20 else f"{type(exc).__name__} {reason!r}"


def _to_tensors(obj: Any) -> Any:
    if isinstance(obj, torch.Tensor):
        return obj.detach()
    if isinstance(obj, np.ndarray):
        return torch.from_numpy(np.ascontiguousarray(obj))
    if isinstance(obj, dict):
        return {key: _to_tensors(value) for key, value in obj.items()}
    if isinstance(obj, list | tuple):
        return [_to_tensors(value) for value in obj]
    if isinstance(obj, np.generic):
        return obj.item()
    return obj


def _digest(obj: Any) -> str:
    sha = hashlib.sha256()
    _feed(sha, obj)
    return sha.hexdigest()


def _feed(sha: Any, obj: Any) -> None:
    if isinstance(obj, torch.Tensor):
        t = obj.detach().cpu().contiguous()
        sha.update(f"T{t.dtype}{tuple(t.shape)}".encode())
        sha.update(t.reshape(-1).view(torch.uint8).numpy().tobytes() if t.numel() else b"")
    elif isinstance(obj, dict):
        sha.update(b"{")
        for key in sorted(obj, key=str):
            sha.update(json.dumps(str(key)).encode())
            _feed(sha, obj[key])
        sha.update(b"}")
    elif isinstance(obj, list | tuple):
        sha.update(b"[")
        for value in obj:
            _feed(sha, value)
        sha.update(b"]")
    else:
        sha.update(json.dumps(obj).encode())


def plain(obj: Any) -> Any:
    """Tensors and tuples to lists, so specs compare by value after a round trip."""
    if isinstance(obj, torch.Tensor):
        return obj.tolist()
    if isinstance(obj, dict):
        return {k: plain(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [plain(v) for v in obj]
    return obj
