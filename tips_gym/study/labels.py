"""Label quality on every preset task (``tips-gym bench --labels``).

For each task a short teaching run with the preset's settings and its simulated
teacher (the oracle, noise preset ``expert``) checks the feedback steps it visits
(:func:`tips_gym.runs.labels.probed_wrapper`): the FDM's candidates are scored through
the task's exact look-ahead too (CartPole by copying its state, the MuJoCo tasks by
saving and restoring it, LunarLander through its twin), and the row says how often the
FDM chose what the true dynamics would, how far its choice missed against the best
candidate, and how far TIPS's and D-COACH's labels lie from the expert's action
(:mod:`tips_gym.feedback.labels`).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from tips_gym import presets
from tips_gym.core.atomic import write_json
from tips_gym.core.progress import bar as progress_bar
from tips_gym.feedback.labels import LabelProbe, summarise
from tips_gym.runs.labels import probed_wrapper
from tips_gym.runs.teaching import episode_seed
from tips_gym.study.bench import _machine

__all__ = ["QUICK", "RUNS", "LabelRun", "format_table", "label_row", "run_labels"]


@dataclass(frozen=True)
class LabelRun:
    """How one task's teaching run is checked.

    Attributes:
        episodes: Teaching episodes.
        states: Feedback steps checked at most.
        share: The share of feedback steps checked (spreads them over the run).
        max_candidates: Candidates scored through the look-ahead at most (``None``: the
            preset's ``N_a``, all of them).

    """

    episodes: int = 3
    states: int = 150
    share: float = 0.5
    max_candidates: int | None = None


#: Per task: the robot tasks' look-ahead costs a simulated controller step per
#: candidate, so fewer states and candidates are checked there.
RUNS: dict[str, LabelRun] = {
    "CartPole-v1": LabelRun(episodes=3, states=300, share=1.0),
    "TIPS/ReacherFixedTarget-v0": LabelRun(episodes=4, states=100, share=0.5),
    "TIPS/ReacherFixedTargetVelocity-v0": LabelRun(episodes=8, states=100, share=1.0),
    "LunarLanderContinuous-v3": LabelRun(episodes=3, states=150, share=0.6),
    "TIPS/IiwaFishing-v0": LabelRun(episodes=1, states=25, share=0.3, max_candidates=100),
    "TIPS/IiwaLaserDrawing-v0": LabelRun(episodes=2, states=25, share=0.4, max_candidates=100),
    "TIPS/IiwaReach-v0": LabelRun(episodes=2, states=25, share=1.0, max_candidates=100),
    "FetchReach-v4": LabelRun(episodes=2, states=30, share=0.5, max_candidates=100),
}

#: ``--quick``: one episode, a few states, a short model-learning phase.
QUICK = {"episodes": 1, "states": 20}
QUICK_SETTINGS = {"n_exploration_steps": 500, "fdm_initial_updates": 300}

#: The simulated teacher's noise preset (every answer given, none wrong).
TEACHER = "expert"

ROW_KEYS = (
    "env_id",
    "agreement",
    "realised_error",
    "best_error",
    "label_distance_tips",
    "label_distance_dcoach",
)
"""The keys every row has (and more: see :func:`label_row`)."""


def label_row(
    env_id: str,
    run: LabelRun | None = None,
    *,
    tolerance: float = 0.1,
    seed: int = 0,
    overrides: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Teach ``env_id`` for ``run.episodes`` episodes, checking its feedback steps.

    Args:
        env_id: A preset task with an expert and an exact look-ahead.
        run: The run's size (default: :data:`RUNS`'s, else :class:`LabelRun`'s).
        tolerance: The agreement's tolerance as a share of the best candidate's
            progress (:mod:`tips_gym.feedback.labels`).
        seed: Seeds the wrapper (the teacher gets ``seed + 7919``).
        overrides: TIPS settings replacing the preset's (e.g. ``fdm_initial_updates``).

    Returns:
        The row: :data:`ROW_KEYS`, ``agreement_dims`` (per action dimension, Box
        actions with several), ``excess_error_e``, ``predicted_error``, the distances
        of the true-dynamics choice and of the agent's action, counts, the settings
        and the wall time.

    """
    run = run or RUNS.get(env_id, LabelRun())
    start = time.perf_counter()
    wrapper = probed_wrapper(
        env_id, TEACHER, seed=seed, share=run.share, limit=run.states, tolerance=tolerance,
        max_candidates=run.max_candidates, **{"progress": False, **(overrides or {})},
    )  # fmt: skip
    try:
        returns = _teach(wrapper, run.episodes, seed)
        probe = wrapper.feedback
        assert isinstance(probe, LabelProbe)
        summary = summarise(probe.records, tolerance)
        config = wrapper.config
    finally:
        wrapper.close()
    preset = presets.get(env_id)
    return {
        "env_id": env_id,
        **summary,
        "action_dims": _action_names(env_id),
        "tolerance": tolerance,
        "episodes": run.episodes,
        "normalised_return": [preset.normalise(r) for r in returns],
        "n_action_samples": config["n_action_samples"],
        "n_exploration_steps": config["n_exploration_steps"],
        "fdm_initial_updates": config["fdm_initial_updates"],
        "overrides": dict(overrides or {}),
        "seconds": time.perf_counter() - start,
    }


def _teach(wrapper: Any, episodes: int, seed: int) -> list[float]:
    """``episodes`` teaching episodes (the first reset learns the model); their returns."""
    returns = []
    for episode in range(episodes):
        obs, _ = wrapper.reset(seed=episode_seed(seed, episode))
        done = False
        while not done:
            action, _ = wrapper.predict(obs)
            obs, _, terminated, truncated, _ = wrapper.step(action)
            done = terminated or truncated
        returns.append(float(wrapper.last_episode["return"]))
    return returns


def _action_names(env_id: str) -> list[str]:
    """Names of the action dimensions in the table (LunarLander's engines by name)."""
    if env_id.startswith("LunarLander"):
        return ["main", "side"]
    return []


def run_labels(
    env_ids: Sequence[str] | None = None,
    *,
    quick: bool = False,
    tolerance: float = 0.1,
    seed: int = 0,
    out: str | Path | None = "bench-labels.json",
    progress: bool = True,
    overrides: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """One :func:`label_row` per task; the result written as JSON to ``out``.

    Args:
        env_ids: The tasks (default: every preset, :func:`tips_gym.presets.names`).
        quick: One short episode per task with a short model-learning phase
            (:data:`QUICK`, :data:`QUICK_SETTINGS`): a check that it runs, not a measure.
        tolerance: The agreement's tolerance as a share of the best candidate's
            progress, at least 0.
        seed: Seeds every run.
        out: The JSON file; ``None`` writes nothing.
        progress: A progress bar over the tasks.
        overrides: TIPS settings replacing the preset's in every run.

    Raises:
        ValueError: An unknown task, a negative tolerance or a bad seed.

    """
    if not (isinstance(tolerance, int | float) and tolerance >= 0):
        raise ValueError(f"tolerance must be a number >= 0, got {tolerance!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**63:
        raise ValueError(f"seed must be an int in [0, 2**63), got {seed!r}")
    ids = list(presets.names() if env_ids is None else env_ids)
    for env_id in ids:
        presets.get(env_id)  # an unknown id is refused before anything runs
    rows = []
    with progress_bar(total=len(ids), desc="labels", enabled=progress) as bar:
        for env_id in ids:
            bar.set_postfix_str(env_id)
            run = RUNS.get(env_id, LabelRun())
            settings = dict(overrides or {})
            if quick:
                run = LabelRun(**{**asdict(run), **QUICK})
                settings = {**QUICK_SETTINGS, **settings}
            rows.append(label_row(env_id, run, tolerance=tolerance, seed=seed, overrides=settings))
            bar.update()
    result = {"machine": _machine(), "quick": quick, "teacher": TEACHER, "rows": rows}
    if out is not None:
        write_json(out, result)
    return result


def format_table(result: dict[str, Any]) -> str:
    """The rows of :func:`run_labels` as an aligned plain-text table."""
    head = (
        f"{'task':34} {'steps':>5} {'agree':>6} {'exact':>6} {'per dim':>13} "
        f"{'realised':>9} {'best':>9} {'prog/e':>6} {'d TIPS':>6} {'d true':>6} "
        f"{'d DC':>6} {'d agent':>7}"
    )
    lines = [
        "Label quality on the states teaching visits (oracle teacher, noise 'expert')",
        "",
        head,
        "-" * len(head),
    ]
    rows = result.get("rows", [])
    lines += [_table_row(row) for row in rows]
    tolerance = next((row["tolerance"] for row in rows if "tolerance" in row), 0.1)
    lines += [
        "",
        "agree: share of feedback steps where the FDM's choice makes at least",
        f"{1 - tolerance:g} of the best candidate's true progress toward g(s) + h*e (exact:",
        "the best itself); per dim: the best candidate with that action dimension the FDM's (named",
        "where known, m/s: main and side engine); realised / best: true error of the FDM's",
        "choice / of the best candidate, in the feedback coordinates' units; prog/e: the best",
        "candidate's progress over |h*e|; d: distance to the expert's action of TIPS's label,",
        "the true-dynamics choice, D-COACH's label (where its teacher speaks), the agent's.",
    ]
    return "\n".join(lines)


def _table_row(row: dict[str, Any]) -> str:
    dims = row.get("agreement_dims") or []
    names = row.get("action_dims") or []
    if dims and len(names) == len(dims):
        per = " ".join(f"{n[0]}{v:.2f}" for n, v in zip(names, dims, strict=True))
    else:
        per = " ".join(f"{v:.2f}" for v in dims[:3]) + (" ..." if len(dims) > 3 else "") or "-"
    exact = (row.get("agreement_at") or {}).get("0")
    errors = [row.get(k) for k in ("realised_error", "best_error")]
    dist = [row.get(f"label_distance_{k}") for k in ("tips", "true", "dcoach")]
    return (
        f"{row['env_id'][:34]:34} {row.get('steps', 0):>5} {_num(row.get('agreement'), 6, 3)} "
        f"{_num(exact, 6, 3)} {per:>13} " + " ".join(_num(c, 9, 4) for c in errors)
        + f" {_num(row.get('best_progress_e'), 6, 3)} " + " ".join(_num(c, 6, 3) for c in dist)
        + f" {_num(row.get('label_distance_agent'), 7, 3)}"
    )  # fmt: skip


def _num(value: Any, width: int, digits: int) -> str:
    if value is None:
        return "-".rjust(width)
    return f"{value:{width}.{digits}f}"
