"""``python -m tips_gym``: the ``tips-gym`` command."""

from __future__ import annotations

import sys

from tips_gym.cli.main import main

if __name__ == "__main__":
    sys.exit(main())
