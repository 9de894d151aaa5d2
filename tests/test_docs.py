"""The docs run as written: every code block of README.md and docs/ is run or accounted for.

The convention, for whoever writes a page:

- Every fenced block names its language. ``python``, ``bash``, ``sh``, ``shell`` and
  ``console`` blocks are code and run; ``text`` (output, file trees, usage lines) and
  ``bibtex`` are not code and never run. A block without a language, or with another
  one, fails the test.
- Every code block runs alone, as a reader who copies it into a fresh folder would run
  it: after the page's set-up block (if it declares one, see below) and nothing else.
  The blocks of a page run in order in one Python process (``python page.py``, so a
  page that starts worker processes needs its ``if __name__ == "__main__":`` guard, as
  a user's script would), each in a fresh copy of the folder the set-up block left and
  in a fresh namespace holding only the set-up block's names. A shell block runs with
  ``bash -e``; a ``console`` block's commands are its ``$ `` lines, the other lines are
  output. ``tips-gym``, ``.venv/bin/tips-gym`` and ``python`` are this checkout's
  (``python -m tips_gym.cli``).
- An HTML comment on the line before a block changes that, and says why:

  - ``<!-- docs-test: skip REASON -->``: not run (it installs, needs a person, or
    outlines code that a function of the package runs);
  - ``<!-- docs-test: parse-only REASON -->``: a shell block whose ``tips-gym``
    commands take too long or need a person; their arguments are parsed by the
    command's parser, nothing runs;
  - ``<!-- docs-test: needs-render -->``: MuJoCo must render offscreen; without it the
    whole page is skipped, naming the packages to install;
  - ``<!-- docs-test: setup -->``: the page's set-up block (one at most; the page says
    that the blocks after it rely on it): it runs first, once, and every other block
    starts from its names and the files it made.

A failure names the page, the line of the block (and of the failing line) and the error.
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
import textwrap
from collections.abc import Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = ["README.md", *sorted(str(p.relative_to(ROOT)) for p in (ROOT / "docs").rglob("*.md"))]
PYTHON = {"python", "py"}
SHELL = {"bash", "sh", "shell", "console"}
NOT_CODE = {"text", "bibtex"}
MARKERS = {"skip", "parse-only", "needs-render", "setup"}
#: Words in a page's code that mean it needs a simulator (the ``simulator`` marker).
SIMULATED = re.compile(r"Reacher|Lunar|Iiwa|Fetch|robosuite|mujoco")
#: Seconds one page may take.
PAGE_TIMEOUT = 900

_FENCE = re.compile(r"^(?P<indent>[ \t]*)(?P<fence>`{3,}|~{3,})[ \t]*(?P<info>[^`\s]*)[^`]*$")
_MARKER = re.compile(r"^\s*<!--\s*docs-test:\s*(?P<name>[\w-]+)\s*(?P<reason>.*?)\s*-->\s*$")


@dataclass(frozen=True)
class Block:
    """One fenced block of a page: where it is, its language, its marker and its code."""

    page: str
    line: int  # the line of the opening fence, 1-based
    language: str
    code: str  # without the fences and the indentation of the opening fence
    marker: str | None = None
    reason: str = ""

    @property
    def where(self) -> str:
        return f"{self.page}:{self.line} ({self.language or 'no language'} block)"

    @property
    def runs(self) -> bool:
        return self.marker not in ("skip", "parse-only") and (
            self.language in PYTHON or self.language in SHELL
        )


def blocks(page: str) -> list[Block]:
    """The fenced blocks of ``page`` (a path relative to the repository)."""
    lines = (ROOT / page).read_text(encoding="utf-8").splitlines()
    found, i = [], 0
    while i < len(lines):
        match = _FENCE.match(lines[i])
        if match is None:
            i += 1
            continue
        indent, fence = match["indent"], match["fence"]
        end = i + 1
        while end < len(lines) and not (
            lines[end].strip().startswith(fence) and lines[end].strip().strip(fence[0]) == ""
        ):
            end += 1
        body = [_dedent(line, indent) for line in lines[i + 1 : end]]
        previous = next((lines[j] for j in range(i - 1, -1, -1) if lines[j].strip()), "")
        marker = _MARKER.match(previous)
        name, reason = (marker["name"], marker["reason"]) if marker else (None, "")
        found.append(Block(page, i + 1, match["info"].lower(), "\n".join(body), name, reason))
        i = end + 1
    return found


def _dedent(line: str, indent: str) -> str:
    return line[len(indent) :] if line.startswith(indent) else line.lstrip()


def problems(block: Block) -> list[str]:
    """What breaks the convention in ``block`` (empty when it is fine)."""
    out = []
    known = PYTHON | SHELL | NOT_CODE
    if block.language not in known:
        out.append(
            f"{block.where}: give the block a language: python, bash or console for code "
            f"that runs, text for output or illustration (got {block.language!r})"
        )
    if block.marker is not None and block.marker not in MARKERS:
        out.append(f"{block.where}: unknown marker docs-test: {block.marker} (use {MARKERS})")
    if block.marker in ("skip", "parse-only") and not block.reason:
        out.append(f"{block.where}: docs-test: {block.marker} needs a reason")
    if block.marker == "parse-only" and block.language not in SHELL:
        out.append(f"{block.where}: parse-only is for shell blocks")
    if block.marker is not None and block.language in NOT_CODE:
        out.append(f"{block.where}: a {block.language} block never runs; drop its marker")
    return out


def shell_lines(block: Block) -> list[str | None]:
    """The block's shell script line by line (None where a console block shows output)."""
    lines = block.code.splitlines()
    if block.language != "console":
        return list(lines)
    return [line[2:] if line.startswith("$ ") else None for line in lines]


