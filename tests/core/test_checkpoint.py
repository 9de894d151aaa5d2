from __future__ import annotations

import os
import stat
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch

from tips_gym import FeedbackSpace, TIPSWrapper, presets
from tips_gym.core.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from tips_gym.feedback import NoFeedback

# ----------------------------------------------------------------------------- files


def sample_content() -> dict[str, Any]:
    rng = np.random.default_rng(123)
    rng.random(7)  # move the state away from the seed
    return {
        "tensor": torch.arange(12, dtype=torch.float32).reshape(3, 4),
        "nested": {
            "array": np.arange(6, dtype=np.int16).reshape(2, 3),
            "deeper": {"floats": np.linspace(0.0, 1.0, 5), "empty": np.zeros((0, 3))},
            "list": [1, 2.5, "three", [np.float32(4.0), np.int64(5)]],
        },
        "rng": rng.bit_generator.state,
        "int": 42,
        "negative": -7,
        "huge": 2**100 + 1,
        "float": 0.125,
        "string": "CartPole-v1",
        "flag": True,
        "none": None,
        "tuple": (1, 2),
    }


def test_round_trip_keeps_every_kind_of_value(tmp_path: Path) -> None:
    content = sample_content()
    path = save_checkpoint(tmp_path / "sub" / "ck.pt", content)
    assert path == tmp_path / "sub" / "ck.pt"
    back = load_checkpoint(path)

    assert set(back) == set(content)
    assert torch.equal(back["tensor"], content["tensor"])
    array = back["nested"]["array"]
    assert isinstance(array, torch.Tensor)
    assert array.dtype == torch.int16
    assert array.tolist() == content["nested"]["array"].tolist()
    floats = back["nested"]["deeper"]["floats"]
    assert isinstance(floats, torch.Tensor)
    assert floats.dtype == torch.float64
    np.testing.assert_array_equal(floats.numpy(), content["nested"]["deeper"]["floats"])
    assert tuple(back["nested"]["deeper"]["empty"].shape) == (0, 3)
    assert back["nested"]["list"] == [1, 2.5, "three", [4.0, 5]]
    assert back["rng"] == content["rng"]
    assert back["rng"]["state"]["state"] > 2**64  # a PCG64 state is a 128-bit int
    assert back["huge"] == 2**100 + 1
    assert back["int"] == 42
    assert back["negative"] == -7
    assert back["float"] == 0.125
    assert back["string"] == "CartPole-v1"
    assert back["flag"] is True
    assert back["none"] is None
    assert back["tuple"] == [1, 2]


def test_restored_rng_state_continues_the_same_stream(tmp_path: Path) -> None:
    rng = np.random.default_rng(5)
    rng.random(3)
    save_checkpoint(tmp_path / "ck.pt", {"rng": rng.bit_generator.state})
    expected = rng.random(4)
    other = np.random.default_rng(0)
    other.bit_generator.state = load_checkpoint(tmp_path / "ck.pt")["rng"]
    np.testing.assert_array_equal(other.random(4), expected)


def test_file_loads_with_torch_weights_only(tmp_path: Path) -> None:
    path = save_checkpoint(tmp_path / "ck.pt", sample_content())
    payload = torch.load(path, weights_only=True)
    assert payload["format"] == "tips_gym.checkpoint"
    assert isinstance(payload["digest"], str) and len(payload["digest"]) == 64
    assert torch.equal(payload["content"]["tensor"], sample_content()["tensor"])


def test_saving_again_replaces_the_content(tmp_path: Path) -> None:
    save_checkpoint(tmp_path / "ck.pt", {"episode": 1})
    save_checkpoint(tmp_path / "ck.pt", {"episode": 2})
    assert load_checkpoint(tmp_path / "ck.pt") == {"episode": 2}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ck.pt"]


def big_checkpoint(tmp_path: Path) -> tuple[Path, torch.Tensor]:
    tensor = torch.arange(10_000, dtype=torch.float32)
    path = save_checkpoint(tmp_path / "ck.pt", {"weights": tensor, "note": "x"})
    return path, tensor


def assert_names_file(exc: pytest.ExceptionInfo[CheckpointError], path: Path) -> None:
    assert isinstance(exc.value, ValueError)
    assert str(path) in str(exc.value)


def test_truncated_file_raises_checkpoint_error(tmp_path: Path) -> None:
    path, _ = big_checkpoint(tmp_path)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError) as exc:
        load_checkpoint(path)
    assert_names_file(exc, path)


