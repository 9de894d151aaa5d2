"""MuJoCo's OpenGL backend: chosen before MuJoCo is imported, and checked before a frame.

MuJoCo reads ``MUJOCO_GL`` once, when it is imported. Left unset on a machine without a
display, it tries GLFW, which aborts the interpreter (``glfwGetVideoMode: Assertion``)
or fails with ``gladLoadGL error``. ``import tips_gym`` therefore calls :func:`configure`,
which, when ``MUJOCO_GL`` is unset, Linux has no display and MuJoCo is not imported yet,
sets ``MUJOCO_GL`` (and ``PYOPENGL_PLATFORM``) to the first backend that is installed:

1. ``egl`` when ``libEGL`` loads and reports a device (a GPU driver, or Mesa's
   ``libegl-mesa0``);
2. ``osmesa`` when ``libOSMesa`` is installed (Debian ``libosmesa6``: software rendering);
3. none: a frame is then refused by :func:`require_offscreen` with one clear error
   naming the packages to install.

A ``MUJOCO_GL`` set by the user is always kept. Renderers opened by the package's envs
are closed at exit (:func:`track`), before Python tears its modules down, so OSMesa's
contexts print no ``Exception ignored in ... __del__``.
"""

from __future__ import annotations

import atexit
import ctypes
import ctypes.util
import os
import sys
import weakref
from collections.abc import Callable, MutableMapping
from typing import Any

__all__ = [
    "INSTALL_HINT",
    "RenderingUnavailableError",
    "choose_backend",
    "chosen_backend",
    "configure",
    "egl_available",
    "has_display",
    "offscreen_modes_only",
    "osmesa_available",
    "require_display",
    "require_offscreen",
    "track",
]

#: What to install for offscreen rendering, in the words of every error about it.
INSTALL_HINT = (
    "install Debian's libosmesa6 (software rendering, MUJOCO_GL=osmesa), or libegl1 "
    "with Mesa's libegl-mesa0 or a GPU driver (MUJOCO_GL=egl)"
)

#: The backends MuJoCo offers, and the PyOpenGL platform each needs.
_PYOPENGL = {"egl": "egl", "osmesa": "osmesa", "glfw": None}

_EGL_DEFAULT_DISPLAY = 0
_chosen: str | None = None


class RenderingUnavailableError(RuntimeError):
    """MuJoCo cannot render here: no display for windows, no offscreen OpenGL library."""


def has_display(environ: MutableMapping[str, str] | None = None) -> bool:
    """Whether a window can open: an X or Wayland display is named, or not on Linux."""
    environ = os.environ if environ is None else environ
    if not sys.platform.startswith("linux"):
        return True
    return bool(environ.get("DISPLAY") or environ.get("WAYLAND_DISPLAY"))


def osmesa_available() -> bool:
    """Whether ``libOSMesa`` (Debian ``libosmesa6``) is installed."""
    return ctypes.util.find_library("OSMesa") is not None


def egl_available() -> bool:
    """Whether ``libEGL`` loads and reports at least one device to render on.

    Only the library is asked (``eglQueryDevicesEXT``, as MuJoCo's EGL backend does):
    no context is created. ``libegl1`` alone (GLVND without a vendor library) reports
    no device.
    """
    name = ctypes.util.find_library("EGL")
    if name is None:
        return False
    try:
        egl = ctypes.CDLL(name)
        egl.eglGetProcAddress.restype = ctypes.c_void_p
        egl.eglGetProcAddress.argtypes = [ctypes.c_char_p]
        address = egl.eglGetProcAddress(b"eglQueryDevicesEXT")
        if not address:
            return False
        query = ctypes.CFUNCTYPE(
            ctypes.c_uint, ctypes.c_int, ctypes.c_void_p, ctypes.POINTER(ctypes.c_int)
        )(address)
        count = ctypes.c_int(0)
        return bool(query(0, None, ctypes.byref(count))) and count.value > 0
    except (OSError, AttributeError):
        return False