def commands(block: Block) -> list[tuple[int, list[str]]]:
    """Each command of a shell block: its page line and its words (comments dropped)."""
    out, pending, start = [], "", 0
    for offset, line in enumerate(shell_lines(block)):
        if line is None:
            continue
        if not pending:
            start = block.line + 1 + offset
        if line.rstrip().endswith("\\"):
            pending += line.rstrip()[:-1] + " "
            continue
        words = shlex.split(pending + line, comments=True)
        pending = ""
        if words:
            out.append((start, words))
    return out


# ---------------------------------------------------------------------------- every block
ALL_BLOCKS = [block for page in PAGES for block in blocks(page)]


def test_the_pages_have_code_blocks() -> None:
    assert len(ALL_BLOCKS) > 40
    assert {"README.md", "docs/getting-started.md", "docs/study.md"} <= {b.page for b in ALL_BLOCKS}


@pytest.mark.parametrize("page", PAGES)
def test_every_block_follows_the_convention(page: str) -> None:
    found = [problem for block in blocks(page) for problem in problems(block)]
    setups = [block for block in blocks(page) if block.marker == "setup"]
    if len(setups) > 1:
        found.append(f"{page}: one set-up block a page, got {[b.line for b in setups]}")
    if any(not block.runs for block in setups):
        found.append(f"{page}: the set-up block must be python or shell code that runs")
    assert not found, "\n".join(found)


@pytest.mark.parametrize("page", PAGES)
def test_parse_only_commands_are_valid_tips_gym_commands(page: str) -> None:
    from tips_gym.cli.main import _parser

    parser = _parser()
    bad = []
    for block in blocks(page):
        if block.marker != "parse-only":
            continue
        for line, words in commands(block):
            names = [w for w in words if Path(w).name == "tips-gym"]
            if not names:
                bad.append(f"{block.page}:{line}: not a tips-gym command: {shlex.join(words)}")
                continue
            argv = words[words.index(names[0]) + 1 :]
            try:
                parser.parse_args(argv)
            except SystemExit:
                bad.append(f"{block.page}:{line}: `tips-gym {shlex.join(argv)}` does not parse")
    assert not bad, "\n".join(bad)


# ---------------------------------------------------------------------- running the pages
_HEADER = '''\
import subprocess as _docs_subprocess
import sys as _docs_sys


def _docs_shell(where, first_line, script):
    """Run a shell block with bash -e; on failure name the page line and exit."""
    if __name__ != "__main__":  # a spawned worker importing this script
        return
    prologue = "set -eo pipefail\\ntrap 'echo \\"DOCS-LINE $LINENO\\" >&2' ERR\\n"
    _docs_sys.stdout.flush()
    done = _docs_subprocess.run(
        ["bash", "-c", prologue + script], stderr=_docs_subprocess.PIPE, text=True
    )
    _docs_sys.stderr.write(done.stderr)
    if done.returncode:
        lines = [l for l in done.stderr.splitlines() if l.startswith("DOCS-LINE ")]
        line = first_line + int(lines[-1].split()[1]) - 3 if lines else first_line
        _docs_sys.stderr.write(f"DOCS-FAIL {where}, line {line}: exit status {done.returncode}\\n")
        _docs_sys.exit(1)
'''


def page_script(page: str) -> str:
    """The page's runnable blocks as one script: the set-up block, then each block alone."""
    runnable = []
    for block in blocks(page):
        if not block.runs:
            continue
        if block.language in PYTHON:
            code = block.code
        else:
            code = "\n".join(line or "" for line in shell_lines(block))
        runnable.append((block.where, block.line + 1, block.language in PYTHON, code,
                         block.marker == "setup"))  # fmt: skip
    runnable.sort(key=lambda b: not b[4])  # the set-up block first
    return _HEADER + _RUNNER.format(blocks=repr(runnable))


