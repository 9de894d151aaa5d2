"""Pinned numerics (``TIPS_GYM_NUMERICS=pinned``): the libraries' kernels are fixed before
they load, so a result does not depend on what this CPU would have chosen."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from tips_gym.core import numerics
from tips_gym.study import provenance

ROOT = Path(__file__).resolve().parents[1]
#: A small training whose weights change with the last bit of torch's or MKL's kernels.
TRAIN = """
import tips_gym, hashlib, json, torch
from tips_gym.core import numerics
torch.manual_seed(0)
net = torch.nn.Sequential(torch.nn.Linear(4, 16), torch.nn.Tanh(), torch.nn.Linear(16, 16),
                          torch.nn.Tanh(), torch.nn.Linear(16, 2))
opt = torch.optim.Adam(net.parameters(), 1e-2)
x, y = torch.randn(64, 4), torch.randn(64, 2)
for _ in range(200):
    opt.zero_grad(); torch.nn.functional.mse_loss(net(x), y).backward(); opt.step()
weights = b"".join(p.detach().numpy().tobytes() for p in net.parameters())
print(json.dumps({"weights": hashlib.sha256(weights).hexdigest(), **numerics.state()}))
"""


def _train(**env: str) -> dict:
    base = {k: v for k, v in os.environ.items() if k not in (*numerics.SETTINGS, numerics.VARIABLE)}
    base.update(OMP_NUM_THREADS="1", PYTHONPATH=str(ROOT), **env)
    done = subprocess.run(
        [sys.executable, "-c", TRAIN], env=base, capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.splitlines()[-1])


def test_pinned_numerics_override_what_the_cpu_or_environment_would_choose() -> None:
    pinned = _train(TIPS_GYM_NUMERICS="pinned")
    assert pinned["pinned"] and pinned["torch_capability"] == "DEFAULT"
    assert pinned["mkl_branch"] == "COMPATIBLE" and pinned["numpy_loops"] == []
    # another CPU's choice, emulated: torch's AVX2 kernels and MKL's automatic branch
    emulated = _train(TIPS_GYM_NUMERICS="pinned", ATEN_CPU_CAPABILITY="avx2", MKL_CBWR="AUTO")
    assert emulated == pinned
    native = _train()
    assert not native["pinned"] and native["mkl_branch"] != "COMPATIBLE"
    # each pinned choice changes the numbers: the pin is not a no-op
    assert _train(MKL_CBWR="COMPATIBLE")["weights"] != native["weights"]
    if native["torch_capability"] != "DEFAULT":
        assert _train(ATEN_CPU_CAPABILITY="default")["weights"] != native["weights"]


def test_pinned_numerics_refuse_libraries_loaded_before_tips_gym() -> None:
    env = {k: v for k, v in os.environ.items() if k not in numerics.SETTINGS}
    env.update(TIPS_GYM_NUMERICS="pinned", PYTHONPATH=str(ROOT))
    done = subprocess.run(
        [sys.executable, "-c", "import numpy, tips_gym"],
        env=env, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert done.returncode != 0 and "numpy loaded before tips_gym" in done.stderr


def test_the_environment_for_a_subprocess_asks_for_every_setting() -> None:
    env = numerics.environment({"PATH": "/bin", "MKL_CBWR": "AUTO"})
    assert env["PATH"] == "/bin" and numerics.requested(env) and not numerics.requested({})
    assert all(env[k] == v for k, v in numerics.SETTINGS.items())


def test_two_pinned_fingerprints_compare_by_library_versions_alone() -> None:
    here = provenance.fingerprint()
    pinned = {**here, "numerics": {**here["numerics"], "pinned": True}}
    other_cpu = {**pinned, "cpu": "Intel Xeon", "cpu_flags": "0123456789abcdef"}
    assert provenance.same_fingerprint(pinned, other_cpu)
    newer = {**other_cpu, "libraries": {**here["libraries"], "torch": "9.0.0"}}
    assert not provenance.same_fingerprint(pinned, newer)
    unpinned = {**other_cpu, "numerics": {**here["numerics"], "pinned": False}}
    assert not provenance.same_fingerprint(pinned, unpinned)
    # recorded before numerics were: the same CPU model and flags are needed
    old = {k: v for k, v in other_cpu.items() if k != "numerics"}
    assert not provenance.pinned(old) and not provenance.same_fingerprint(old, pinned)
    assert provenance.same_fingerprint(old, {**old})
