"""A robot teaching step, timed: the step as it is against the step before its savings.

A simulated teacher on a robosuite task looks one step ahead (twice a step for the
state teacher: after the expert's action and after the agent's). The adapter's
look-ahead (:meth:`~tips_gym.tasks.adapter.RobosuiteEnv.lookahead`) saves and restores
MuJoCo's integration state (``mj_getState``/``mj_setState``), the task's Python state
and the RNG, and keeps the state it reached so that the executed step, when it is the
agent's looked-at action, is not simulated again; the teacher looks ahead only on
the steps whose answer its noise model lets through; and the task computes the joint
PD torques of a step's inner sub-steps directly
(:attr:`~tips_gym.tasks.iiwa.IiwaPlanarJointEnv.direct_control`). The *reference* does
without these four savings: it also copies every array of ``MjData`` and writes each
back, it simulates every executed step, its teacher looks ahead at every step
(``StateTeacher(skip_dropped=False)``) and every sub-step runs robosuite's controller
stack. A middle row has the look-ahead's savings without the direct sub-steps. All rows
teach the same run (same seed, same teacher, same feedback), so their trajectories
must be equal, and the benchmark checks that they are.

``tips-gym bench --robot`` runs :func:`run_benchmark` and prints :func:`format_table`.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np

from tips_gym import presets
from tips_gym.core.atomic import write_json
from tips_gym.core.wrapper import TIPSWrapper
from tips_gym.feedback.lookahead import array_fields
from tips_gym.feedback.teachers import StateTeacher
from tips_gym.study.latency import timing_stats
from tips_gym.tasks.adapter import RobosuiteEnv

__all__ = [
    "CURRENT",
    "ENV_ID",
    "REFERENCE",
    "ROWS",
    "copy_all_of_mjdata",
    "format_table",
    "run_benchmark",
    "teaching_steps",
]

#: The robot task timed: the iiwa Fishing task with its preset's simulated teacher.
ENV_ID = "TIPS/IiwaFishing-v0"
#: A short model-learning phase: the step's cost does not depend on how good the FDM is.
SMALL = {"n_exploration_steps": 200, "fdm_initial_updates": 50, "progress": False}
#: The reference row: the look-ahead and the controller as they were before either saving.
REFERENCE = "copy all, robosuite PD"
#: The row of the teaching step as it is.
CURRENT = "mj_getState, direct PD"


def copy_all_of_mjdata(env: Any) -> None:
    """Turn ``env``'s look-ahead into the reference: all of ``MjData`` copied, no reuse.

    ``save_state`` also copies every array of ``MjData`` and ``restore_state`` writes
    each back (arrays whose size changed are the next step's to recompute); the state a
    look-ahead reached is not kept, so every executed step is simulated. Patch the env
    before its teacher is built: the teacher holds the bound ``lookahead``.
    """
    inner = env.unwrapped
    save, restore, look = inner.save_state, inner.restore_state, inner.lookahead
    fields: list[str] = []

    def save_state() -> tuple[Any, ...]:
        if not fields:
            fields.extend(array_fields(inner.data))
        arrays = {name: getattr(inner.data, name).copy() for name in fields}
        return save(), arrays

    def restore_state(state: tuple[Any, ...]) -> None:
        saved, arrays = state
        restore(saved)
        for name, value in arrays.items():
            target = getattr(inner.data, name)
            if target.shape == value.shape:
                target[...] = value

    def lookahead(action: np.ndarray) -> np.ndarray:
        out = look(action)
        inner._ahead = {}
        return out

    inner.save_state, inner.restore_state, inner.lookahead = save_state, restore_state, lookahead


def teaching_steps(
    steps: int, reference: bool, seed: int = 0, *, direct_control: bool | None = None
) -> dict[str, Any]:
    """Teach ``steps`` steps of Fishing with the preset's ``non_expert`` teacher; time each.

    ``reference`` turns the look-ahead into :func:`copy_all_of_mjdata`'s and makes the
    teacher look ahead at every step; ``direct_control`` (default: ``not reference``)
    sets the task's :attr:`~tips_gym.tasks.iiwa.IiwaPlanarJointEnv.direct_control`. The
    first reset (model learning, :data:`SMALL`) is not timed. Returns the seconds of
    every ``step`` (the teacher's look-aheads, the selection and the env's own step)
    and every observation, to compare two runs.
    """
    if steps < 1:
        raise ValueError(f"steps must be at least 1, got {steps}")
    preset = presets.get(ENV_ID)
    env = preset.make_env()
    inner = env.unwrapped
    if not isinstance(inner, RobosuiteEnv):
        raise TypeError(f"the robot bench needs {ENV_ID} behind a RobosuiteEnv, got {inner!r}")
    inner.task.direct_control = not reference if direct_control is None else direct_control
    if reference:
        copy_all_of_mjdata(env)
    teacher = presets.make_teacher(env, ENV_ID, "non_expert", seed=seed + 7919)
    if reference:
        if not isinstance(teacher, StateTeacher):
            raise TypeError(f"the reference needs {ENV_ID}'s StateTeacher, got {teacher!r}")
        teacher.skip_dropped = False
    wrapper = TIPSWrapper(env, teacher, preset.space(), seed=seed, **{**preset.wrapper, **SMALL})
    seconds, observations, feedback = np.zeros(steps), [], 0
    try:
        obs, _ = wrapper.reset(seed=seed)
        for i in range(steps):
            action, _ = wrapper.predict(obs)
            t0 = time.perf_counter()
            obs, _, terminated, truncated, info = wrapper.step(action)
            seconds[i] = time.perf_counter() - t0
            observations.append(np.asarray(obs).copy())
            feedback += bool(info["tips"]["substituted"])
            if terminated or truncated:
                obs, _ = wrapper.reset()
    finally:
        wrapper.close()
    return {"seconds": seconds, "observations": np.stack(observations), "feedback": feedback}


#: The rows: (look-ahead as the reference, ``direct_control``); the first is the
#: reference, the last the step as it is, the middle one the look-ahead's savings alone.
ROWS = {
    REFERENCE: (True, False),
    "mj_getState, robosuite PD": (False, False),
    CURRENT: (False, True),
}


def run_benchmark(steps: int = 300, out: str | Path | None = None) -> dict[str, Any]:
    """The three rows on the same run, one after the other; their step times and ratios."""
    rows, runs = {}, {}
    for name, (reference, direct) in ROWS.items():
        runs[name] = run = teaching_steps(steps, reference, direct_control=direct)
        rows[name] = {**timing_stats(run["seconds"]), "feedback_steps": run["feedback"]}
    for name, row in rows.items():
        row["ratio_mean"] = float(runs[name]["seconds"].mean() / runs[REFERENCE]["seconds"].mean())
    first = runs[REFERENCE]["observations"]
    result = {
        "env_id": ENV_ID,
        "steps": steps,
        "rows": rows,
        "ratio_median": rows[CURRENT]["median"] / rows[REFERENCE]["median"],
        "ratio_mean": rows[CURRENT]["ratio_mean"],
        "same_trajectory": all(np.array_equal(first, run["observations"]) for run in runs.values()),
    }
    if out is not None:
        write_json(Path(out), result)
    return result


def format_table(result: dict[str, Any]) -> str:
    """The result of :func:`run_benchmark` as an aligned table (milliseconds)."""
    lines = [
        f"A teaching step on {result['env_id']} with the simulated non_expert teacher, "
        f"{result['steps']} steps after model learning (ms)",
        f"{'look-ahead, sub-steps':<27}{'median':>9}{'p99':>9}{'max':>9}{'feedback':>10}"
        f"{'mean ratio':>12}",
        "-" * 76,
    ]
    for name, row in result["rows"].items():
        lines.append(
            f"{name:<27}{row['median']:>9.2f}{row['p99']:>9.2f}{row['max']:>9.2f}"
            f"{row['feedback_steps']:>10d}{row['ratio_mean']:>12.2f}"
        )
    lines += [
        f"ratio (as it is / reference): median {result['ratio_median']:.2f}, "
        f"mean {result['ratio_mean']:.2f}",
        f"same trajectory: {result['same_trajectory']}",
    ]
    return "\n".join(lines)
