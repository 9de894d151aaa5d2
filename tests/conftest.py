"""Shared fixtures: one short CartPole teaching run that several test files read."""

from __future__ import annotations

import ctypes.util
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
import torch

# Headless rendering for anything that imports a simulator or matplotlib, and one thread.
# MuJoCo renders offscreen through OSMesa where it is installed (Debian libosmesa6).
_osmesa = {"MUJOCO_GL": "osmesa", "PYOPENGL_PLATFORM": "osmesa"}
for _name, _value in {
    **(_osmesa if ctypes.util.find_library("OSMesa") else {}),
    "SDL_VIDEODRIVER": "dummy",
    "MPLBACKEND": "Agg",
    # The networks are tiny: more than one torch thread only adds contention, which on a
    # busy 2-core machine made a 3 s teaching run take 40 s. Subprocesses inherit this.
    "OMP_NUM_THREADS": "1",
}.items():
    os.environ.setdefault(_name, _value)

torch.set_num_threads(1)

# A test run started in the background (`cmd &` in a script) inherits SIGINT ignored,
# and so would every tips-gym process it starts: the Ctrl-C tests need Python's handler.
if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

TAUGHT_SEED = 3
TAUGHT_EPISODES = 2


@pytest.fixture(scope="session")
def taught_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``runs.teach("CartPole-v1", episodes=2, seed=3)``; tests must only read it."""
    from tips_gym import runs

    out = tmp_path_factory.mktemp("taught") / "run"
    return runs.teach(
        "CartPole-v1", episodes=TAUGHT_EPISODES, seed=TAUGHT_SEED, out=out, quiet=True
    )


#: Renders one frame of an empty MuJoCo model with the backend that ``import tips_gym``
#: leaves in MUJOCO_GL; refuses first, naming the packages, where no backend is installed.
_GL_PROBE = (
    "from tips_gym.tasks import rendering; rendering.require_offscreen(); "
    "import mujoco; model = mujoco.MjModel.from_xml_string('<mujoco/>'); "
    "renderer = mujoco.Renderer(model, 8, 8); renderer.render(); renderer.close()"
)


@pytest.fixture(scope="session")
def offscreen_gl() -> None:
    """Skip unless MuJoCo can render offscreen here (probed once, in a subprocess)."""
    probe = subprocess.run(
        [sys.executable, "-c", _GL_PROBE], capture_output=True, text=True, timeout=120
    )
    if probe.returncode != 0:
        last = (probe.stderr.strip().splitlines() or ["no output"])[-1]
        hint = (
            ""
            if "libosmesa6" in last
            else (
                "; install Debian's libosmesa6 (MUJOCO_GL=osmesa), or libegl1 with Mesa's "
                "libegl-mesa0 (MUJOCO_GL=egl), as .ci/run does"
            )
        )
        pytest.skip(
            "MuJoCo cannot render offscreen on this machine "
            f"(MUJOCO_GL={os.environ.get('MUJOCO_GL', 'unset')}: {last}){hint}"
        )


# Docstring examples run as tests too (`--doctest-modules`, with `tips_gym` in testpaths:
# pyproject.toml). Those that build a robosuite or MuJoCo env, or open the teaching
# window, get the same markers as the test modules, so that `-m "not simulator"` and
# `-m "not window"` leave them out as well.
DOCTEST_MARKERS = {
    "tips_gym.tasks.adapter.RobosuiteEnv": "simulator",
    "tips_gym.tasks.fishing": "simulator",
    "tips_gym.tasks.iiwa": "simulator",
    "tips_gym.tasks.laser_drawing.IiwaLaserDrawingEnv": "simulator",
    "tips_gym.tasks.reach.IiwaReachEnv": "simulator",
    "tips_gym.tasks.reacher.ReacherFixedTargetEnv": "simulator",
    "tips_gym.runs.window.TeachingWindow": "window",
}


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Mark the docstring examples named in :data:`DOCTEST_MARKERS` (or in its modules)."""
    for item in items:
        if not isinstance(item, pytest.DoctestItem):
            continue
        for name, marker in DOCTEST_MARKERS.items():
            if item.name == name or item.name.startswith(name + "."):
                item.add_marker(marker)
