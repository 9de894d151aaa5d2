"""An episode's files written beside the next episode: the same files, nothing lost."""

from __future__ import annotations

import csv
import json
import threading
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from tips_gym import runs
from tips_gym.core.checkpoint import load_checkpoint
from tips_gym.core.worker import Lane
from tips_gym.data.demonstrations import read_episodes
from tips_gym.runs import episode_end

OVERRIDES = {"n_exploration_steps": 200, "fdm_initial_updates": 100}


def _rows(run: Path) -> list[dict[str, str]]:
    with (run / runs.METRICS_FILE).open(newline="") as handle:
        return [{k: v for k, v in r.items() if k != "seconds"} for r in csv.DictReader(handle)]


def _leaves(state: Any, prefix: str = "") -> dict[str, Any]:
    if isinstance(state, dict):
        return {
            k: v
            for key, value in state.items()
            for k, v in _leaves(value, f"{prefix}/{key}").items()
        }
    if isinstance(state, list | tuple):
        return {
            k: v
            for i, value in enumerate(state)
            for k, v in _leaves(value, f"{prefix}/{i}").items()
        }
    return {prefix: state}


def _teach(run: Path, monkeypatch: pytest.MonkeyPatch, *, overlap: bool) -> list[str]:
    """Teach 3 episodes; the threads the checkpoints were written in."""
    threads: list[str] = []
    save = episode_end.save_checkpoint

    def spy(path: Any, payload: Any) -> Any:
        threads.append(threading.current_thread().name)
        return save(path, payload)

    with monkeypatch.context() as patch:
        patch.setattr(episode_end, "save_checkpoint", spy)
        if not overlap:
            real = Lane.__init__

            def inline(self: Lane, name: str, *, overlap: bool = True, threads: Any = 1) -> None:
                real(self, name, overlap=False, threads=threads)

            patch.setattr(Lane, "__init__", inline)
        runs.teach("CartPole-v1", episodes=3, seed=4, out=run, quiet=True, overrides=OVERRIDES)
    return threads


def test_a_run_writes_the_same_files_with_its_writes_beside_the_next_episode(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    beside = _teach(tmp_path / "beside", monkeypatch, overlap=True)
    inline = _teach(tmp_path / "inline", monkeypatch, overlap=False)
    assert len(beside) == 3 and all(name.startswith("tips-writer") for name in beside)
    assert set(inline) == {threading.main_thread().name}
    a, b = tmp_path / "beside", tmp_path / "inline"
    assert _rows(a) == _rows(b) and len(_rows(a)) == 3
    assert (a / runs.LOG).read_text() == (b / runs.LOG).read_text()
    for x, y in zip(read_episodes(a), read_episodes(b), strict=True):
        assert x.keys() == y.keys()
        for key in x:
            np.testing.assert_array_equal(x[key], y[key])
    left, right = (
        _leaves(load_checkpoint(a / runs.CHECKPOINT)),
        _leaves(load_checkpoint(b / runs.CHECKPOINT)),
    )
    assert left.keys() == right.keys()
    for key, value in left.items():
        if isinstance(value, torch.Tensor):
            assert torch.equal(value, right[key]), key
        elif isinstance(value, np.ndarray):
            assert np.array_equal(value, right[key]), key
        elif key != "/run/created":
            assert value == right[key] or (value != value and right[key] != right[key]), key


class Interrupt:
    """Ctrl-C in the middle of the second episode."""

    def on_step(self, wrapper: Any, episode: int, step: int, tips: Any) -> None:
        if episode == 1 and step == 5:
            raise KeyboardInterrupt


def test_ctrl_c_in_the_next_episode_keeps_the_last_finished_one(tmp_path: Path) -> None:
    run = tmp_path / "run"
    with pytest.raises(KeyboardInterrupt):
        runs.teach(
            "CartPole-v1", episodes=3, seed=4, out=run, quiet=True, overrides=OVERRIDES,
            callbacks=[Interrupt()],
        )  # fmt: skip
    assert [r["episode"] for r in _rows(run)] == ["0"]
    assert int(load_checkpoint(run / runs.CHECKPOINT)["counters"]["episodes"]) == 1
    assert len(read_episodes(run)) == 1
    runs.resume(run, quiet=True)
    assert [r["episode"] for r in _rows(run)] == ["0", "1", "2"]


def test_a_run_made_before_the_spread_setting_existed_still_replays(tmp_path: Path) -> None:
    run = runs.teach(
        "CartPole-v1", episodes=1, seed=4, out=tmp_path / "run", quiet=True, overrides=OVERRIDES
    )
    config = json.loads((run / "config.json").read_text())
    del config["wrapper"]["fdm_updates_per_step"]  # as the run folders made before it
    (run / "config.json").write_text(json.dumps(config))
    _, differences = runs.replay(run, out=tmp_path / "replay", quiet=True)
    assert differences == []
