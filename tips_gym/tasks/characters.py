"""The reference characters of the laser-drawing task, each one continuous stroke.

A laser point cannot be lifted, so every character is a single polyline, drawn from its
first point to its last. Coordinates are in units of the character's height (``y`` up,
``0 <= y <= 1``); :func:`character_path` scales them to metres on the board.
"""

from __future__ import annotations

import numpy as np

__all__ = ["CHARACTERS", "character_path", "resample"]


def _arc(cx: float, cy: float, rx: float, ry: float, start: float, stop: float, n: int) -> list:
    """Points on an elliptic arc, angles in degrees (counter-clockwise from +x)."""
    angles = np.radians(np.linspace(start, stop, n))
    return [(cx + rx * np.cos(a), cy + ry * np.sin(a)) for a in angles]


#: Each character as a polyline in units of its height.
CHARACTERS: dict[str, tuple[tuple[float, float], ...]] = {
    "L": ((0.0, 1.0), (0.0, 0.0), (0.6, 0.0)),
    "V": ((0.0, 1.0), (0.35, 0.0), (0.7, 1.0)),
    "Z": ((0.0, 1.0), (0.7, 1.0), (0.0, 0.0), (0.7, 0.0)),
    "N": ((0.0, 0.0), (0.0, 1.0), (0.7, 0.0), (0.7, 1.0)),
    "M": ((0.0, 0.0), (0.0, 1.0), (0.4, 0.45), (0.8, 1.0), (0.8, 0.0)),
    "W": ((0.0, 1.0), (0.2, 0.0), (0.4, 0.65), (0.6, 0.0), (0.8, 1.0)),
    "C": tuple(_arc(0.4, 0.5, 0.4, 0.5, 45.0, 315.0, 28)),
    "S": tuple(
        _arc(0.3, 0.75, 0.3, 0.25, 20.0, 270.0, 16)[:-1]
        + _arc(0.3, 0.25, 0.3, 0.25, 90.0, -160.0, 16)
    ),
}


def resample(points: np.ndarray, spacing: float) -> np.ndarray:
    """Points along the polyline ``points`` (shape ``(n, 2)``) at most ``spacing`` apart.

    The polyline's vertices are kept; each segment is cut into equal pieces.

    Example:
        >>> resample(np.array([[0.0, 0.0], [1.0, 0.0]]), 0.4)[:, 0].tolist()
        [0.0, 0.3333333333333333, 0.6666666666666666, 1.0]

    """
    points = np.asarray(points, dtype=float)
    if len(points) < 2:
        return points.copy()
    segments = np.diff(points, axis=0)
    pieces = np.maximum(1, np.ceil(np.linalg.norm(segments, axis=1) / spacing)).astype(int)
    index = np.repeat(np.arange(len(segments)), pieces)
    first = np.cumsum(pieces) - pieces
    fraction = (np.arange(index.size) - first[index] + 1) / pieces[index]
    inner = points[:-1][index] + fraction[:, None] * segments[index]
    return np.concatenate([points[:1], inner])


def character_path(name: str, height: float) -> np.ndarray:
    """The polyline of character ``name`` in metres, ``height`` tall, from its first point.

    Raises:
        ValueError: For an unknown character; the message lists the accepted ones.

    """
    if name not in CHARACTERS:
        raise ValueError(f"unknown character {name!r}; accepted are {sorted(CHARACTERS)}")
    return np.asarray(CHARACTERS[name], dtype=float) * float(height)
