"""Draw pages of the NASA-TLX questionnaire of a user study and save them as PNG.

No window is opened: the pages are drawn off screen, as ``tips-gym study run`` shows
them to a participant after each condition.

    python examples/questionnaire_screenshot.py --out docs/images
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from tips_gym.runs import tlx
from tips_gym.runs.questionnaire import save_screenshot


def main(argv: list[str] | None = None) -> None:
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=".", help="folder of the two images")
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    answers = tlx.empty_answers()
    answers["tlx"]["ratings"] = {"mental": 65, "physical": 15, "temporal": 45}
    for page, name in (("tlx/temporal", "questionnaire-rating.png"),
                       ("pair/0", "questionnaire-pair.png")):  # fmt: skip
        path = save_screenshot(out / name, page, answers)
        print(f"wrote {path}")


if __name__ == "__main__":
    main()