def test_flipped_byte_is_caught_by_the_digest(tmp_path: Path) -> None:
    path, tensor = big_checkpoint(tmp_path)
    data = bytearray(path.read_bytes())
    start = data.find(tensor.numpy().tobytes())
    assert start > 0  # the tensor is stored uncompressed
    middle = start + tensor.numel() * 4 // 2
    assert abs(middle - len(data) // 2) < len(data) // 4  # in the middle of the file
    data[middle] ^= 0xFF
    path.write_bytes(bytes(data))

    # The zip layer does not notice: torch reads the changed value.
    payload = torch.load(path, weights_only=True)
    assert not torch.equal(payload["content"]["weights"], tensor)

    with pytest.raises(CheckpointError, match="digest") as exc:
        load_checkpoint(path)
    assert_names_file(exc, path)


def test_random_bytes_raise_checkpoint_error(tmp_path: Path) -> None:
    path = tmp_path / "noise.pt"
    path.write_bytes(np.random.default_rng(0).bytes(4096))
    with pytest.raises(CheckpointError) as exc:
        load_checkpoint(path)
    assert_names_file(exc, path)


def test_other_torch_file_is_not_a_checkpoint(tmp_path: Path) -> None:
    path = tmp_path / "weights.pt"
    torch.save({"layer": torch.zeros(3)}, path)
    with pytest.raises(CheckpointError, match="not a tips_gym checkpoint") as exc:
        load_checkpoint(path)
    assert_names_file(exc, path)


def test_other_format_version_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "future.pt"
    torch.save({"format": "tips_gym.checkpoint", "version": 99, "digest": "", "content": {}}, path)
    with pytest.raises(CheckpointError, match="version 99") as exc:
        load_checkpoint(path)
    assert_names_file(exc, path)


class _Payload:
    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self) -> tuple[Any, ...]:
        return (Path.touch, (self.marker,))


def test_pickled_code_is_not_executed(tmp_path: Path) -> None:
    marker = tmp_path / "executed"
    path = tmp_path / "evil.pt"
    torch.save({"format": "tips_gym.checkpoint", "payload": _Payload(marker)}, path)
    with pytest.raises(CheckpointError) as exc:
        load_checkpoint(path)
    assert_names_file(exc, path)
    assert not marker.exists()


def test_content_that_is_not_a_dict_raises_checkpoint_error(tmp_path: Path) -> None:
    from tips_gym.core import checkpoint

    path = tmp_path / "list.pt"
    content = [1, 2, 3]
    payload = {"format": checkpoint.FORMAT, "version": checkpoint.VERSION}
    torch.save({**payload, "digest": checkpoint._digest(content), "content": content}, path)
    with pytest.raises(CheckpointError) as exc:
        load_checkpoint(path)
    assert_names_file(exc, path)


def test_missing_file_raises_checkpoint_error(tmp_path: Path) -> None:
    path = tmp_path / "nowhere" / "ck.pt"
    with pytest.raises(CheckpointError) as exc:
        load_checkpoint(path)
    assert_names_file(exc, path)


