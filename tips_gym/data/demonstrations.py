"""State–action demonstrations: recorded in every teaching run, exported as Minari datasets.

Every teaching run (TIPS, D-COACH, both tele-operations) puts a
:class:`TrajectoryRecorder` directly on the env, under the method's wrapper, so it sees
the action that was really **executed** (the substituted one when feedback or a command
changed it). After each finished episode the run writes the episode to
``<run>/demonstrations/episode-NNNNNN.npz``:

===================  =================  ==============================================
array                shape              meaning
===================  =================  ==============================================
``observations``     ``(T + 1, ...)``   from the reset to the last step (Box
                                        observations; Dict ones are stored per key as
                                        ``observations.<key>``)
``actions``          ``(T, ...)``       the executed actions
``rewards``          ``(T,)``           float64
``terminations``     ``(T,)``           bool
``truncations``      ``(T,)``           bool; the last step is marked truncated when the
                                        person ended the episode (Space, Esc)
``feedback``         ``(T, k)``         int8 ``h`` of the step (``info["tips"]``)
``substituted``      ``(T,)``           bool: feedback or a command chose the action
``seed``, ``episode``  scalars          the reset seed and the teaching episode
===================  =================  ==============================================

:func:`tips_gym.runs.export_minari` turns a run's episodes into a Minari dataset;
:func:`load_demonstrations` reads one back (a :class:`minari.MinariDataset`).
"""

from __future__ import annotations

import contextlib
import io
import os
import re
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any, SupportsFloat

import gymnasium as gym
import numpy as np

from tips_gym.core import atomic

if TYPE_CHECKING:
    from minari import MinariDataset

__all__ = [
    "FOLDER",
    "TrajectoryRecorder",
    "check_dataset_id",
    "datasets_root",
    "episode_buffer",
    "find_recorder",
    "load_demonstrations",
    "read_episodes",
    "truncate_episodes",
    "write_episode",
]

#: The run folder's sub-folder of recorded episodes.
FOLDER = "demonstrations"
_FILE = re.compile(r"episode-(\d{6,})\.npz")
_OBS_PREFIX = "observations."

# Minari's own id syntax (minari.dataset.minari_dataset.DATASET_ID_RE), with the version
# required: Minari 0.5 parses an id without one but cannot load it back.
_DATASET_ID = re.compile(r"^(?:(?P<namespace>[-_\w][-_\w/]*[-_\w]+)/)?(?P<name>[-_\w]+?)-v(\d+)$")


