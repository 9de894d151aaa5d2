"""Every error a user can cause: one clear line and exit 2 (CLI), or a ValueError/TypeError
that names the value (API). One table per side; each row is a case of the audit."""

from __future__ import annotations

import json
import re
import shutil
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch

from tips_gym import FeedbackSpace, TIPSWrapper, runs
from tips_gym.cli.main import main
from tips_gym.core.protocol import Control, NoFeedback

SMALL = {"n_exploration_steps": 60, "fdm_initial_updates": 20, "fdm_updates_per_episode": 5}


class Counting:
    """A feedback source that pushes every step and counts how often it was asked."""

    def __init__(self, k: int = 1, control: Any = Control.NONE) -> None:
        self.k, self.asked, self._control = k, 0, control

    def reset(self, obs: Any, info: dict[str, Any]) -> None:
        pass

    def __call__(self, obs: Any, action: Any, info: dict[str, Any]) -> np.ndarray:
        self.asked += 1
        return np.ones(self.k, dtype=np.int8)

    def control(self) -> Any:
        return self._control

    def close(self) -> None:
        pass


def cartpole(source: Any = None, space: FeedbackSpace | None = None, **kw: Any) -> TIPSWrapper:
    space = space or FeedbackSpace.from_indices([3], names=["tip"])
    return TIPSWrapper(
        gym.make("CartPole-v1"), source or Counting(), space, progress=False,
        **{"error_constant": 0.1, "seed": 0, **SMALL, **kw},
    )  # fmt: skip


# ----------------------------------------------------------------------------- the CLI


def copy_run(taught_run: Path, tmp_path: Path) -> Path:
    run = tmp_path / "run"
    shutil.copytree(taught_run, run)
    return run


def seed_zero(run: Path) -> None:
    config = json.loads((run / "config.json").read_text())
    (run / "config.json").write_text(json.dumps({**config, "seed": "zero"}))


def no_header(run: Path) -> None:
    path = run / "metrics.csv"
    path.write_text("".join(path.read_text().splitlines(keepends=True)[1:]))


def broken_module(run: Path) -> None:
    (run.parent / "broken_preset.py").write_text("raise RuntimeError('broken on purpose')\n")


def torchscript_beside(run: Path) -> None:
    torch.jit.save(torch.jit.script(torch.nn.Linear(4, 2)), str(run.parent / "module.pt"))


def study_protocol(run: Path) -> None:
    (run.parent / "sim.toml").write_text(
        'name = "sim"\ntasks = ["CartPole-v1"]\n[[conditions]]\nname = "a"\n'
        'method = "teleop-action"\nepisodes = 1\n'
    )


