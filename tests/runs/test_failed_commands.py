"""A command that fails leaves every folder it was given byte for byte as it found it.

Each case breaks a copy of a finished run (or gives a folder that is no run), runs the
command, and checks: exit status 2, one line naming the problem, and the same bytes in
every file (hashed) and the same folders afterwards.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from collections.abc import Callable
from pathlib import Path

import pytest
import torch

from tips_gym.cli.main import main


def snapshot(folder: Path) -> dict[str, str]:
    """Every file's SHA-256 and every folder, by path relative to ``folder``."""
    out = {}
    for path in sorted(folder.rglob("*")):
        key = str(path.relative_to(folder))
        out[key] = hashlib.sha256(path.read_bytes()).hexdigest() if path.is_file() else "dir"
    return out


def flip_middle(path: Path) -> None:
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))


def truncate(path: Path) -> None:
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])


class Payload:
    def __reduce__(self) -> tuple[object, ...]:
        return (os.system, ("touch PWNED",))


def edit_config(**entries: object) -> Callable[[Path], None]:
    def edit(run: Path) -> None:
        config = json.loads((run / "config.json").read_text())
        config.update(entries)
        (run / "config.json").write_text(json.dumps(config))

    return edit


def drop_header(path: Path) -> None:
    path.write_text("".join(path.read_text().splitlines(keepends=True)[1:]))


RESUME = ["teach", "--resume", "{run}", "--quiet"]
REPLAY = ["replay", "{run}", "--out", "{other}", "--quiet"]

#: (case, how the run is broken, the command, a phrase its one line must hold)
CASES: list[tuple[str, Callable[[Path], None], list[str], str]] = [
    ("corrupted checkpoint", lambda r: flip_middle(r / "checkpoint.pt"), RESUME, "checkpoint"),
    ("truncated checkpoint", lambda r: truncate(r / "checkpoint.pt"), RESUME, "truncated"),
    ("empty checkpoint", lambda r: (r / "checkpoint.pt").write_bytes(b""), RESUME, "empty"),
    ("foreign checkpoint", lambda r: torch.save({"a": 1}, r / "checkpoint.pt"), RESUME,
     "not a tips_gym checkpoint"),
    ("unsafe checkpoint", lambda r: torch.save({"x": Payload()}, r / "checkpoint.pt"), RESUME,
     "never holds"),
    ("fewer episodes than done", lambda r: None, [*RESUME, "--episodes", "1"], "at least 2"),
    ("no checkpoint, 2 rows", lambda r: (r / "checkpoint.pt").unlink(), RESUME, "lost"),
    ("no metrics.csv", lambda r: (r / "metrics.csv").unlink(), RESUME, "no metrics.csv"),
    ("no feedback log", lambda r: (r / "feedback.jsonl").unlink(), RESUME, "no feedback.jsonl"),
    ("metrics without header", lambda r: drop_header(r / "metrics.csv"), RESUME, "line 1"),
    ("torn row of a checkpointed episode",
     lambda r: (r / "metrics.csv").write_bytes((r / "metrics.csv").read_bytes()[:-10]), RESUME,
     "row"),
    ("seed 'zero' in config.json", edit_config(seed="zero"), RESUME, "'zero'"),
    ("feedback log of version 2",
     lambda r: (r / "feedback.jsonl").write_text(
         (r / "feedback.jsonl").read_text().replace('"version": 1', '"version": 2', 1)),
     REPLAY, "version 2"),
    ("log names that differ",
     lambda r: (r / "feedback.jsonl").write_text(
         (r / "feedback.jsonl").read_text().replace("pole_tip_velocity", "tip", 1)),
     REPLAY, "line 1"),
    ("evaluate with a negative seed", lambda r: None, ["evaluate", "{run}", "--seed", "-1"],
     "seed"),
    ("teach into a folder of other files", lambda r: None,
     ["teach", "CartPole-v1", "--teacher", "expert", "--out", "{other}", "--quiet"],
     "not empty"),
    ("export onto the run's checkpoint", lambda r: None,
     ["export", "{run}", "--policy", "{run}/checkpoint.pt"], "never writes into a run folder"),
    ("export --force onto the run's checkpoint", lambda r: None,
     ["export", "{run}", "--policy", "{run}/checkpoint.pt", "--force"],
     "never writes into a run folder"),
    ("export into the run's demonstrations", lambda r: None,
     ["export", "{run}", "--policy", "{run}/demonstrations/policy.pt"], "inside"),
    ("export onto an existing file", lambda r: (r.parent / "other" / "mine.pt").write_text("x"),
     ["export", "{run}", "--policy", "{other}/mine.pt"], "--force"),
    ("export --policy with a bad --minari id", lambda r: None,
     ["export", "{run}", "--policy", "{other}/policy.pt", "--minari", "no version"],
     "not a Minari dataset id"),
    ("a TorchScript module as the checkpoint",
     lambda r: torch.jit.save(torch.jit.script(torch.nn.Linear(4, 2)), str(r / "checkpoint.pt")),
     RESUME, "TorchScript module"),
]  # fmt: skip


