from __future__ import annotations

import math
import runpy
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

pytestmark = pytest.mark.window

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def load(name: str) -> dict[str, Any]:
    return runpy.run_path(str(EXAMPLES / name), run_name="not_main")


def check_teach_cartpole(capsys: pytest.CaptureFixture[str]) -> None:
    module = load("teach_cartpole.py")
    total = module["main"](episodes=1)
    assert isinstance(total, float)
    assert 0 < total <= 500
    out = capsys.readouterr().out
    assert "episode 1:" in out and "policy alone: return" in out


def check_custom_feedback(capsys: pytest.CaptureFixture[str]) -> None:
    module = load("custom_feedback.py")
    args = module["Args"](episodes=1, exploration_steps=100, max_steps=50)
    returns = module["main"](args)
    assert isinstance(returns, list) and len(returns) == 1
    assert all(isinstance(r, float) and math.isfinite(r) for r in returns)
    assert "episode 1: return" in capsys.readouterr().out

    two = module["main"](module["Args"](episodes=2, exploration_steps=100, max_steps=20))
    assert len(two) == 2


def check_window_screenshot(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    import pygame

    module = load("window_screenshot.py")
    out = tmp_path / "window.png"
    saved = module["main"](module["Args"](episodes=1, screenshot_step=4, out=str(out)))
    assert saved == out
    assert pygame.image.load(out).get_size() == (960, 560)
    assert f"screenshot: {out}" in capsys.readouterr().out


def check_questionnaire_screenshot(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    import pygame

    module = load("questionnaire_screenshot.py")
    module["main"](["--out", str(tmp_path)])
    rating = pygame.image.load(tmp_path / "questionnaire-rating.png")
    pair = pygame.image.load(tmp_path / "questionnaire-pair.png")
    assert rating.get_size() == pair.get_size() == (960, 560)
    assert pygame.image.tobytes(rating, "RGB") != pygame.image.tobytes(pair, "RGB")
    assert "wrote" in capsys.readouterr().out


CHECKS: dict[str, Callable[..., None]] = {
    "teach_cartpole.py": check_teach_cartpole,
    "custom_feedback.py": check_custom_feedback,
    "window_screenshot.py": check_window_screenshot,
    "questionnaire_screenshot.py": check_questionnaire_screenshot,
}


def test_every_example_is_checked() -> None:
    assert sorted(p.name for p in EXAMPLES.glob("*.py")) == sorted(CHECKS)


@pytest.mark.parametrize("name", sorted(CHECKS))
def test_example_runs(name: str, capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    check = CHECKS[name]
    if "tmp_path" in check.__code__.co_varnames[: check.__code__.co_argcount]:
        check(capsys, tmp_path)
    else:
        check(capsys)


def test_importing_an_example_runs_nothing(capsys: pytest.CaptureFixture[str]) -> None:
    for path in sorted(EXAMPLES.glob("*.py")):
        module = runpy.run_path(str(path), run_name="not_main")
        assert callable(module["main"]), path.name
    assert capsys.readouterr().out == ""
