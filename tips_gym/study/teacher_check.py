"""What the intention teachers know, measured on the states of a short run.

:func:`check_task` runs a task for a few hundred steps (the expert acts, a uniformly
random action in its place a fifth of the time, so the states stray from the expert's
path) and, at every step, proposes a uniformly random action to both interfaces of
:mod:`tips_gym.feedback.intention` with noise-free answers (the ``expert`` noise preset),
at each competence asked. Per task and competence it reports:

- ``identical``: the share of states where the action interface's believed action is
  the expert's (within the preset's ``action_threshold`` on every dimension), and
  ``correlation``, their Pearson correlation (mean over action dimensions);
- ``state_sign``: of the state interface's non-zero answers, the share that agree with
  ``sign(g(s*') - g(s'))`` (the expert's next coordinates minus the agent's), and
  ``state_from_now`` the share that agree with ``sign(g(s*') - g(s))``, the way from the
  current state, as TIPS reads an answer (``g(s) + h e``); where the intention looks
  ahead (``horizon`` steps, Reacher and LunarLander), ``s*'`` is the expert's state that
  many steps from now;
- ``action_sign``: of the action interface's non-zero answers, the share that agree with
  ``sign(a* - a)``;
- ``state_feedback``, ``action_feedback``: the share of steps with any feedback;
- ``state_at_expert``, ``action_at_expert``: the same when the agent proposes the
  expert's own action (an interface that answers only where the outcome is off says
  nothing then).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from tips_gym import presets
from tips_gym.core.progress import bar
from tips_gym.tasks import intention as intended

__all__ = ["CHECK_TASKS", "COLUMNS", "COMPETENCES", "check", "check_task", "format_rows"]

#: The tasks ``tips-gym teachers --check`` measures by default.
CHECK_TASKS = ("CartPole-v1", "TIPS/ReacherFixedTarget-v0", "LunarLanderContinuous-v3")
#: The competences it measures by default.
COMPETENCES = (0.0, 0.25, 0.5, 0.75, 1.0)
#: The columns of a row.
COLUMNS = (
    "env_id", "competence", "steps", "identical", "correlation", "state_sign",
    "state_from_now", "action_sign", "state_feedback", "action_feedback", "state_at_expert",
    "action_at_expert",
)  # fmt: skip
#: The share of steps at which the run takes a random action instead of the expert's.
STRAY = 0.2


def _correlation(a: np.ndarray, b: np.ndarray) -> float:
    """Mean over columns of Pearson's r; NaN where a column does not vary."""
    values = []
    for j in range(a.shape[1]):
        if np.std(a[:, j]) == 0 or np.std(b[:, j]) == 0:
            values.append(np.nan)
        else:
            values.append(float(np.corrcoef(a[:, j], b[:, j])[0, 1]))
    return float(np.mean(values))


def _agree(h: list[np.ndarray], truth: list[np.ndarray]) -> float:
    """Of the non-zero entries of ``h``, the share equal to ``truth``'s."""
    given = np.concatenate([x.ravel() for x in h]) if h else np.zeros(0)
    right = np.concatenate([x.ravel() for x in truth]) if truth else np.zeros(0)
    mask = given != 0
    return float(np.mean(given[mask] == right[mask])) if mask.any() else float("nan")


def check_task(
    env_id: str,
    competences: Sequence[float] = COMPETENCES,
    steps: int = 200,
    seed: int = 0,
    progress: bool = False,
) -> list[dict[str, Any]]:
    """One row per competence: what the interfaces know on ``steps`` states of ``env_id``."""
    if isinstance(steps, bool) or not isinstance(steps, int) or steps < 1:
        raise ValueError(f"steps must be an int >= 1, got {steps!r}")
    preset = presets.get(env_id)
    env = preset.make_env(None)
    env.action_space.seed(seed)
    rng = np.random.default_rng(seed)
    expert = presets.make_expert(env, env_id)

    def teachers() -> tuple[Any, dict[float, Any]]:
        state = presets.make_teacher(env, env_id, "expert", seed=seed, model="intention")
        actions = {
            c: presets.make_action_teacher(
                env, env_id, "expert", seed=seed, model=intended.intention_model(c)
            )
            for c in competences
        }
        return state, actions

    (state, actions), (state_x, actions_x) = teachers(), teachers()  # x: the expert proposes
    every = [state, *actions.values(), state_x, *actions_x.values()]
    space, threshold = preset.space(), float(preset.action_threshold)
    record: dict[Any, Any] = {
        "state": [], "state_truth": [], "state_now": [], "state_x": 0, "expert": [],
        **{c: {"believed": [], "h": [], "truth": [], "x": 0} for c in competences},
    }  # fmt: skip
    obs, info = env.reset(seed=seed)
    for teacher in every:
        teacher.reset(obs, info)
    for _ in bar(range(steps), desc=env_id, unit="step", enabled=progress):
        proposal, best = env.action_space.sample(), expert(obs)
        _judge(record, state, actions, obs, proposal, best, space, state_x, actions_x)
        executed = proposal if rng.random() < STRAY else best
        obs, _, terminated, truncated, info = env.step(executed)
        if terminated or truncated:
            obs, info = env.reset()
            for teacher in every:
                teacher.reset(obs, info)
    env.close()
    return [_row(env_id, c, steps, record, threshold) for c in competences]