#: (case, prepares the run copy, argv with {run}, phrases its one line must hold)
CLI_CASES: list[tuple[str, Callable[[Path], None], list[str], list[str]]] = [
    ("evaluate --seed -1", lambda r: None, ["evaluate", "{run}", "--seed", "-1"], ["seed", "-1"]),
    ("bench --envs Nope-v0", lambda r: None, ["bench", "--envs", "Nope-v0"], ["Nope"]),
    ("bench --labels --envs Nope-v0", lambda r: None, ["bench", "--labels", "--envs", "Nope-v0"],
     ["Nope", "no preset", "CartPole-v1"]),
    ("bench --labels --tolerance -1", lambda r: None, ["bench", "--labels", "--tolerance", "-1"],
     ["--tolerance", ">= 0", "-1"]),
    ("bench --labels --seed -1", lambda r: None, ["bench", "--labels", "--seed", "-1"],
     ["seed", "-1"]),
    ("bench --labels --settings '[1]'", lambda r: None, ["bench", "--labels", "--settings", "[1]"],
     ["--settings must be a JSON object", "[1]"]),
    ("teach --seed 2**64", lambda r: None,
     ["teach", "CartPole-v1", "--teacher", "expert", "--seed", str(2**64), "--out", "{run}-new"],
     ["seed", str(2**64)]),
    ("config.json with seed 'zero'", seed_zero, ["teach", "--resume", "{run}"], ["seed", "'zero'"]),
    ("metrics.csv without its header (resume)", no_header, ["teach", "--resume", "{run}"],
     ["metrics.csv, line 1"]),
    ("metrics.csv without its header (replay)", no_header,
     ["replay", "{run}", "--out", "{run}-replay"], ["metrics.csv, line 1"]),
    ("evaluate a folder without a run", lambda r: (r / "checkpoint.pt").rename(r / "x"),
     ["evaluate", "{run}/demonstrations"], ["not a run folder"]),
    ("--preset whose function raises", lambda r: None,
     ["teach", "Pendulum-v1", "--preset", "custom_presets:raising", "--teacher", "expert",
      "--out", "{run}-new"], ["custom_presets:raising", "raised RuntimeError", "missing"]),
    ("--preset whose module fails on import", broken_module,
     ["evaluate", "{run}", "--preset", "broken_preset:settings"],
     ["importing broken_preset raised RuntimeError", "broken on purpose"]),
    ("--tensorboard onto a file", lambda r: None,
     ["teach", "CartPole-v1", "--teacher", "expert", "--out", "{run}-new", "--quiet",
      "--tensorboard", "{run}/config.json/tb"], ["--tensorboard", "is a file"]),
    ("a TorchScript file as the checkpoint", torchscript_beside,
     ["evaluate", "{run}/../module.pt"], ["TorchScript module", "torch.jit.load"]),
    ("reproduce --workers 0", lambda r: None, ["reproduce", "--quick", "--workers", "0"],
     ["workers", "0"]),
    ("study run --workers -5", study_protocol,
     ["study", "run", "{run}/../sim.toml", "--simulate", "2", "--workers", "-5", "--root",
      "{run}-new"], ["workers", "-5"]),
    ("teach --set batch_size=0", lambda r: None,
     ["teach", "CartPole-v1", "--teacher", "expert", "--set", "batch_size=0", "--out", "{run}-new"],
     ["batch_size must be an int >= 1, got 0"]),
    ("teach --set without =", lambda r: None,
     ["teach", "CartPole-v1", "--teacher", "expert", "--set", "batch_size", "--out", "{run}-new"],
     ["--set takes KEY=VALUE", "'batch_size'"]),
    ("teach --set an unknown setting", lambda r: None,
     ["teach", "CartPole-v1", "--teacher", "expert", "--set", "batch=8", "--out", "{run}-new"],
     ["unknown wrapper setting", "'batch'", "batch_size"]),
    ("teach --set a setting twice", lambda r: None,
     ["teach", "CartPole-v1", "--teacher", "expert", "--set", "batch_size=8", "--set",
      "batch_size=4", "--out", "{run}-new"], ["batch_size is given twice"]),
    ("teach --config of a file that is not JSON", lambda r: None,
     ["teach", "--config", "{run}/metrics.csv", "--out", "{run}-new"], ["not a readable JSON"]),
    ("teach --config of a folder without a run", lambda r: None,
     ["teach", "--config", "{run}/demonstrations", "--out", "{run}-new"],
     ["neither a run folder nor a run's config.json"]),
]  # fmt: skip


@pytest.mark.parametrize(
    ("case", "prepare", "argv", "phrases"), CLI_CASES, ids=[c[0] for c in CLI_CASES]
)
def test_each_user_error_on_the_command_line_is_one_line_and_exit_2(
    case: str,
    prepare: Callable[[Path], None],
    argv: list[str],
    phrases: list[str],
    taught_run: Path,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    monkeypatch.chdir(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))  # a module of one's own, as in the cwd
    run = copy_run(taught_run, tmp_path)
    prepare(run)
    assert main([a.format(run=run) for a in argv]) == 2
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("tips-gym: error: "), err
    assert all(p in lines[0] for p in phrases), lines
    assert "Traceback" not in err + out
    assert not (tmp_path / "bench-envs.json").exists() and not (tmp_path / "run-new").exists()
    assert not (tmp_path / "bench-labels.json").exists()
    assert not (tmp_path / "run-replay").exists() and not (tmp_path / "runs").exists()