_RUNNER = """
import os as _docs_os
import shutil as _docs_shutil
import traceback as _docs_traceback

_DOCS_BLOCKS = {blocks}


def _docs_python(where, first_line, code, namespace):
    try:
        exec(compile(code, where, "exec"), namespace)
    except SystemExit:
        raise
    except BaseException as exc:
        frames = [f for f in _docs_traceback.extract_tb(exc.__traceback__) if f.filename == where]
        line = first_line + frames[-1].lineno - 1 if frames else first_line
        _docs_traceback.print_exc()
        error = _docs_traceback.format_exception_only(type(exc), exc)[-1].strip()
        _docs_sys.stderr.write(f"DOCS-FAIL {{where}}, line {{line}}: {{error}}\\n")
        _docs_sys.exit(1)


def _docs_run():
    namespace = globals()
    if __name__ != "__main__":  # a spawned worker importing this script: the names only
        for where, first_line, python, code, setup in _DOCS_BLOCKS:
            if python:
                exec(compile(code, where, "exec"), namespace)
        return
    base = _docs_os.getcwd()
    seeded = dict(namespace)  # before the set-up block: only this script's own names
    for number, (where, first_line, python, code, setup) in enumerate(_DOCS_BLOCKS):
        if not setup:  # alone: a fresh copy of the set-up's folder, the set-up's names only
            folder = f"{{base}}-block{{number}}"
            _docs_shutil.copytree(base, folder, symlinks=True)
            _docs_os.chdir(folder)
            namespace.clear()
            namespace.update(seeded)
        if python:
            _docs_python(where, first_line, code, namespace)
        else:
            _docs_shell(where, first_line, code)
        if setup:
            seeded = dict(namespace)
        _docs_os.chdir(base)


_docs_run()
"""


def _tools(folder: Path) -> Path:
    """``.venv/bin`` in ``folder`` with this checkout's ``tips-gym`` and ``python``."""
    bin_dir = folder / ".venv" / "bin"
    bin_dir.mkdir(parents=True)
    for name, command in (
        ("tips-gym", f'exec {shlex.quote(sys.executable)} -m tips_gym.cli "$@"'),
        ("python", f'exec {shlex.quote(sys.executable)} "$@"'),
    ):
        path = bin_dir / name
        path.write_text(f"#!/bin/sh\n{command}\n")
        path.chmod(0o755)
    return bin_dir


def _failure(page: str, stderr: str) -> str:
    """Where the page failed and with what error, from the script's stderr."""
    fails = [line for line in stderr.splitlines() if line.startswith("DOCS-FAIL ")]
    if fails:
        return fails[-1].removeprefix("DOCS-FAIL ")
    error = (stderr.strip().splitlines() or ["no output"])[-1]
    return f"{page}: {error}"


RUNNABLE = [page for page in PAGES if any(b.runs for b in blocks(page))]


def _marks(page: str) -> list[pytest.MarkDecorator]:
    code = "\n".join(b.code for b in blocks(page) if b.runs)
    return [pytest.mark.simulator] if SIMULATED.search(code) else []


def _needs_render(page: str) -> bool:
    return any(b.marker == "needs-render" for b in blocks(page))


def run_page(page: str, folder: Path) -> tuple[str, str] | None:
    """Run the page's script in ``folder``; None when it passed, else (where, stderr tail)."""
    script = folder / (re.sub(r"\W", "_", page) + ".py")
    script.write_text(page_script(page))
    bin_dir = _tools(folder)
    env = {
        **os.environ,
        "PATH": os.pathsep.join([str(bin_dir), os.environ.get("PATH", "")]),
        "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
        # Minari's default folder is the user's home: keep the pages' datasets here.
        "MINARI_DATASETS_PATH": str(folder / ".minari" / "datasets"),
    }
    try:
        done = subprocess.run(
            [sys.executable, script.name], cwd=folder, env=env, capture_output=True,
            text=True, timeout=PAGE_TIMEOUT,
        )  # fmt: skip
    except subprocess.TimeoutExpired:
        return f"{page}: ran past {PAGE_TIMEOUT} s", ""
    if done.returncode == 0:
        return None
    tail = textwrap.indent("\n".join(done.stderr.strip().splitlines()[-30:]), "    ")
    return _failure(page, done.stderr), tail


@pytest.fixture(scope="module")
def page_runs(
    request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory
) -> Iterator[dict[str, Future[tuple[str, str] | None]]]:
    """The selected pages, run at once on all cores (each in its own folder and process)."""
    selected = [
        item.callspec.params["page"]
        for item in request.session.items
        if getattr(item, "originalname", None) == "test_the_page_runs_as_written"
    ]
    try:
        if any(_needs_render(page) for page in selected):
            request.getfixturevalue("offscreen_gl")
        render = True
    except pytest.skip.Exception:
        render = False
    pages = [page for page in selected if render or not _needs_render(page)]
    workers = max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else 2)
    with ThreadPoolExecutor(max_workers=workers) as pool:
        yield {
            page: pool.submit(run_page, page, tmp_path_factory.mktemp(re.sub(r"\W", "_", page)))
            for page in pages
        }


@pytest.mark.parametrize("page", [pytest.param(p, marks=_marks(p)) for p in RUNNABLE])
def test_the_page_runs_as_written(
    page: str, page_runs: dict[str, Future[tuple[str, str] | None]], request: pytest.FixtureRequest
) -> None:
    if _needs_render(page):
        request.getfixturevalue("offscreen_gl")  # skips, naming the packages, without GL
    failure = page_runs[page].result()
    if failure is not None:
        where, tail = failure
        pytest.fail(f"{where}\n{tail}", pytrace=False)
