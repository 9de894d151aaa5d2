"""A stand-in for a pygame joystick: fixed axes and an optional hat."""

from __future__ import annotations


class Stick:
    """``axes`` as the stick's axis values; ``hat`` as its one hat, or none."""

    def __init__(self, axes: list[float], hat: tuple[int, int] | None = None) -> None:
        self.axes, self.hat = axes, hat

    def get_numaxes(self) -> int:
        return len(self.axes)

    def get_axis(self, i: int) -> float:
        return self.axes[i]

    def get_numhats(self) -> int:
        return 0 if self.hat is None else 1

    def get_hat(self, i: int) -> tuple[int, int]:
        assert self.hat is not None
        return self.hat
