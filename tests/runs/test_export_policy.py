"""A run's policy exported as TorchScript and ONNX gives the actions ``predict`` gives."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from custom_presets import pendulum_run  # noqa: F401  (a fixture)

from tips_gym import runs
from tips_gym.cli.main import main

# torch 2.9+ calls torch.jit.load deprecated; TorchScript files still load
pytestmark = pytest.mark.filterwarnings("ignore:`torch.jit.load` is deprecated")


def observations(wrapper: object, n: int = 64) -> np.ndarray:
    """``n`` observations from the wrapper's space, including far outside the data."""
    space = wrapper.observation_space  # type: ignore[attr-defined]
    rng = np.random.default_rng(0)
    low = np.where(np.isfinite(space.low), space.low, -5.0)
    high = np.where(np.isfinite(space.high), space.high, 5.0)
    return rng.uniform(low, high, size=(n, *space.shape)).astype(np.float32)


def expected(run: Path, obs: np.ndarray) -> np.ndarray:
    wrapper, _ = runs.load_run(run)
    try:
        return np.stack([np.asarray(wrapper.predict(o)[0]) for o in obs])
    finally:
        wrapper.close()


@pytest.mark.parametrize("fixture", ["taught_run", "pendulum_run"])
def test_torchscript_policy_gives_predicts_actions(
    fixture: str, request: pytest.FixtureRequest, tmp_path: Path
) -> None:
    run = request.getfixturevalue(fixture)
    path = runs.export_policy(run, tmp_path / "policy.pt")
    module = torch.jit.load(str(path))  # no tips_gym needed to run it
    wrapper, _ = runs.load_run(run)
    obs = observations(wrapper)
    wrapper.close()
    got = module(torch.as_tensor(obs)).numpy()
    want = expected(run, obs)
    assert got.shape == want.shape
    np.testing.assert_allclose(got, want, atol=1e-6, rtol=0)
    if fixture == "taught_run":
        assert got.dtype == np.int64 and set(np.unique(got)) <= {0, 1}
    else:
        assert np.abs(got).max() <= 2.0 and np.ptp(got) > 0  # scaled to the bounds, not tanh


@pytest.mark.parametrize("fixture", ["taught_run", "pendulum_run"])
def test_onnx_policy_gives_predicts_actions_in_onnx_runtime(
    fixture: str, request: pytest.FixtureRequest, tmp_path: Path
) -> None:
    ort = pytest.importorskip("onnxruntime", reason="ONNX Runtime: pip install 'tips_gym[export]'")
    pytest.importorskip("onnx", reason="the onnx package: pip install 'tips_gym[export]'")
    run = request.getfixturevalue(fixture)
    path = runs.export_policy(run, tmp_path / "policy.onnx")
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    wrapper, _ = runs.load_run(run)
    obs = observations(wrapper)
    wrapper.close()
    (got,) = session.run(["action"], {"observation": obs})
    np.testing.assert_allclose(got, expected(run, obs), atol=1e-6, rtol=0)
    (one,) = session.run(["action"], {"observation": obs[:1]})  # the batch axis is dynamic
    assert one.shape[0] == 1


def test_export_policy_refuses_an_unknown_suffix(taught_run: Path, tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"\.pt \(TorchScript\) or \.onnx"):
        runs.export_policy(taught_run, tmp_path / "policy.zip")
    assert not (tmp_path / "policy.zip").exists()


def test_cli_export_policy_writes_torchscript(
    taught_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "cartpole.pt"
    assert main(["export", str(taught_run), "--policy", str(out)]) == 0
    assert "TorchScript" in capsys.readouterr().out
    module = torch.jit.load(str(out))
    assert module(torch.zeros(2, 4)).shape == (2,)


def test_cli_export_needs_a_target(taught_run: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(["export", str(taught_run)])
    assert exit_info.value.code == 2
    assert "--minari" in capsys.readouterr().err


def test_export_keeps_an_existing_file_unless_forced(taught_run: Path, tmp_path: Path) -> None:
    out = tmp_path / "policy.pt"
    out.write_bytes(b"a file of the user's")
    with pytest.raises(ValueError, match=r"exists and is kept.*--force"):
        runs.export_policy(taught_run, out)
    assert out.read_bytes() == b"a file of the user's"
    runs.export_policy(taught_run, out, force=True)
    assert torch.jit.load(str(out))(torch.zeros(1, 4)).shape == (1,)
    assert [p.name for p in tmp_path.iterdir()] == ["policy.pt"]  # no temporary file left
