"""Where a study's numbers came from: the code, and the machine and libraries it ran on.

A results page says which commit it describes; a digest of the package's source pins
the code itself (a commit can carry uncommitted edits). The fingerprint names what
decides a run's floating-point results: the CPU model and its instruction set, the
Python and library builds, and which kernels the numerical libraries use
(:func:`tips_gym.core.numerics.state`). Two machines with the same fingerprint give the
same numbers to the last digit; on a chaotic task (LunarLander) two machines that differ
in the last bit of one operation diverge after a few episodes, so across fingerprints
only what comes before chaos can be compared (:mod:`tips_gym.study.staleness`).

A study run with pinned numerics (``TIPS_GYM_NUMERICS=pinned``,
:mod:`tips_gym.core.numerics`) does not depend on the CPU's instruction set: two pinned
fingerprints are the same when the architecture, Python, the C library and the
:data:`LIBRARIES`' versions are.
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import os
import platform
import subprocess
from pathlib import Path
from typing import Any

from tips_gym.core import numerics

__all__ = ["LIBRARIES", "commit", "fingerprint", "pinned", "same_fingerprint", "source_digest"]

#: The distributions whose builds decide a study's floating-point results.
LIBRARIES = ("torch", "numpy", "scipy", "gymnasium", "box2d", "mujoco", "robosuite")
#: The package's own source.
PACKAGE = Path(__file__).resolve().parents[1]


def source_digest(root: str | os.PathLike[str] = PACKAGE) -> str:
    """SHA-256 over the package's ``*.py`` files (relative paths and contents), sorted."""
    root = Path(root)
    digest = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        digest.update(path.relative_to(root).as_posix().encode() + b"\0")
        digest.update(path.read_bytes() + b"\0")
    return digest.hexdigest()


def commit(root: str | os.PathLike[str] = PACKAGE) -> dict[str, Any]:
    """``{"commit", "dirty"}`` of the git checkout the package lives in (``None`` outside one).

    ``dirty`` says whether the package's source differs from that commit.
    """

    def git(*args: str) -> str | None:
        try:
            done = subprocess.run(
                ["git", *args], cwd=root, capture_output=True, text=True, timeout=10, check=True
            )
        except (OSError, subprocess.SubprocessError):
            return None
        return done.stdout.strip()

    head = git("rev-parse", "HEAD")
    if not head:
        return {"commit": None, "dirty": None}
    status = git("status", "--porcelain", "--", ".")
    return {"commit": head, "dirty": bool(status)}


def fingerprint() -> dict[str, Any]:
    """The CPU model and flags, the OS, Python and the :data:`LIBRARIES`' versions."""
    cpu, flags = platform.processor() or platform.machine(), ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, value = line.partition(":")
            if key.strip() == "model name" and cpu == (platform.processor() or platform.machine()):
                cpu = value.strip()
            elif key.strip() == "flags" and not flags:
                flags = value.strip()
    except OSError:
        pass
    versions: dict[str, str | None] = {}
    for name in LIBRARIES:
        try:
            versions[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            versions[name] = None
    return {
        "cpu": cpu,
        "cpu_flags": hashlib.sha256(" ".join(sorted(flags.split())).encode()).hexdigest()[:16],
        "machine": platform.machine(),
        "python": platform.python_version(),
        "libc": " ".join(platform.libc_ver()).strip() or None,
        "libraries": versions,
        "numerics": numerics.state(),
    }


def pinned(record: dict[str, Any] | None) -> bool:
    """Whether a fingerprint was taken with pinned numerics in use."""
    return bool(record) and bool((record.get("numerics") or {}).get("pinned"))  # type: ignore[union-attr]


def same_fingerprint(a: dict[str, Any] | None, b: dict[str, Any] | None) -> bool:
    """Whether two fingerprints give the same numbers.

    Two pinned fingerprints (:func:`pinned`) are the same when the architecture, Python,
    the C library and the library versions are; any other pair needs the same CPU model
    and flags as well.
    """
    if not (a and b):
        return False
    if pinned(a) and pinned(b):
        keys: tuple[str, ...] = ("machine", "python", "libc", "libraries")
    else:
        keys = ("cpu", "cpu_flags", "machine", "python", "libraries")
    return all(a.get(k) == b.get(k) for k in keys)