def test_interrupted_write_keeps_the_old_checkpoint(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = save_checkpoint(tmp_path / "ck.pt", {"episode": 1, "w": torch.ones(3)})

    def crash(src: Any, dst: Any) -> None:
        raise OSError("power cut")

    monkeypatch.setattr(os, "replace", crash)
    with pytest.raises(OSError, match="power cut"):
        save_checkpoint(path, {"episode": 2, "w": torch.zeros(3)})
    monkeypatch.undo()

    back = load_checkpoint(path)
    assert back["episode"] == 1
    assert torch.equal(back["w"], torch.ones(3))
    assert [p.name for p in tmp_path.iterdir()] == ["ck.pt"]  # no temp file left


# ----------------------------------------------------------------------------- wrapper


class Scripted:
    """Deterministic feedback: every third step, push the pole tip velocity toward zero."""

    def __init__(self) -> None:
        self.t = 0

    def reset(self, obs: Any, info: dict[str, Any]) -> None:
        self.t = 0

    def __call__(self, obs: Any, action: Any, info: dict[str, Any]) -> np.ndarray:
        self.t += 1
        if self.t % 3:
            return np.zeros(1, dtype=np.int8)
        tip = presets.get("CartPole-v1").space()(np.asarray(obs)[None])[0, 0]
        return np.array([-1 if tip > 0 else 1], dtype=np.int8)

    def close(self) -> None:
        pass


SMALL = {"n_exploration_steps": 100, "fdm_initial_updates": 20, "progress": False, "seed": 0}


def cartpole(max_steps: int = 60) -> gym.Env[Any, Any]:
    return gym.make("CartPole-v1", max_episode_steps=max_steps)


def make_wrapper(env: gym.Env[Any, Any] | None = None) -> TIPSWrapper:
    space = presets.get("CartPole-v1").space()
    return TIPSWrapper(env or cartpole(), Scripted(), space, **{"error_constant": 0.1, **SMALL})


def run_episodes(wrapper: TIPSWrapper, seeds: list[int]) -> list[Any]:
    trace: list[Any] = []
    for seed in seeds:
        obs, _ = wrapper.reset(seed=seed)
        done = False
        while not done:
            obs, _, terminated, truncated, info = wrapper.step(wrapper.predict(obs)[0])
            trace.append((int(info["tips"]["action"]), bool(info["tips"]["substituted"])))
            done = terminated or truncated
        stats = wrapper.last_episode
        trace.append((stats["policy_loss"], stats["fdm_loss"], stats["demonstrations"]))
    return trace


def load(
    path: Path, env: gym.Env[Any, Any] | None = None, space: FeedbackSpace | None = None
) -> TIPSWrapper:
    space = space or presets.get("CartPole-v1").space()
    return TIPSWrapper.load(path, env or cartpole(), Scripted(), space, progress=False)


@pytest.fixture(scope="module")
def saved(tmp_path_factory: pytest.TempPathFactory) -> tuple[TIPSWrapper, Path]:
    """A wrapper taught for two episodes and its checkpoint; tests must not step it."""
    wrapper = make_wrapper()
    run_episodes(wrapper, [0, 1])
    assert len(wrapper.demonstrations) > 0 and wrapper.episodes == 2
    path = wrapper.save(tmp_path_factory.mktemp("wrapper") / "wrapper.pt")
    return wrapper, path


def test_loaded_wrapper_matches_the_saved_one(saved: tuple[TIPSWrapper, Path]) -> None:
    original, path = saved
    loaded = load(path)

    obs = torch.as_tensor(np.random.default_rng(0).normal(size=(32, 4)), dtype=torch.float32)
    actions = torch.as_tensor(np.eye(2)[np.arange(32) % 2], dtype=torch.float32)
    assert actions.shape[1] == original.fdm.config["action_dim"]
    with torch.no_grad():
        assert torch.equal(loaded.policy(obs), original.policy(obs))
        assert torch.equal(loaded.fdm(obs, actions), original.fdm(obs, actions))
    for name in ("experience", "demonstrations"):
        a, b = getattr(original, name).state_dict(), getattr(loaded, name).state_dict()
        assert a.keys() == b.keys()
        for key in a:
            np.testing.assert_array_equal(a[key], b[key])
    assert len(loaded.experience) == len(original.experience) > 100
    assert len(loaded.demonstrations) == len(original.demonstrations) > 0
    assert loaded.episodes == original.episodes == 2
    assert loaded.total_steps == original.total_steps > 0
    assert loaded.model_ready
    assert loaded.config == original.config
    assert loaded.realiser.rng.bit_generator.state == original.realiser.rng.bit_generator.state
    assert torch.equal(
        loaded.realiser.generator.get_state(), original.realiser.generator.get_state()
    )
    for learner in (lambda w: w.models.imitator.learner, lambda w: w.realiser.learner):
        a = learner(original).optimizer.state_dict()["state"]
        b = learner(loaded).optimizer.state_dict()["state"]
        assert a.keys() == b.keys() and a
        for key in a:
            for field in ("exp_avg", "exp_avg_sq", "step"):
                assert torch.equal(a[key][field], b[key][field])


def test_loaded_wrapper_continues_exactly_like_the_original(tmp_path: Path) -> None:
    original = make_wrapper()
    run_episodes(original, [0, 1])
    loaded = load(original.save(tmp_path / "wrapper.pt"))

    continued = run_episodes(original, [10, 11])
    resumed = run_episodes(loaded, [10, 11])
    assert resumed == continued
    substituted = [step for step in continued if len(step) == 2 and step[1]]
    assert len(substituted) >= 5  # feedback (and so the RNG and optimisers) mattered
    losses = [step for step in continued if len(step) == 3]
    assert len(losses) == 2
    assert all(np.isfinite(policy) and np.isfinite(fdm) for policy, fdm, _ in losses)
    assert loaded.total_steps == original.total_steps
    assert loaded.episodes == original.episodes == 4
    assert loaded.realiser.rng.bit_generator.state == original.realiser.rng.bit_generator.state


def test_continuation_depends_on_restored_rng_and_optimiser(
    saved: tuple[TIPSWrapper, Path],
) -> None:
    # Controls for the test above: without the RNG or the optimiser state the
    # continuation differs, so an exact match there shows both were restored.
    _, path = saved
    reference = run_episodes(load(path), [10])

    reseeded = load(path)
    reseeded.realiser.rng.bit_generator.state = np.random.default_rng(0).bit_generator.state
    assert run_episodes(reseeded, [10]) != reference

    fresh_optimiser = load(path)
    learner = fresh_optimiser.models.imitator.learner
    learner.optimizer = type(learner.optimizer)(
        fresh_optimiser.policy.parameters(), **learner.optimizer.defaults
    )
    assert run_episodes(fresh_optimiser, [10]) != reference


class ThreeActions(gym.ActionWrapper[Any, Any, Any]):
    def __init__(self, env: gym.Env[Any, Any]) -> None:
        super().__init__(env)
        self.action_space = gym.spaces.Discrete(3)

    def action(self, action: Any) -> Any:
        return min(int(action), 1)


@pytest.mark.parametrize(("env_id", "shape"), [("MountainCar-v0", "[2]"), ("Pendulum-v1", "[3]")])
def test_loading_on_other_observation_space_raises(
    saved: tuple[TIPSWrapper, Path], env_id: str, shape: str
) -> None:
    _, path = saved
    with pytest.raises(ValueError, match="observation space") as exc:
        load(path, gym.make(env_id))
    assert shape in str(exc.value) and "[4]" in str(exc.value)


def test_loading_on_other_action_space_raises(saved: tuple[TIPSWrapper, Path]) -> None:
    _, path = saved
    with pytest.raises(ValueError, match="action space") as exc:
        load(path, ThreeActions(cartpole()))
    assert "3" in str(exc.value)


def test_loading_with_other_feedback_coordinates_raises(saved: tuple[TIPSWrapper, Path]) -> None:
    _, path = saved
    other = FeedbackSpace.from_indices([3], names=["pole_angular_velocity"])
    with pytest.raises(ValueError, match="feedback space") as exc:
        load(path, space=other)
    assert "pole_tip_velocity" in str(exc.value)


def test_loading_a_corrupted_wrapper_checkpoint_raises(
    tmp_path: Path, saved: tuple[TIPSWrapper, Path]
) -> None:
    _, path = saved
    broken = tmp_path / "broken.pt"
    broken.write_bytes(path.read_bytes()[:-100])
    with pytest.raises(CheckpointError) as exc:
        load(broken)
    assert str(broken) in str(exc.value)


def test_checkpoint_has_the_usual_file_mode_and_stale_temporaries_go(tmp_path: Path) -> None:
    stale = tmp_path / ".c.pt.abc123.tmp"
    stale.write_bytes(b"half a checkpoint")
    path = save_checkpoint(tmp_path / "c.pt", {"x": 1})
    mask = os.umask(0)
    os.umask(mask)
    assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~mask
    assert not stale.exists()


def test_load_accepts_new_candidate_bounds(tmp_path: Path) -> None:
    space = FeedbackSpace.from_indices([2], names=["angular_velocity"])
    wrapper = TIPSWrapper(
        gym.make("Pendulum-v1"), NoFeedback(1), space, n_exploration_steps=20,
        fdm_initial_updates=2, progress=False, seed=0, error_constant=0.1,
    )  # fmt: skip
    wrapper.reset(seed=0)
    wrapper.save(tmp_path / "c.pt")
    loaded = TIPSWrapper.load(
        tmp_path / "c.pt", gym.make("Pendulum-v1"), NoFeedback(1), space, candidate_bounds=0.5
    )
    np.testing.assert_allclose(loaded.config["candidate_bounds"], [[-0.5], [0.5]])
    same = TIPSWrapper.load(tmp_path / "c.pt", gym.make("Pendulum-v1"), NoFeedback(1), space)
    np.testing.assert_allclose(same.config["candidate_bounds"], [[-2.0], [2.0]])


NEW_SELECTION_KEYS = (
    "selector", "horizon", "fdm_members", "uncertainty_weight", "exploration",
    "exploration_interval", "cem_population", "cem_iterations", "cem_elites",
    "gradient_starts", "gradient_steps", "gradient_step_size",
)  # fmt: skip


def test_checkpoint_without_selection_settings_loads_as_the_defaults(
    saved: tuple[TIPSWrapper, Path], tmp_path: Path
) -> None:
    original, path = saved
    content = load_checkpoint(path)
    for key in NEW_SELECTION_KEYS:  # as a checkpoint written before these settings existed
        content["config"].pop(key)
    old = save_checkpoint(tmp_path / "old.pt", content)
    loaded = load(old)
    defaults = TIPSWrapper(
        cartpole(), NoFeedback(1), presets.get("CartPole-v1").space(), error_constant=0.1
    ).config
    for key in NEW_SELECTION_KEYS:
        assert loaded.config[key] == defaults[key]
    assert loaded.config["selector"] == "uniform" and loaded.config["fdm_members"] == 1
    obs = torch.zeros(3, 4)
    actions = torch.eye(2)[[0, 1, 0]]
    with torch.no_grad():
        assert torch.equal(loaded.fdm(obs, actions), original.fdm(obs, actions))
