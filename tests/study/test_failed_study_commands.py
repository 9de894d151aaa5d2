"""A ``study run`` that is refused leaves every study folder byte for byte as it was.

A short study of two simulated participants is made once; each case copies it, runs the
real command, and checks: exit status 2, one line naming the problem, and the same bytes
in every file (assignments and protocol copy included) and no folder added.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from tips_gym.cli.main import main
from tips_gym.study import session

PROTOCOL = """
name = "sim"
tasks = ["CartPole-v1"]

[evaluation]
episodes = 1

[[conditions]]
name = "tips"
method = "tips"
episodes = 1
overrides = { n_exploration_steps = 60, fdm_initial_updates = 20, fdm_updates_per_episode = 5 }

[[conditions]]
name = "teleop"
method = "teleop-action"
episodes = 1
"""


def snapshot(folder: Path) -> dict[str, str]:
    """Every file's SHA-256 and every folder, by path relative to ``folder``."""
    out = {}
    for path in sorted(folder.rglob("*")):
        key = str(path.relative_to(folder))
        out[key] = hashlib.sha256(path.read_bytes()).hexdigest() if path.is_file() else "dir"
    return out


@pytest.fixture(scope="module")
def study(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """``<tmp>/studies/sim`` with S01 and S02 done, and its protocol at ``<tmp>/sim.toml``."""
    base = tmp_path_factory.mktemp("study")
    (base / "sim.toml").write_text(PROTOCOL)
    session.simulate(base / "sim.toml", 2, root=base / "studies", echo=lambda line: None)
    yield base


def bad_value(text: str) -> str:
    """The protocol with an out-of-range override on its second condition."""
    return text.replace('method = "teleop-action"', 'method = "dcoach"\noverrides = '
                        "{ error_constant = -1.0 }")  # fmt: skip


def trailing_newline(text: str) -> str:
    return text.replace('name = "sim"', 'name = "sim\\n"', 1)


def negative_steps(text: str) -> str:
    return text.replace("n_exploration_steps = 60", "n_exploration_steps = -5")


def longer_evaluation(text: str) -> str:
    return text.replace("[evaluation]\nepisodes = 1", "[evaluation]\nepisodes = 2")


RUN = ["study", "run", "{protocol}", "--root", "{root}", "--quiet"]

#: (case, the protocol file's text from the study's, extra argv, a phrase its line holds)
CASES = [
    ("a mistyped participant resumed", None, ["--participant", "P05", "--resume"], "no session"),
    ("--simulate 3 without --resume on S01-S02", None, ["--simulate", "3"], "S01 already has"),
    ("--workers 0", None, ["--simulate", "3", "--resume", "--workers", "0"], "workers"),
    ("--workers -5", None, ["--simulate", "3", "--resume", "--workers", "-5"], "workers"),
    ("a participant ID with a newline", None, ["--participant", "P01\n"], "never a name"),
    ("a study name with a newline", trailing_newline, ["--participant", "P05"], "name must"),
    ("n_exploration_steps -5", negative_steps, ["--participant", "P05"], "n_exploration_steps"),
    ("another protocol", longer_evaluation, ["--simulate", "3", "--resume"], "another protocol"),
    ("error_constant -1 on the second condition", bad_value, ["--simulate", "3", "--resume"],
     "conditions[1].overrides: error_constant"),
    ("a resume on a new root", None, ["--participant", "P05", "--resume", "--root", "{new}"],
     "no session"),
]  # fmt: skip


@pytest.mark.parametrize(("case", "edit", "extra", "phrase"), CASES, ids=[c[0] for c in CASES])
def test_a_refused_study_run_changes_no_byte(
    case: str,
    edit: object,
    extra: list[str],
    phrase: str,
    study: Path,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    shutil.copytree(study, tmp_path / "copy")
    base = tmp_path / "copy"
    protocol = base / "sim.toml"
    if callable(edit):
        protocol.write_text(edit(protocol.read_text()))
    monkeypatch.chdir(base)
    before = snapshot(tmp_path)
    names = {"protocol": protocol, "root": base / "studies", "new": tmp_path / "new"}
    argv = [a.format(**names) for a in RUN]
    if "--root" in extra:  # the case's own root replaces the study's
        at = argv.index("--root")
        del argv[at : at + 2]
    code = main([*argv, *(a.format(**names) for a in extra)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2, err
    assert len(err) == 1 and err[0].startswith("tips-gym: error: ") and phrase in err[0], err
    assert snapshot(tmp_path) == before


def test_assignments_made_at_once_by_two_processes_all_succeed(tmp_path: Path) -> None:
    (tmp_path / "sim.toml").write_text(PROTOCOL)
    script = (
        "import sys\n"
        "from tips_gym.study import protocol, session\n"
        "p = protocol.load(sys.argv[1])\n"
        "for i in range(25):\n"
        "    session.assign(p, sys.argv[2], f'{sys.argv[3]}{i:02d}')\n"
    )
    root = tmp_path / "studies"
    workers = [
        subprocess.Popen(
            [sys.executable, "-c", script, str(tmp_path / "sim.toml"), str(root), prefix],
            stderr=subprocess.PIPE,
            text=True,
        )
        for prefix in ("A", "B")
    ]
    errors = [w.communicate(timeout=120)[1] for w in workers]
    assert [w.returncode for w in workers] == [0, 0], errors
    known = json.loads((root / "sim" / session.ASSIGNMENTS).read_text())["participants"]
    assert len(known) == 50
    assert sorted(r["index"] for r in known.values()) == list(range(50))


def tear_last_line(path: Path) -> None:
    path.write_bytes(path.read_bytes()[:-3])


#: (case, how S01's first block is damaged, the phrase of the refusal)
DAMAGES = [
    ("evaluation.json deleted", lambda b: (b / "evaluation.json").unlink(), "evaluation.json"),
    ("metrics.csv deleted", lambda b: (b / "metrics.csv").unlink(), "metrics.csv is missing"),
    ("feedback.jsonl deleted", lambda b: (b / "feedback.jsonl").unlink(), "feedback.jsonl is"),
    ("the run folder deleted", shutil.rmtree, "run folder"),
    ("feedback.jsonl's last line torn", lambda b: tear_last_line(b / "feedback.jsonl"),
     "feedback.jsonl"),
    ("metrics.csv's last line torn", lambda b: tear_last_line(b / "metrics.csv"),
     "metrics.csv, line 2"),
]  # fmt: skip


@pytest.mark.parametrize(("case", "damage", "phrase"), DAMAGES, ids=[d[0] for d in DAMAGES])
def test_study_report_refuses_a_done_block_whose_files_are_not_whole(
    case: str,
    damage: object,
    phrase: str,
    study: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    shutil.copytree(study / "studies" / "sim", tmp_path / "sim")
    assert main(["study", "report", str(tmp_path / "sim")]) == 0  # whole, it reports
    assert "0 incomplete" in capsys.readouterr().out
    s01 = tmp_path / "sim" / "S01"
    first = json.loads((s01 / session.PARTICIPANT).read_text())["blocks"][0]
    assert callable(damage)
    damage(s01 / first["path"])
    assert main(["study", "report", str(tmp_path / "sim")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and phrase in err[0], err