def _judge(
    record: dict[Any, Any], state: Any, actions: dict[float, Any], obs: Any, proposal: Any,
    best: Any, space: Any, state_x: Any, actions_x: dict[float, Any],
) -> None:  # fmt: skip
    """One step's answers, beliefs and the truths they are compared with."""
    moment = state.intention.moment(obs, proposal)
    h = state(obs, proposal, {})
    ahead = state.intention.outcomes([best, proposal])
    record["state"].append(h)
    record["state_truth"].append(np.sign(ahead[0] - ahead[1]).astype(np.int8))
    goal = moment.looked_ahead()
    goal = ahead[0] if goal is None else goal  # the intention's horizon
    record["state_now"].append(np.sign(goal - moment.now).astype(np.int8))
    record["state_x"] += int(state_x(obs, best, {}).any())
    a_star, a = np.asarray(best, np.float64).ravel(), np.asarray(proposal, np.float64).ravel()
    record["expert"].append(a_star)
    for c, teacher in actions.items():
        entry = record[c]
        entry["believed"].append(np.asarray(teacher.believe(moment), np.float64).ravel())
        entry["h"].append(teacher(obs, proposal, {}))
        entry["truth"].append(np.sign(a_star - a).astype(np.int8))
        entry["x"] += int(actions_x[c](obs, best, {}).any())


def _row(
    env_id: str, c: float, steps: int, record: dict[Any, Any], threshold: float
) -> dict[str, Any]:
    entry = record[c]
    believed, expert = np.array(entry["believed"]), np.array(record["expert"])
    return {
        "env_id": env_id,
        "competence": c,
        "steps": steps,
        "identical": float(np.mean(np.all(np.abs(believed - expert) <= threshold, axis=1))),
        "correlation": _correlation(believed, expert),
        "state_sign": _agree(record["state"], record["state_truth"]),
        "state_from_now": _agree(record["state"], record["state_now"]),
        "action_sign": _agree(entry["h"], entry["truth"]),
        "state_feedback": float(np.mean([h.any() for h in record["state"]])),
        "action_feedback": float(np.mean([h.any() for h in entry["h"]])),
        "state_at_expert": record["state_x"] / steps,
        "action_at_expert": entry["x"] / steps,
    }


def check(
    env_ids: Sequence[str] = CHECK_TASKS,
    competences: Sequence[float] = COMPETENCES,
    steps: int = 200,
    seed: int = 0,
    progress: bool = False,
    echo: Callable[[str], None] | None = None,
) -> list[dict[str, Any]]:
    """:func:`check_task` for each task; ``echo`` gets each task's lines as they finish."""
    rows: list[dict[str, Any]] = []
    for env_id in env_ids:
        found = check_task(env_id, competences, steps, seed, progress)
        rows.extend(found)
        if echo is not None:
            for line in format_rows(found, header=not rows[: -len(found)]):
                echo(line)
    return rows


def _percent(value: float) -> str:
    return "   -" if np.isnan(value) else f"{100 * value:4.0f}%"


def format_rows(rows: Sequence[dict[str, Any]], header: bool = True) -> list[str]:
    """The rows as a fixed-width table, as ``tips-gym teachers --check`` prints them."""
    lines = []
    if header:
        lines.append(
            f"{'task':28} {'c':>4} {'believed=a*':>11} {'corr':>5} {'state sign':>10} "
            f"{'from now':>8} {'action sign':>11} {'feedback state/action':>21} "
            f"{'at a*: state/action':>19}"
        )
    for r in rows:
        corr = "    -" if np.isnan(r["correlation"]) else f"{r['correlation']:+.2f}"
        lines.append(
            f"{r['env_id']:28} {r['competence']:4g} {_percent(r['identical']):>11} {corr:>5} "
            f"{_percent(r['state_sign']):>10} {_percent(r['state_from_now']):>8} "
            f"{_percent(r['action_sign']):>11} "
            f"{_percent(r['state_feedback']) + ' / ' + _percent(r['action_feedback']):>21} "
            f"{_percent(r['state_at_expert']) + ' / ' + _percent(r['action_at_expert']):>19}"
        )
    return lines