def test_ctrl_c_during_model_learning_prints_how_to_resume(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    def interrupted(self: Any) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(TIPSWrapper, "learn_model", interrupted)
    run = tmp_path / "run"
    argv = ["teach", "CartPole-v1", "--teacher", "expert", "--out", str(run), "--quiet"]
    assert main(argv) == 130
    err = capsys.readouterr().err
    assert "during model learning" in err and f"tips-gym teach --resume {run}" in err
    assert (run / "config.json").exists()  # the run is there to resume


# ----------------------------------------------------------------------------- the API


def resume_seed_zero(taught_run: Path, tmp_path: Path) -> None:
    run = copy_run(taught_run, tmp_path)
    seed_zero(run)
    runs.resume(run, quiet=True)


def replay_no_header(taught_run: Path, tmp_path: Path) -> None:
    run = copy_run(taught_run, tmp_path)
    no_header(run)
    runs.replay(run, out=tmp_path / "replay", quiet=True)


def batch_ignored(taught_run: Path, tmp_path: Path) -> None:
    space = FeedbackSpace(["a", "b"], lambda obs: np.array([[obs[0, 0], obs[0, 2]]]))
    cartpole(Counting(2), space)


def control_text(taught_run: Path, tmp_path: Path) -> None:
    env = cartpole(Counting(control="end"))
    obs, _ = env.reset(seed=0)
    env.step(env.predict(obs)[0])


def other_coordinates(taught_run: Path, tmp_path: Path) -> None:
    space = FeedbackSpace(["tip", "cart"], lambda obs: np.asarray(obs)[:, [3, 0]])
    TIPSWrapper.load(
        taught_run / "checkpoint.pt", gym.make("CartPole-v1"), NoFeedback(2), space, progress=False
    )


def missing_key(taught_run: Path, tmp_path: Path) -> None:
    env = cartpole()
    state = env.state_dict()
    del state["policy"]
    env.load_state_dict(state)


def step_with_prediction(taught_run: Path, tmp_path: Path) -> None:
    env = TIPSWrapper(
        gym.make("Pendulum-v1"), Counting(1), FeedbackSpace.from_indices([2]), progress=False,
        **{"seed": 0, **SMALL},
    )  # fmt: skip
    obs, _ = env.reset(seed=0)
    env.step(env.predict(obs))


#: (case, the call, the exception, a pattern its message must match)
API_CASES: list[tuple[str, Callable[[Path, Path], Any], type[Exception], str]] = [
    ("seed=2**64 (teach)",
     lambda r, t: runs.teach("CartPole-v1", seed=2**64, out=t / "x", quiet=True),
     ValueError, str(2**64)),
    ("seed=2**64 (wrapper)", lambda r, t: cartpole(seed=2**64), ValueError, str(2**64)),
    ("a feedback space that ignores the batch", batch_ignored, ValueError,
     r"batch of two.*\(2, 2\)"),
    ("control() returns a string", control_text, TypeError, "'end'"),
    ("config.json with seed 'zero'", resume_seed_zero, ValueError, "'zero'"),
    ("another number of coordinates", other_coordinates, ValueError, r"\['tip', 'cart'\]"),
    ("load_state_dict without a key", missing_key, ValueError, "'policy'"),
    ("error_constant='0.1'", lambda r, t: cartpole(error_constant="0.1"), ValueError, "'0.1'"),
    ("metrics.csv without its header", replay_no_header, ValueError, "line 1"),
    ("evaluate with seed -1", lambda r, t: runs.evaluate(r, episodes=1, seed=-1), ValueError, "-1"),
    ("step() given predict()'s pair (Box)", step_with_prediction, TypeError,
     r"tuple \(ndarray, NoneType\).*env\.predict\(obs\)\[0\]"),
]  # fmt: skip


@pytest.mark.parametrize(
    ("case", "call", "error", "pattern"), API_CASES, ids=[c[0] for c in API_CASES]
)
def test_each_user_error_in_the_api_raises_naming_the_value(
    case: str,
    call: Callable[[Path, Path], Any],
    error: type[Exception],
    pattern: str,
    taught_run: Path,
    tmp_path: Path,
) -> None:
    with pytest.raises(error, match=pattern):
        call(taught_run, tmp_path)
    assert not (tmp_path / "x").exists() and not (tmp_path / "replay").exists()


# ----------------------------------------------------------------------------- silent results


def test_an_action_outside_the_space_is_refused_before_the_source_is_asked() -> None:
    source = Counting()
    env = cartpole(source)
    obs, _ = env.reset(seed=0)
    with pytest.raises(ValueError, match=r"action 5 is not in the env's Discrete\(2\)"):
        env.step(5)
    assert source.asked == 0


def test_nan_desired_coordinates_are_skipped_counted_and_warned_not_demonstrated() -> None:
    calls = {"n": 0}

    def tip(obs: np.ndarray) -> np.ndarray:
        calls["n"] += 1  # finite while the wrapper checks the map, NaN afterwards
        out = np.asarray(obs, dtype=np.float64)[:, 3:4]
        return out if calls["n"] <= 2 else np.full_like(out, np.nan)

    env = cartpole(space=FeedbackSpace(["tip"], tip))
    obs, _ = env.reset(seed=0)
    substituted, steps, done = [], 0, False
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        while not done:
            obs, _, terminated, truncated, info = env.step(env.predict(obs)[0])
            substituted.append(info["tips"]["substituted"])
            steps += 1
            done = terminated or truncated
    assert not any(substituted)  # no action chosen for a NaN goal
    assert len(env.demonstrations) == 0
    assert env.last_episode["skipped_nonfinite"] == steps
    assert any(re.search("NaN or inf", str(w.message)) for w in caught)


@pytest.mark.simulator
def test_stepping_a_closed_robot_task_says_it_was_closed() -> None:
    env = gym.make("TIPS/IiwaFishing-v0")
    env.reset(seed=0)
    env.close()
    with pytest.raises(gym.error.ClosedEnvironmentError, match="closed"):
        env.unwrapped.step(np.zeros(env.action_space.shape))