def choose_backend(
    environ: MutableMapping[str, str],
    *,
    display: Callable[[], bool],
    egl: Callable[[], bool] | None = None,
    osmesa: Callable[[], bool] | None = None,
) -> str | None:
    """The ``MUJOCO_GL`` to set: ``None`` to leave it as it is (set, a display, or none).

    Args:
        environ: The environment variables (``MUJOCO_GL`` set there is kept).
        display: Whether a window can open (then MuJoCo's own default, GLFW, works).
        egl: Whether the EGL backend can render (probed only when needed; default
            :func:`egl_available`).
        osmesa: Whether the OSMesa backend can (default :func:`osmesa_available`).

    Example:
        >>> choose_backend({}, display=lambda: False, egl=lambda: False, osmesa=lambda: True)
        'osmesa'
        >>> choose_backend({"MUJOCO_GL": "egl"}, display=lambda: False) is None
        True

    """
    if environ.get("MUJOCO_GL") or display():
        return None
    if (egl or egl_available)():
        return "egl"
    if (osmesa or osmesa_available)():
        return "osmesa"
    return None


def configure(environ: MutableMapping[str, str] | None = None) -> str | None:
    """Set ``MUJOCO_GL`` and ``PYOPENGL_PLATFORM`` for a headless machine (see the module).

    Nothing changes once MuJoCo is imported (it has read ``MUJOCO_GL`` already) or when
    ``MUJOCO_GL`` is set. Returns the backend it set, or ``None``.
    """
    global _chosen
    environ = os.environ if environ is None else environ
    if "mujoco" in sys.modules:
        return None
    backend = choose_backend(environ, display=lambda: has_display(environ))
    if backend is not None:
        environ["MUJOCO_GL"] = backend
        platform = _PYOPENGL[backend]
        if platform is not None:
            environ.setdefault("PYOPENGL_PLATFORM", platform)
        _chosen = backend
    return backend


def chosen_backend() -> str | None:
    """The backend :func:`configure` set at import (``None``: it set none)."""
    return _chosen


def require_offscreen(environ: MutableMapping[str, str] | None = None) -> None:
    """Refuse, with one clear error, an offscreen frame that MuJoCo cannot render.

    Raises:
        RenderingUnavailableError: ``MUJOCO_GL`` names a backend whose library is not
            installed, or it is unset on a machine with neither a display nor a backend.

    """
    environ = os.environ if environ is None else environ
    backend = environ.get("MUJOCO_GL") or None
    if backend == "osmesa" and not osmesa_available():
        missing = "MUJOCO_GL=osmesa, but libOSMesa is not installed"
    elif backend == "egl" and ctypes.util.find_library("EGL") is None:
        missing = "MUJOCO_GL=egl, but libEGL is not installed"
    elif backend is None and not has_display(environ):
        missing = "there is no display and MUJOCO_GL is unset, and neither EGL nor OSMesa is"
        missing += " installed"
    else:
        return
    raise RenderingUnavailableError(f"MuJoCo cannot render here: {missing}; {INSTALL_HINT}")


def require_display(environ: MutableMapping[str, str] | None = None) -> None:
    """Refuse a window (``render_mode="human"``) where none can open.

    Raises:
        RenderingUnavailableError: On Linux without ``DISPLAY`` or ``WAYLAND_DISPLAY``.

    """
    if not has_display(environ):
        raise RenderingUnavailableError(
            "render_mode='human' opens a window, but there is no display (DISPLAY and "
            "WAYLAND_DISPLAY are unset); render offscreen with render_mode='rgb_array' "
            "or run under a display (e.g. xvfb-run)"
        )


def offscreen_modes_only(env: Any) -> None:
    """Without a display, drop ``"human"`` from ``env.metadata["render_modes"]`` (this env's).

    Tools that try every declared mode (Gymnasium's ``check_env``) then do not open a
    window where none can open, which in GLFW aborts the interpreter.
    """
    modes = list(env.metadata.get("render_modes", []))
    if "human" in modes and not has_display():
        env.metadata = {**env.metadata, "render_modes": [m for m in modes if m != "human"]}


#: Objects holding renderers, with the method that frees them, closed at exit.
_open: weakref.WeakKeyDictionary[Any, str] = weakref.WeakKeyDictionary()


def track(owner: Any, release: str = "close") -> None:
    """Free ``owner``'s renderer at exit (``owner.<release>()``) unless it is gone by then.

    Python frees what is left at exit after its modules are torn down, when MuJoCo's
    OSMesa context can no longer free itself (``Exception ignored in ... __del__``).
    """
    if not _open and not _registered:
        # Registered at the first renderer, after MuJoCo's backend registered its own
        # handlers (EGL terminates its display at exit), so that this one runs first.
        atexit.register(_release_all)
        _registered.append(True)
    _open[owner] = release


_registered: list[bool] = []


def _release_all() -> None:
    for owner, release in list(_open.items()):
        try:
            getattr(owner, release)()
        except Exception:  # at exit, a renderer that cannot close is moot
            pass
    _open.clear()