@pytest.mark.parametrize(("case", "breaks", "argv", "phrase"), CASES, ids=[c[0] for c in CASES])
def test_a_failing_command_changes_no_byte(
    case: str,
    breaks: Callable[[Path], None],
    argv: list[str],
    phrase: str,
    taught_run: Path,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    monkeypatch.chdir(tmp_path)
    run = tmp_path / "run"
    shutil.copytree(taught_run, run)
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("not a run")
    breaks(run)
    before = snapshot(tmp_path)
    code = main([a.format(run=run, other=other) for a in argv])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2, err
    assert len(err) == 1 and phrase in err[0], err
    assert "weights_only" not in err[0]
    assert snapshot(tmp_path) == before  # nothing written, nothing left (the lock file neither)


@pytest.mark.parametrize(
    ("folder", "argv", "phrase"),
    [
        ("empty", ["teach", "--resume", "{f}"], "not a run folder"),
        ("foreign", ["teach", "--resume", "{f}"], "not a run folder"),
        ("foreign", ["evaluate", "{f}"], "not a run folder"),
        ("empty", ["evaluate", "{f}"], "not a run folder"),
        ("cwd", ["teach", "CartPole-v1", "--teacher", "expert", "--out", ""], "empty path"),
        ("foreign", ["teach", "CartPole-v1", "--teacher", "expert", "--out", "{f}"], "not empty"),
    ],
)
def test_folders_that_are_not_runs_are_refused_and_left_alone(
    folder: str,
    argv: list[str],
    phrase: str,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    path = tmp_path / folder
    path.mkdir()
    if folder != "empty":
        (path / "notes.txt").write_text("hello")
    monkeypatch.chdir(path)
    before = snapshot(tmp_path)
    assert main([a.format(f=path) for a in argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and phrase in err[0], err
    assert snapshot(tmp_path) == before


def test_resume_repairs_an_interrupted_save_and_says_what_it_repaired(
    taught_run: Path, tmp_path: Path
) -> None:
    from tips_gym import runs

    run = tmp_path / "run"
    shutil.copytree(taught_run, run)
    # as if killed while saving episode 2: its row (torn) and half its log lines are on disk
    with (run / "metrics.csv").open("a", newline="") as handle:
        handle.write("2,500,1,5")
    with (run / "feedback.jsonl").open("a") as handle:
        handle.write('{"episode": 2, "step": 0, "h": [1]}\n{"episode": 2, "st')
    said: list[str] = []
    runs.resume(run, quiet=True, echo=said.append)
    repairs = [line for line in said if line.startswith("repaired")]
    assert any("torn last line of metrics.csv" in line and "2,500,1,5" in line for line in repairs)
    assert any("unfinished episode from feedback.jsonl" in line for line in repairs), said
    assert (run / "metrics.csv").read_bytes() == (taught_run / "metrics.csv").read_bytes()
    assert (run / "feedback.jsonl").read_bytes() == (taught_run / "feedback.jsonl").read_bytes()


def test_a_failed_replay_does_not_block_its_rerun(
    taught_run: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from tips_gym import runs
    from tips_gym.runs import episode_end

    out = tmp_path / "replay"
    real = episode_end.save_checkpoint

    def fail_second(path: Path, content: object) -> Path:
        if (out / "checkpoint.pt").exists():
            raise OSError(28, "No space left on device", str(path))
        return real(path, content)  # type: ignore[arg-type]

    monkeypatch.setattr(episode_end, "save_checkpoint", fail_second)
    with pytest.raises(OSError, match="--resume") as failure:
        runs.replay(taught_run, out=out, quiet=True)
    assert "checkpoint.pt" in str(failure.value) and "No space left" in str(failure.value)
    monkeypatch.undo()
    replayed, differences = runs.replay(taught_run, out=out, quiet=True)  # not blocked
    assert replayed == out and differences == []
