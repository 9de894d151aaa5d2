"""Rerun a recorded job in a fresh interpreter whose numerics are those of the record.

The test process has loaded torch and NumPy with whatever kernels this CPU offers, so a
job recorded with pinned numerics (:mod:`tips_gym.core.numerics`) is rerun in a
subprocess that pins them before they load. A job recorded without them is rerun in a
subprocess with the pinning variables removed: the CPU's own choice, as it was recorded.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

from tips_gym.core import numerics
from tips_gym.study import provenance

ROOT = Path(__file__).resolve().parents[1]
#: Marks the result's line in the subprocess's output.
MARK = "@@rerun-result@@ "
CODE = f"""
import importlib, json, sys
import tips_gym  # first: pinned numerics are set before torch and NumPy load
from tips_gym.core import numerics
module, function = sys.argv[1].split(":")
result = getattr(importlib.import_module(module), function)(*json.loads(sys.argv[2]))
print({MARK!r} + json.dumps({{"result": result, "numerics": numerics.state()}}))
"""


def rerun(record: dict[str, Any], target: str, *args: Any, timeout: float = 900) -> Any:
    """``module:function(*args)`` (JSON in and out) with the numerics ``record`` names.

    ``record`` is the data's fingerprint; ``module`` is found on the tests' paths.
    Returns the function's result; fails when the subprocess does, or when it did not
    get the numerics asked for.
    """
    pinned = provenance.pinned(record)
    env = {k: v for k, v in os.environ.items() if k not in (*numerics.SETTINGS, numerics.VARIABLE)}
    env["OMP_NUM_THREADS"] = "1"
    if pinned:
        env = numerics.environment(env)
    paths = [str(ROOT), str(ROOT / "tests"), str(ROOT / "tests" / "study")]
    env["PYTHONPATH"] = os.pathsep.join([*paths, env.get("PYTHONPATH", "")])
    done = subprocess.run(
        [sys.executable, "-c", CODE, target, json.dumps(args)],
        env=env, capture_output=True, text=True, timeout=timeout, cwd=ROOT,
    )  # fmt: skip
    assert done.returncode == 0, f"{target} failed:\n{done.stderr[-4000:]}"
    line = next(x for x in reversed(done.stdout.splitlines()) if x.startswith(MARK))
    answer = json.loads(line[len(MARK) :])
    assert answer["numerics"]["pinned"] == pinned, answer["numerics"]
    return answer["result"]


def explain(record: dict[str, Any], command: str) -> str:
    """Why a rerun of data recorded with ``record`` may differ here, and what remakes it."""
    if provenance.pinned(record):
        return f"the data no longer reproduces: remake it with `TIPS_GYM_NUMERICS=pinned {command}`"
    here = provenance.fingerprint()
    machine = f"{record.get('cpu')} (flags {record.get('cpu_flags')})"
    if provenance.same_fingerprint(record, here):
        return f"the data no longer reproduces on the machine kind that made it, {machine}"
    return (
        f"the data was recorded without pinned numerics on {machine}; this machine is "
        f"{here['cpu']} (flags {here['cpu_flags']}, torch kernels "
        f"{here['numerics']['torch_capability']}). Data made with "
        f"`TIPS_GYM_NUMERICS=pinned {command}` reproduces on any CPU"
    )
