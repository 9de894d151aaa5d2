"""The package's import rules, checked by walking every module's syntax tree.

Run ``python tests/layers.py`` to print the counts; ``tests/test_layers.py`` asserts them.

- Every module belongs to a layer (its first package under ``tips_gym``; see
  :data:`LAYERS`) and imports tips_gym modules of its own layer or lower ones only.
- The module import graph has no cycle.
- No tips_gym import sits inside a function, except in ``cli/`` (which keeps the
  command's start fast). Third-party packages may be imported lazily anywhere.
"""

from __future__ import annotations

import ast
import sys
from dataclasses import dataclass, field
from pathlib import Path

PACKAGE = "tips_gym"
ROOT = Path(__file__).resolve().parent.parent / PACKAGE

#: The layer of each top-level part of the package; a module may import its own layer
#: and lower ones.
LAYERS = {
    "core": 1,
    "feedback": 2,
    "data": 2,
    "methods": 3,
    "tasks": 3,
    "baselines": 4,
    "presets": 5,
    "runs": 5,
    "study": 6,
    "cli": 7,
    "": 8,  # the package's own __init__: the public facade
    "_deprecated": 8,  # the 0.1 module paths, aliases kept by the facade
    "__main__": 8,  # python -m tips_gym: the command, above everything it runs
}

#: Parts whose functions may import tips_gym modules (lazily, for a fast start).
LAZY_ALLOWED = {"cli"}


@dataclass
class Report:
    """What the walk found."""

    modules: int = 0
    upward: list[str] = field(default_factory=list)
    inside_functions: list[str] = field(default_factory=list)
    cycles: list[list[str]] = field(default_factory=list)
    unknown: list[str] = field(default_factory=list)


def module_names(root: Path = ROOT) -> dict[str, Path]:
    """Every module of the package by dotted name (packages by their own name)."""
    out = {}
    for path in sorted(root.rglob("*.py")):
        parts = list(path.relative_to(root.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = path
    return out


def layer_of(module: str) -> int | None:
    """The layer of a dotted module name (None for a part :data:`LAYERS` lacks)."""
    parts = module.split(".")
    return LAYERS.get(parts[1] if len(parts) > 1 else "")


def _targets(node: ast.AST, module: str, is_package: bool, known: set[str]) -> list[str]:
    """The tips_gym modules an import statement loads."""
    if isinstance(node, ast.Import):
        return [a.name for a in node.names if a.name.split(".")[0] == PACKAGE]
    assert isinstance(node, ast.ImportFrom)
    if node.level:
        base = module.split(".")
        base = base if is_package else base[:-1]
        base = base[: len(base) - node.level + 1]
        source = ".".join(base + ([node.module] if node.module else []))
    else:
        source = node.module or ""
    if source.split(".")[0] != PACKAGE:
        return []
    found = [f"{source}.{a.name}" for a in node.names if f"{source}.{a.name}" in known]
    if len(found) < len(node.names):
        found.append(source)
    return found


def _functions(tree: ast.AST) -> list[tuple[int, int]]:
    return [
        (n.lineno, n.end_lineno or n.lineno)
        for n in ast.walk(tree)
        if isinstance(n, ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda)
    ]


def imports(root: Path = ROOT) -> tuple[dict[str, set[str]], list[str], int]:
    """The import graph, the imports found inside functions, and the module count."""
    modules = module_names(root)
    known = set(modules)
    graph: dict[str, set[str]] = {name: set() for name in modules}
    inside: list[str] = []
    for name, path in modules.items():
        tree = ast.parse(path.read_text(), filename=str(path))
        spans = _functions(tree)
        for node in ast.walk(tree):
            if not isinstance(node, ast.Import | ast.ImportFrom):
                continue
            targets = _targets(node, name, path.name == "__init__.py", known)
            if not targets:
                continue
            graph[name].update(t for t in targets if t != name)
            if any(a <= node.lineno <= b for a, b in spans):
                inside.append(f"{path.relative_to(root.parent)}:{node.lineno}: {targets[0]}")
    return graph, inside, len(modules)


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in graph:
                continue
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    sys.setrecursionlimit(max(10_000, sys.getrecursionlimit()))
    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def check(root: Path = ROOT) -> Report:
    """Walk the package under ``root`` and report every broken rule."""
    graph, inside, count = imports(root)
    report = Report(modules=count)
    for module, targets in sorted(graph.items()):
        own = layer_of(module)
        if own is None:
            report.unknown.append(module)
            continue
        for target in sorted(targets):
            theirs = layer_of(target)
            if theirs is None or theirs > own:
                report.upward.append(f"{module} (layer {own}) imports {target} (layer {theirs})")
    for line in inside:
        part = line.split("/")[1] if "/" in line else ""
        if part not in LAZY_ALLOWED:
            report.inside_functions.append(line)
    report.cycles = cycles(graph)
    return report


def main() -> int:
    """Print the counts and every finding; exit 1 when a rule is broken."""
    report = check()
    print(f"modules: {report.modules}")
    print(f"import cycles: {len(report.cycles)}")
    print(f"tips_gym imports inside functions outside cli/: {len(report.inside_functions)}")
    print(f"imports up a layer: {len(report.upward)}")
    print(f"modules outside every layer: {len(report.unknown)}")
    for title, items in (
        ("cycle", [" <-> ".join(c) for c in report.cycles]),
        ("inside a function", report.inside_functions),
        ("up a layer", report.upward),
        ("no layer", report.unknown),
    ):
        for item in items:
            print(f"  {title}: {item}")
    broken = report.cycles or report.inside_functions or report.upward or report.unknown
    return 1 if broken else 0


if __name__ == "__main__":
    raise SystemExit(main())
