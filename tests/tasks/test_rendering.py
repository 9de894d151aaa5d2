"""MuJoCo's OpenGL backend: chosen before MuJoCo loads, refused clearly where none works."""

from __future__ import annotations

import os
import subprocess
import sys
from typing import Any

import gymnasium as gym
import pytest

import tips_gym  # noqa: F401  (registers the TIPS/... ids)
from tips_gym.tasks import rendering
from tips_gym.tasks.rendering import RenderingUnavailableError


def _never() -> bool:
    raise AssertionError("this probe should not have been asked")


@pytest.mark.parametrize(
    ("environ", "display", "egl", "osmesa", "expected"),
    [
        ({"MUJOCO_GL": "glfw"}, False, _never, _never, None),  # the user's choice stays
        ({}, True, _never, _never, None),  # a display: MuJoCo's default (GLFW) works
        ({}, False, lambda: True, _never, "egl"),
        ({}, False, lambda: False, lambda: True, "osmesa"),
        ({}, False, lambda: False, lambda: False, None),  # nothing installed
        ({"MUJOCO_GL": ""}, False, lambda: False, lambda: True, "osmesa"),  # empty is unset
    ],
)
def test_choose_backend_prefers_the_users_then_a_display_then_egl_then_osmesa(
    environ: dict[str, str], display: bool, egl: Any, osmesa: Any, expected: str | None
) -> None:
    got = rendering.choose_backend(environ, display=lambda: display, egl=egl, osmesa=osmesa)
    assert got == expected


def test_configure_sets_mujoco_gl_and_pyopengl_before_mujoco_is_imported(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.delitem(sys.modules, "mujoco", raising=False)
    monkeypatch.setattr(rendering, "egl_available", lambda: False)
    monkeypatch.setattr(rendering, "osmesa_available", lambda: True)
    environ: dict[str, str] = {}
    assert rendering.configure(environ) == "osmesa"
    assert environ == {"MUJOCO_GL": "osmesa", "PYOPENGL_PLATFORM": "osmesa"}

    kept = {"PYOPENGL_PLATFORM": "osmesa"}
    monkeypatch.setattr(rendering, "egl_available", lambda: True)
    assert rendering.configure(kept) == "egl"
    assert kept["MUJOCO_GL"] == "egl" and kept["PYOPENGL_PLATFORM"] == "osmesa"


def test_configure_changes_nothing_once_mujoco_is_imported(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setitem(sys.modules, "mujoco", object())
    monkeypatch.setattr(rendering, "osmesa_available", lambda: True)
    environ: dict[str, str] = {}
    assert rendering.configure(environ) is None and environ == {}


def test_require_offscreen_names_the_packages_when_no_backend_is_installed(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(rendering, "osmesa_available", lambda: False)
    monkeypatch.setattr(sys, "platform", "linux")
    with pytest.raises(RenderingUnavailableError, match=r"libosmesa6.*libegl1"):
        rendering.require_offscreen({})
    with pytest.raises(RenderingUnavailableError, match="MUJOCO_GL=osmesa, but libOSMesa"):
        rendering.require_offscreen({"MUJOCO_GL": "osmesa"})
    rendering.require_offscreen({"DISPLAY": ":0"})  # a display: GLFW renders offscreen


def test_require_display_refuses_a_window_without_a_display(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(sys, "platform", "linux")
    with pytest.raises(RenderingUnavailableError, match=r"no display.*rgb_array"):
        rendering.require_display({})
    rendering.require_display({"WAYLAND_DISPLAY": "wayland-0"})


def _headless_env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env.pop("MUJOCO_GL", None)
    env.pop("PYOPENGL_PLATFORM", None)
    return env


def _run(code: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=300,
        env=_headless_env(),
    )  # fmt: skip


def test_import_chooses_an_installed_backend_on_a_headless_machine() -> None:
    if not (rendering.osmesa_available() or rendering.egl_available()):
        pytest.skip(f"neither EGL nor OSMesa is installed: {rendering.INSTALL_HINT}")
    probe = _run("import os, tips_gym; print(os.environ['MUJOCO_GL'])")
    assert probe.returncode == 0, probe.stderr
    assert probe.stdout.split() == ["egl" if rendering.egl_available() else "osmesa"]


pytest.importorskip("mujoco")


@pytest.mark.simulator
def test_render_without_any_backend_raises_one_error_naming_the_packages() -> None:
    code = (
        "import ctypes.util; ctypes.util.find_library = lambda name: None\n"  # a fresh machine
        "import os, gymnasium as gym, tips_gym\n"
        "assert 'MUJOCO_GL' not in os.environ\n"
        "env = gym.make('TIPS/ReacherFixedTarget-v0', render_mode='rgb_array')\n"
        "env.reset(seed=0)\n"
        "try:\n    env.render()\n"
        "except tips_gym.tasks.rendering.RenderingUnavailableError as e:\n    print(e)\n"
    )
    probe = _run(code)
    assert probe.returncode == 0, probe.stderr
    assert "libosmesa6" in probe.stdout and "libegl1" in probe.stdout
    assert "gladLoadGL" not in probe.stdout + probe.stderr


@pytest.mark.simulator
def test_reacher_offers_no_window_without_a_display(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(sys, "platform", "linux")
    env = gym.make("TIPS/ReacherFixedTarget-v0")
    assert "human" not in env.metadata["render_modes"]
    assert "rgb_array" in env.metadata["render_modes"]
    human = gym.make("TIPS/ReacherFixedTarget-v0", render_mode="human")
    with pytest.raises(RenderingUnavailableError, match="no display"):
        human.reset(seed=0)  # a "human" env renders its window at every reset and step
        human.render()
    env.close()
    human.close()


@pytest.mark.simulator
@pytest.mark.parametrize("env_id", ["TIPS/ReacherFixedTarget-v0", "TIPS/IiwaReach-v0"])
def test_a_renderer_left_open_is_closed_at_exit_without_errors(
    env_id: str, offscreen_gl: None
) -> None:
    code = (
        "import gymnasium as gym, tips_gym\n"
        f"env = gym.make({env_id!r}, render_mode='rgb_array')\n"
        "env.reset(seed=0)\n"
        "print(env.render().shape)\n"  # never closed
    )
    probe = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=300
    )
    assert probe.returncode == 0, probe.stderr
    assert "Exception ignored" not in probe.stderr, probe.stderr


@pytest.mark.simulator
def test_a_fresh_headless_interpreter_makes_and_checks_reacher_by_its_prefixed_id(
    offscreen_gl: None,
) -> None:
    code = (
        "import gymnasium as gym\n"  # no `import tips_gym`: the prefix imports it
        "from gymnasium.utils.env_checker import check_env\n"
        "env = gym.make('tips_gym:TIPS/ReacherFixedTarget-v0')\n"
        "check_env(env.unwrapped)\n"  # every render mode it declares, headless
        "print(env.spec.max_episode_steps)\n"
    )
    probe = _run(code)  # MUJOCO_GL unset, no display: the import chooses the backend
    assert probe.returncode == 0, probe.stderr[-2000:]
    assert probe.stdout.split()[-1] == "50"
    assert "Exception ignored" not in probe.stderr