class TrajectoryRecorder(gym.Wrapper[Any, Any, Any, Any]):
    """Keeps the executed transitions of the episode in progress, in lists.

    Put it directly on the env, under the method's wrapper: it sees the executed action,
    and reads the step's ``info["tips"]`` (which the wrapper above writes into the info
    dict it returns) at the next step. Nothing is recorded until :attr:`recording` is
    set (a teaching run sets it after the model-learning phase, whose random steps are
    not demonstrations); a reset drops what an unsaved episode had (e.g. evaluation
    episodes run in the teaching window between two teaching episodes).

    Example:
        >>> env = TrajectoryRecorder(gym.make("CartPole-v1"))
        >>> env.recording = True
        >>> obs, info = env.reset(seed=0)
        >>> _ = env.step(0)
        >>> env.steps
        1

    """

    def __init__(self, env: gym.Env[Any, Any]) -> None:
        super().__init__(env)
        self.recording = False
        self._seed: int | None = None
        self._observations: list[Any] = []
        self._actions: list[Any] = []
        self._rewards: list[SupportsFloat] = []
        self._terminations: list[bool] = []
        self._truncations: list[bool] = []
        self._tips: list[Any] = []
        self._info: dict[str, Any] = {}

    @property
    def steps(self) -> int:
        """Steps recorded in the episode in progress."""
        return len(self._actions)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Reset the env and start a new recording (when :attr:`recording` is set)."""
        obs, info = self.env.reset(seed=seed, options=options)
        self._seed = seed
        self._observations = [obs] if self.recording else []
        self._actions, self._rewards, self._tips = [], [], []
        self._terminations, self._truncations = [], []
        self._info = info
        return obs, info

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """Step the env; append the transition (and the previous step's ``tips``)."""
        obs, reward, terminated, truncated, info = self.env.step(action)
        if self.recording and self._observations:
            if self._actions:
                self._tips.append(self._info.get("tips"))
            self._observations.append(obs)
            self._actions.append(action)
            self._rewards.append(reward)
            self._terminations.append(terminated)
            self._truncations.append(truncated)
        self._info = info
        return obs, reward, terminated, truncated, info

    def episode(self) -> dict[str, np.ndarray]:
        """The episode recorded so far, as the arrays of an episode file."""
        steps = len(self._actions)
        if not steps:
            raise RuntimeError("no step recorded since the last reset (is recording on?)")
        tips = [*self._tips, self._info.get("tips")][:steps]
        out = _observation_arrays(self._observations)
        out["actions"] = np.asarray(self._actions)
        out["rewards"] = np.asarray(self._rewards, dtype=np.float64)
        out["terminations"] = np.asarray(self._terminations, dtype=bool)
        out["truncations"] = np.asarray(self._truncations, dtype=bool)
        if not (out["terminations"][-1] or out["truncations"][-1]):
            out["truncations"][-1] = True  # ended by a control request above the env
        known = [t for t in tips if t is not None]
        if len(known) == len(tips):
            out["feedback"] = np.stack([np.asarray(t["feedback"], dtype=np.int8) for t in known])
            out["substituted"] = np.asarray([bool(t["substituted"]) for t in known])
        out["seed"] = np.asarray(-1 if self._seed is None else self._seed, dtype=np.int64)
        return out

    def save(self, folder: str | os.PathLike[str], episode: int) -> Path:
        """Write the episode to ``folder/episode-NNNNNN.npz`` atomically."""
        return write_episode(folder, episode, self.episode())


def write_episode(
    folder: str | os.PathLike[str], episode: int, arrays: dict[str, np.ndarray]
) -> Path:
    """Write an episode's arrays (:meth:`TrajectoryRecorder.episode`) as its file, atomically."""
    arrays = {**arrays, "episode": np.asarray(episode, dtype=np.int64)}
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"episode-{episode:06d}.npz"
    buffer = io.BytesIO()  # zipped in memory: a full disk fails the write, not the zip
    np.savez(buffer, **arrays)
    atomic.write_bytes(path, buffer.getvalue())
    return path


def _observation_arrays(observations: list[Any]) -> dict[str, np.ndarray]:
    first = observations[0]
    if isinstance(first, dict):
        return {
            f"{_OBS_PREFIX}{key}": np.stack([np.asarray(o[key]) for o in observations])
            for key in first
        }
    return {"observations": np.stack([np.asarray(o) for o in observations])}


def find_recorder(env: Any) -> TrajectoryRecorder | None:
    """The :class:`TrajectoryRecorder` in a wrapper chain (following ``.env``), if any."""
    while env is not None:
        if isinstance(env, TrajectoryRecorder):
            return env
        env = getattr(env, "env", None)
    return None


def truncate_episodes(folder: str | os.PathLike[str], keep: int) -> None:
    """Delete recorded episodes ``keep`` and later, and files a killed writer left."""
    folder = Path(folder)
    if not folder.is_dir():
        return
    atomic.remove_temporaries(folder)
    for path in folder.iterdir():
        match = _FILE.fullmatch(path.name)
        if match and int(match.group(1)) >= keep:
            path.unlink(missing_ok=True)


def read_episodes(run: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """A run's recorded episodes in order, each a dict of arrays (see the module doc).

    Dict observations come back as a dict under ``"observations"``.

    Raises:
        ValueError: When the run has no recorded episode, or their numbers have gaps.

    """
    folder = Path(run) / FOLDER
    files = sorted(
        (int(m.group(1)), p)
        for p in (folder.iterdir() if folder.is_dir() else [])
        if (m := _FILE.fullmatch(p.name))
    )
    if not files:
        raise ValueError(
            f"{run} has no recorded episodes in {FOLDER}/ (runs made before tips_gym recorded "
            "demonstrations have none)"
        )
    numbers = [n for n, _ in files]
    if numbers != list(range(len(numbers))):
        raise ValueError(f"{folder} misses episodes: it has {numbers}")
    episodes = []
    for _, path in files:
        with np.load(path) as data:
            episode: dict[str, Any] = {k: data[k] for k in data.files}
        keys = [k for k in episode if k.startswith(_OBS_PREFIX)]
        if keys:
            episode["observations"] = {k[len(_OBS_PREFIX) :]: episode.pop(k) for k in keys}
        episodes.append(episode)
    return episodes


# ---------------------------------------------------------------------------- Minari


@contextlib.contextmanager
def datasets_root(root: str | os.PathLike[str] | None) -> Iterator[Path]:
    """Point Minari at ``root`` (its ``MINARI_DATASETS_PATH``) for the block, then restore."""
    from minari.storage.datasets_root_dir import get_dataset_path

    if root is None:
        yield get_dataset_path()
        return
    previous = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = os.fspath(Path(root).expanduser().resolve())
    try:
        yield get_dataset_path()
    finally:
        if previous is None:
            os.environ.pop("MINARI_DATASETS_PATH", None)
        else:
            os.environ["MINARI_DATASETS_PATH"] = previous


def check_dataset_id(dataset_id: str) -> str:
    """Check Minari's id syntax ``[namespace/]name-v<version>``; return the id.

    Raises:
        ValueError: Saying what the syntax is.

    """
    if not isinstance(dataset_id, str) or not _DATASET_ID.fullmatch(dataset_id):
        raise ValueError(
            f"{dataset_id!r} is not a Minari dataset id: ids look like "
            "'[namespace/]name-v<version>' with letters, digits, '-' and '_', e.g. "
            "'tips/cartpole-teleop-v0'"
        )
    return dataset_id


def episode_buffer(cls: Any, index: int, episode: dict[str, Any]) -> Any:
    """A Minari ``EpisodeBuffer`` (``cls``) of one recorded episode, with id ``index``."""
    steps = len(episode["rewards"])
    feedback = episode.get("feedback", np.zeros((steps, 0), np.int8))
    substituted = episode.get("substituted", np.zeros(steps, bool))
    infos = {
        "feedback": np.concatenate([np.zeros((1, feedback.shape[1]), np.int8), feedback]),
        "substituted": np.concatenate([[False], substituted]),
        "teaching_episode": np.full(steps + 1, int(episode["episode"]), np.int64),
    }
    seed = int(episode["seed"])
    return cls(
        id=index,
        seed=None if seed < 0 else seed,
        observations=episode["observations"],
        actions=episode["actions"],
        rewards=episode["rewards"],
        terminations=episode["terminations"],
        truncations=episode["truncations"],
        infos=infos,
    )


def load_demonstrations(
    dataset_id_or_path: str | os.PathLike[str], *, root: str | os.PathLike[str] | None = None
) -> MinariDataset:
    """A Minari dataset by id (under ``root`` or Minari's folder) or by its folder.

    Example: ``load_demonstrations("tips/cartpole-teleop-v0", root="datasets")`` is
    ``minari.load_dataset("tips/cartpole-teleop-v0")`` with ``MINARI_DATASETS_PATH``
    pointing at ``datasets``.

    Raises:
        FileNotFoundError: When there is no such dataset.
        ValueError: A malformed id.

    """
    import minari

    given = Path(dataset_id_or_path).expanduser()
    for candidate in (given, given / "data"):
        if (candidate / "metadata.json").is_file():
            return minari.MinariDataset(candidate)
    dataset_id = check_dataset_id(os.fspath(dataset_id_or_path))
    with datasets_root(root) as datasets:
        if not (datasets / dataset_id / "data").is_dir():
            raise FileNotFoundError(f"no Minari dataset {dataset_id!r} in {datasets}")
        return minari.load_dataset(dataset_id)
