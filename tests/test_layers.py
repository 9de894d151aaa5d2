"""The package's import rules (tests/layers.py): layers, no cycles, no hidden imports."""

from __future__ import annotations

from pathlib import Path

import layers
import pytest


def test_the_package_keeps_every_import_rule() -> None:
    report = layers.check()
    assert report.modules > 50
    assert report.cycles == []
    assert report.upward == []
    assert report.inside_functions == []
    assert report.unknown == []


def _package(root: Path, files: dict[str, str]) -> Path:
    pkg = root / "tips_gym"
    for name, text in {"__init__.py": "", **files}.items():
        path = pkg / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return pkg


def test_an_import_up_a_layer_is_found(tmp_path) -> None:
    pkg = _package(
        tmp_path,
        {"core/__init__.py": "", "core/a.py": "from tips_gym.runs import b\n",
         "runs/__init__.py": "", "runs/b.py": ""},
    )  # fmt: skip
    assert layers.check(pkg).upward == [
        "tips_gym.core.a (layer 1) imports tips_gym.runs.b (layer 5)"
    ]


def test_a_cycle_within_one_layer_is_found(tmp_path) -> None:
    pkg = _package(
        tmp_path,
        {"tasks/__init__.py": "", "tasks/a.py": "from tips_gym.methods import b\n",
         "methods/__init__.py": "", "methods/b.py": "import tips_gym.tasks.a\n"},
    )  # fmt: skip
    report = layers.check(pkg)
    assert report.upward == []
    assert report.cycles == [["tips_gym.methods.b", "tips_gym.tasks.a"]]


@pytest.mark.parametrize("folder, allowed", [("study", False), ("cli", True)])
def test_an_import_inside_a_function_is_found_outside_cli(tmp_path, folder, allowed) -> None:
    pkg = _package(
        tmp_path,
        {f"{folder}/__init__.py": "", f"{folder}/a.py": "def f():\n    from tips_gym import core\n",
         "core/__init__.py": ""},
    )  # fmt: skip
    found = layers.check(pkg).inside_functions
    assert found == ([] if allowed else [f"tips_gym/{folder}/a.py:2: tips_gym.core"])


def test_a_module_outside_every_layer_is_found(tmp_path) -> None:
    pkg = _package(tmp_path, {"misc.py": ""})
    assert layers.check(pkg).unknown == ["tips_gym.misc"]


def test_the_script_prints_the_counts(capsys) -> None:
    assert layers.main() == 0
    out = capsys.readouterr().out
    assert "import cycles: 0" in out
    assert "tips_gym imports inside functions outside cli/: 0" in out
