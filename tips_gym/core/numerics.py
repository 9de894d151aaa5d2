"""Pinned numerics: floating-point results that do not depend on the CPU.

torch, the MKL inside it, NumPy and OpenBLAS each choose their kernels from the CPU's
instruction set when they load, and kernels of different vector widths or summation
orders round differently in the last bit. A run that trains a network on its own
outcomes turns such a last-bit difference into another run within an episode or two,
so two machines that differ only in which kernels their libraries picked give
different results.

With ``TIPS_GYM_NUMERICS=pinned`` in the environment, ``import tips_gym`` fixes each of
those choices before torch and NumPy load (:data:`SETTINGS`): torch's portable
(non-vectorised) ATen kernels, MKL's ``COMPATIBLE`` reproducibility branch (which Intel
and AMD processors both run; MKL ignores an instruction-set branch such as ``AVX2`` on
AMD), NumPy's baseline loops, one OpenBLAS kernel set, one thread each. The variable is
inherited by worker processes, so a study started with it runs every job pinned.
:func:`state` reads back what the libraries actually use, and
:func:`tips_gym.study.provenance.fingerprint` records it: two pinned records compare by
library versions alone.

Pinned numerics give other numbers than a CPU's own choice, so they are a setting of a
study, chosen when it is run and recorded with it, not a default.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Mapping
from typing import Any

__all__ = ["PINNED", "SETTINGS", "VARIABLE", "apply", "environment", "requested", "state"]

#: The environment variable that asks for pinned numerics, and its value.
VARIABLE, PINNED = "TIPS_GYM_NUMERICS", "pinned"

#: NumPy's run-time dispatched instruction sets (1.26); disabling them leaves the
#: baseline loops (SSE3 on x86-64) that every CPU runs.
_NUMPY_DISPATCH = (
    "SSSE3 SSE41 POPCNT SSE42 AVX F16C FMA3 AVX2 AVX512F AVX512CD AVX512_KNL AVX512_KNM "
    "AVX512_SKX AVX512_CLX AVX512_CNL AVX512_ICL AVX512_SPR"
)

#: What pinned numerics set, each read by its library when it loads.
SETTINGS: dict[str, str] = {
    "ATEN_CPU_CAPABILITY": "default",  # torch: the portable kernels, on any CPU
    "MKL_CBWR": "COMPATIBLE",  # MKL (torch's BLAS): the branch Intel and AMD both run
    "NPY_DISABLE_CPU_FEATURES": _NUMPY_DISPATCH,  # NumPy: baseline loops only
    "OPENBLAS_CORETYPE": "Prescott",  # NumPy's BLAS: one SSE3 kernel set
    "ONEDNN_MAX_CPU_ISA": "SSE41",  # oneDNN (torch's mkldnn ops)
    "OMP_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
}

#: MKL's answer to ``mkl_cbwr_get(MKL_CBWR_BRANCH)`` for its branches.
_MKL_BRANCHES = {1: "OFF", 2: "AUTO", 3: "COMPATIBLE"}


def requested(env: Mapping[str, str] | None = None) -> bool:
    """Whether ``env`` (default: this process's) asks for pinned numerics."""
    return (os.environ if env is None else env).get(VARIABLE) == PINNED


def environment(base: Mapping[str, str] | None = None) -> dict[str, str]:
    """``base`` (default: this process's environment) with pinned numerics asked for.

    For a subprocess: ``subprocess.run(..., env=numerics.environment())``.
    """
    return {**(os.environ if base is None else base), **SETTINGS, VARIABLE: PINNED}


def apply() -> None:
    """Set :data:`SETTINGS` in ``os.environ`` when pinned numerics are requested.

    ``import tips_gym`` calls this first.

    Raises:
        RuntimeError: Pinned numerics are requested but torch or NumPy was imported
            before tips_gym, with other settings: their kernels are already chosen.

    """
    if not requested():
        return
    loaded = [name for name in ("torch", "numpy") if name in sys.modules]
    unset = {k: v for k, v in SETTINGS.items() if os.environ.get(k) != v}
    if loaded and unset:
        raise RuntimeError(
            f"{VARIABLE}={PINNED} asks for pinned numerics, but {' and '.join(loaded)} "
            f"loaded before tips_gym without {sorted(unset)}: import tips_gym first, or "
            "set tips_gym.core.numerics.SETTINGS in the environment yourself"
        )
    os.environ.update(SETTINGS)


def state() -> dict[str, Any]:
    """What this process's libraries use: torch's kernels, MKL's branch, NumPy's loops.

    ``pinned`` is true when the settings asked for are those in use: torch reports the
    portable kernels, MKL the ``COMPATIBLE`` branch, NumPy no dispatched loop, and the
    other :data:`SETTINGS` are in the environment.
    """
    import ctypes

    import torch

    capability = torch.backends.cpu.get_cpu_capability()
    branch = None
    try:
        lib = ctypes.CDLL(os.path.join(os.path.dirname(torch.__file__), "lib", "libtorch_cpu.so"))
        code = int(lib.mkl_serv_cbwr_get(1))  # 1: MKL_CBWR_BRANCH
        branch = _MKL_BRANCHES.get(code, str(code))
    except (OSError, AttributeError):
        pass
    from numpy.core._multiarray_umath import __cpu_dispatch__, __cpu_features__

    loops = [name for name in __cpu_dispatch__ if __cpu_features__.get(name)]
    rest = {k: v for k, v in SETTINGS.items() if k not in ("ATEN_CPU_CAPABILITY", "MKL_CBWR")}
    pinned = (
        capability == "DEFAULT"
        and branch == "COMPATIBLE"
        and not loops
        and all(os.environ.get(k) == v for k, v in rest.items())
        and torch.get_num_threads() == 1
    )
    return {
        "pinned": pinned,
        "torch_capability": capability,
        "mkl_branch": branch,
        "numpy_loops": loops,
    }
