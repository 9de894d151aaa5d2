"""Teach CartPole in the teaching window from Python, with scripted key presses.

The window is the one `tips-gym teach --feedback keyboard` opens, at the task's pace
for people and with its scene (the arrows of the direction asked and of the action
executed). Here a script holds the Right and Left arrows instead of a person, and a
screenshot of the window is saved mid-episode. Without a display it runs on SDL's
dummy driver (nothing is shown, the screenshot is the same).

    xvfb-run python examples/window_screenshot.py --out docs/images/teaching-window-overlay.png
"""

from __future__ import annotations

import argparse
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import pygame
import torch

from tips_gym import presets, runs
from tips_gym.feedback.keyboard import KeyboardFeedback
from tips_gym.runs.window import TeachingWindow


@dataclass
class Args:
    env_id: str = "CartPole-v1"
    episodes: int = 3
    seed: int = 4
    screenshot_step: int = 6  # of the last episode
    out: str = "teaching-window-overlay.png"


class ScriptedPerson(TeachingWindow):
    """Holds Right on steps 2-7 and Left on steps 9-15 of every episode; takes the picture.

    Keys still held when an episode ends stay held into the next one, as a person's
    would; this script lets go of both when an episode starts.
    """

    def __init__(self, args: Args, **kwargs: object) -> None:
        super().__init__(**kwargs)  # type: ignore[arg-type]
        self.args = args
        self.saved: Path | None = None

    def pump(self) -> None:
        episode, step = self._position
        right, left = pygame.K_RIGHT, pygame.K_LEFT
        presses = {
            0: [(pygame.KEYUP, right), (pygame.KEYUP, left)],
            2: [(pygame.KEYDOWN, right)],
            8: [(pygame.KEYUP, right)],
            9: [(pygame.KEYDOWN, left)],
            16: [(pygame.KEYUP, left)],
        }
        for kind, key in presses.get(step, []):
            pygame.event.post(pygame.event.Event(kind, key=key))
        super().pump()
        last = episode == self.args.episodes - 1
        if last and step == self.args.screenshot_step and self.saved is None:
            self.saved = self.screenshot(self.args.out)


def main(args: Args) -> Path:
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    torch.set_num_threads(1)
    preset = presets.get(args.env_id)
    source = KeyboardFeedback(preset.space().names)
    window = ScriptedPerson(
        args, source=source, fps=preset.people_fps, countdown=0, scene=preset.scene
    )
    with tempfile.TemporaryDirectory() as folder:
        runs.teach(
            args.env_id,
            teacher="keyboard",
            episodes=args.episodes,
            seed=args.seed,
            out=Path(folder) / "run",
            feedback=source,
            window=window,
            quiet=True,
        )
    if window.saved is None:
        raise RuntimeError(
            f"the last episode ended before step {args.screenshot_step}; choose an earlier step"
        )
    print(f"screenshot: {window.saved}")
    return window.saved


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=Args.out)
    parser.add_argument("--seed", type=int, default=Args.seed)
    cli = parser.parse_args()
    main(Args(out=cli.out, seed=cli.seed))
