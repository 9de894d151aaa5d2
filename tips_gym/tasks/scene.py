"""How a task's feedback looks on screen: words for each coordinate and where it sits.

A :class:`Scene` tells the teaching window what a person reads in the frame: each
feedback coordinate in the task's words (:class:`Cue`: "pole tip: left / right"), the
pixel where the coordinate is anchored in the rendered frame (the pole tip, the
fingertip, the lander) with the direction on screen that ``+1`` points to, and words
for an executed action. Every part is optional: a task without a scene is shown with
its coordinate names and no arrows in the frame.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = [
    "Anchor",
    "Cue",
    "Scene",
    "SiteAnchor",
    "TaskPointAnchor",
    "gymnasium_scene",
    "mujoco_anchor",
    "project",
]

#: A direction on screen: pixels right and down of a unit step (``(0, 0)``: none to
#: draw, the motion points at the camera); ``None``: a turn (``+1`` is
#: counter-clockwise as the frame shows it).
Direction = tuple[float, float] | None


@dataclass(frozen=True)
class Cue:
    """One feedback coordinate as a person names it.

    Args:
        label: What moves, in the task's words (``"pole tip"``).
        minus: What ``-1`` asks, in words (``"left"``).
        plus: What ``+1`` asks (``"right"``).

    """

    label: str
    minus: str
    plus: str

    def __post_init__(self) -> None:
        for name in ("label", "minus", "plus"):
            value = getattr(self, name)
            if not isinstance(value, str) or not value:
                raise TypeError(f"a Cue's {name} must be a non-empty str, got {value!r}")

    def words(self, sign: int) -> str:
        """``"pole tip right"`` for ``+1``, ``"pole tip left"`` for ``-1``."""
        return f"{self.label} {self.plus if sign > 0 else self.minus}"


@dataclass(frozen=True)
class Anchor:
    """Where the feedback coordinates sit in one rendered frame.

    Args:
        pixel: ``(x, y)`` in the frame's pixels (x right, y down).
        directions: Per coordinate, the screen direction ``+1`` points to (a unit
            ``(dx, dy)``; ``(0, 0)``: none), or ``None`` for a turn (counter-clockwise
            on screen).
        action_pixel: Where to draw the executed action (default: ``pixel``).

    """

    pixel: tuple[float, float]
    directions: tuple[Direction, ...]
    action_pixel: tuple[float, float] | None = None


@dataclass(frozen=True)
class Scene:
    """A task's feedback as the teaching window shows it.

    Args:
        cues: One :class:`Cue` per feedback coordinate, in order.
        anchor: ``env -> Anchor | None``, called with the unwrapped env right after a
            frame was rendered (``None``: nothing to anchor in this frame).
        action: ``action -> words`` for an executed action (``"push right"``);
            default: its numbers.
        action_direction: ``action -> (dx, dy)`` on screen, for an arrow of the
            executed action at the anchor's ``action_pixel`` (``None``: words only).

    Example:
        >>> scene = Scene((Cue("pole tip", "left", "right"),))
        >>> scene.legend(["pole_tip_velocity"])
        [('pole tip', 'left', 'right')]
        >>> scene.describe(np.array([0.25, -1.0]))
        '0.25, -1'

    """

    cues: tuple[Cue, ...]
    anchor: Callable[[Any], Anchor | None] | None = None
    action: Callable[[Any], str] | None = None
    action_direction: Callable[[Any], tuple[float, float] | None] | None = None

    def __post_init__(self) -> None:
        if not self.cues or not all(isinstance(cue, Cue) for cue in self.cues):
            raise TypeError(f"a Scene needs one Cue per feedback coordinate, got {self.cues!r}")

    def legend(self, names: Sequence[str]) -> list[tuple[str, str, str]]:
        """``(label, minus, plus)`` per coordinate of ``names``.

        Raises:
            ValueError: ``names`` has another number of coordinates than the cues.

        """
        if len(names) != len(self.cues):
            raise ValueError(
                f"the scene has {len(self.cues)} cues, the source {len(names)} coordinates "
                f"({list(names)})"
            )
        return [(cue.label, cue.minus, cue.plus) for cue in self.cues]

    def describe(self, action: Any) -> str:
        """The executed ``action`` in words."""
        if self.action is not None:
            return self.action(action)
        values = np.atleast_1d(np.asarray(action, dtype=float)).ravel()
        return ", ".join(f"{v:.3g}" for v in values)


def project(scene: Any, point: Sequence[float], size: tuple[int, int]) -> tuple[float, float]:
    """A world point's pixel in a MuJoCo frame rendered from ``scene`` (an ``MjvScene``).

    ``size`` is the frame's ``(width, height)``. Reads the scene's OpenGL cameras (the
    two eyes ``mjv_updateScene`` sets, as every MuJoCo renderer does before drawing).
    """
    camera = scene.camera[0]  # the left eye; a mono frame is seen from between the eyes
    pos, forward, up = (
        (np.asarray(getattr(camera, name), dtype=float) + getattr(scene.camera[1], name)) / 2
        for name in ("pos", "forward", "up")
    )
    right = np.cross(forward, up)
    offset = np.asarray(point, dtype=float) - pos
    depth = float(offset @ forward)
    near = float(camera.frustum_near)
    if camera.orthographic or depth <= 0:
        x, y = float(offset @ right), float(offset @ up)
    else:
        x, y = float(offset @ right) * near / depth, float(offset @ up) * near / depth
    center, half = float(camera.frustum_center), float(camera.frustum_width)
    bottom, top = float(camera.frustum_bottom), float(camera.frustum_top)
    width, height = size
    if half == 0.0:  # MuJoCo's "from the viewport": the frame's aspect ratio
        half = (top - bottom) / 2 * width / height
    return (x - (center - half)) / (2 * half) * width, (top - y) / (top - bottom) * height


def mujoco_anchor(
    scene: Any,
    point: Sequence[float],
    axes: Sequence[Sequence[float]],
    size: tuple[int, int],
) -> Anchor:
    """An anchor at a world point with each coordinate's world axis turned into pixels.

    ``axes``: per feedback coordinate, the world direction its ``+1`` moves the point.
    """
    pixel = project(scene, point, size)
    directions: list[Direction] = []
    for axis in axes:
        tip = project(scene, np.asarray(point, dtype=float) + 0.05 * np.asarray(axis), size)
        dx, dy = tip[0] - pixel[0], tip[1] - pixel[1]
        norm = math.hypot(dx, dy)
        directions.append((dx / norm, dy / norm) if norm > 1e-6 else (0.0, 0.0))
    return Anchor(pixel, tuple(directions))


def gymnasium_scene(env: Any) -> tuple[Any, tuple[int, int]] | None:
    """The ``MjvScene`` of a Gymnasium MuJoCo env's latest ``rgb_array`` frame, and its size.

    ``None`` before the first frame.
    """
    renderer = getattr(env, "mujoco_renderer", None)
    viewer = getattr(renderer, "_viewers", {}).get("rgb_array") if renderer else None
    if renderer is None or viewer is None:
        return None
    return viewer.scn, (int(renderer.width), int(renderer.height))


@dataclass(frozen=True)
class TaskPointAnchor:
    """A robot task's point (``env.task.<method>()``, world metres) in the adapter's frame.

    Args:
        method: The task's method that gives the point (``"eef_position"``).
        axes: Per feedback coordinate, the world direction its ``+1`` moves the point.

    """

    method: str
    axes: tuple[tuple[float, float, float], ...]

    def __call__(self, env: Any) -> Anchor | None:
        """The anchor in the latest frame of the robosuite adapter ``env``."""
        rendered = env.rendered_scene() if hasattr(env, "rendered_scene") else None
        if rendered is None:
            return None
        scene, size = rendered
        return mujoco_anchor(scene, getattr(env.task, self.method)(), self.axes, size)


@dataclass(frozen=True)
class SiteAnchor:
    """A MuJoCo site of a Gymnasium MuJoCo env (``data.site(name)``) in its frame.

    Args:
        site: The site's name (``"robot0:grip"``).
        axes: Per feedback coordinate, the world direction its ``+1`` moves the site.

    """

    site: str
    axes: tuple[tuple[float, float, float], ...]

    def __call__(self, env: Any) -> Anchor | None:
        """The anchor in ``env``'s latest ``rgb_array`` frame."""
        rendered = gymnasium_scene(env)
        if rendered is None:
            return None
        scene, size = rendered
        return mujoco_anchor(scene, env.data.site(self.site).xpos, self.axes, size)
