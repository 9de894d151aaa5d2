"""The any-env suite: TIPS's defaults on environments without a preset.

``tips-gym bench --suite anyenv`` runs it.

For every environment of :data:`~tips_gym.study.anyenv_rules.SUITE` and every seed, a
:class:`~tips_gym.TIPSWrapper` with its default settings (and only the feedback
coordinates and error constant of the entry) is taught for ``episodes`` episodes by the
entry's rule, then its policy is evaluated alone. The rule's own controller and uniform
random actions are evaluated on the same episodes; the policy's score is

    (policy − random) / (rule − random)

of the return, or the policy's success rate over the rule's for the success tasks. A
score of 1 is the rule's own performance.
"""

from __future__ import annotations

import csv
import os
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np

from tips_gym.core import atomic
from tips_gym.core.change import calibrate_error_constant, one_step_change
from tips_gym.core.wrapper import TIPSWrapper
from tips_gym.study import provenance
from tips_gym.study.anyenv_rules import SUITE, SuiteEnv, make
from tips_gym.study.paired import paired_difference
from tips_gym.study.reproduce import start_pool_worker
from tips_gym.tasks.evaluation import evaluate_policy

__all__ = [
    "RuleSource",
    "error_constant",
    "insert_table",
    "plot",
    "read_rows",
    "reference",
    "render_comparisons",
    "render_table",
    "run_one",
    "run_suite",
    "score",
    "summarise",
    "write_outputs",
]

#: Seeds of the evaluation episodes: the same for the policy, the rule and random actions.
EVAL_SEED = 10_000
#: ``settings={"error_constant": CALIBRATE}``: ``e`` chosen per seed by
#: :func:`~tips_gym.core.change.calibrate_error_constant` among these multiples of one
#: step's change, on this many teaching episodes each (the page's procedure).
CALIBRATE = "calibrate"
CALIBRATION_SCALES = (1.0, 3.0)
CALIBRATION_EPISODES = 5
#: What a run writes, one row per environment and seed.
COLUMNS = ["env_id", "seed", "episodes", "feedback_steps", "teaching_return", "policy", "rule",
           "random", "score"]  # fmt: skip


class RuleSource:
    """A feedback source that answers with a suite entry's rule at every step."""

    def __init__(self, rule: Callable[[Any], np.ndarray]) -> None:
        self.rule = rule

    def reset(self, obs: Any, info: dict[str, Any]) -> None:
        """Nothing to prepare."""

    def __call__(self, obs: Any, action: Any, info: dict[str, Any]) -> np.ndarray:
        """The rule's ``h`` for ``obs``."""
        return np.asarray(self.rule(obs), dtype=np.int8)

    def close(self) -> None:
        """Nothing to release."""


def _measure(result: dict[str, Any], success: bool) -> float:
    return float(result["success_rate"] if success else result["return_mean"])


def reference(spec: SuiteEnv, episodes: int = 10) -> dict[str, float]:
    """The rule as a controller and uniform random actions on the evaluation episodes."""
    env = make(spec)
    try:
        rule = evaluate_policy(lambda obs: spec.controller(obs, spec.rule(obs)), spec.env_id,
                               episodes=episodes, seed=EVAL_SEED, env=env)  # fmt: skip
        env.action_space.seed(0)
        rand = evaluate_policy(lambda obs: env.action_space.sample(), spec.env_id,
                               episodes=episodes, seed=EVAL_SEED, env=env)  # fmt: skip
    finally:
        env.close()
    return {"rule": _measure(rule, spec.success), "random": _measure(rand, spec.success)}


def error_constant(spec: SuiteEnv, scale: float | None = None) -> list[float]:
    """``e`` of a suite entry: ``scale`` times one step's rms change (2000 random steps).

    ``scale`` defaults to the entry's ``error_scale``.
    """
    env = make(spec)
    try:
        change = one_step_change(env, spec.space(), steps=2000, seed=0)
    finally:
        env.close()
    return [(spec.error_scale if scale is None else scale) * r for r in change["rms"]]


def score(policy: float, rule: float, random: float, success: bool) -> float:
    """The policy's share of the rule's performance (see the module's docstring)."""
    if success:
        return policy / rule if rule > 0 else float("nan")
    span = rule - random
    return (policy - random) / span if span > 0 else float("nan")


def run_one(
    env_id: str,
    seed: int,
    *,
    episodes: int = 20,
    eval_episodes: int = 10,
    settings: dict[str, Any] | None = None,
    error_scale: float | None = None,
) -> dict[str, Any]:
    """Teach one seed of ``env_id`` with its rule and the defaults; evaluate the policy.

    ``e`` is chosen as the page says (:data:`CALIBRATE`: the multiple of one step's change
    whose teaching episodes return more), unless ``error_scale`` fixes the multiple or
    ``settings`` gives ``error_constant`` (a number, a list, ``"auto"``).
    """
    spec = SUITE[env_id]
    settings = dict(settings or {})
    chosen = None
    if error_scale is None and "error_constant" not in settings:
        settings["error_constant"] = CALIBRATE  # the page's procedure
    if settings.get("error_constant") == CALIBRATE:
        found = calibrate_error_constant(
            lambda: make(spec), RuleSource(spec.rule), spec.space(), scales=CALIBRATION_SCALES,
            episodes=CALIBRATION_EPISODES, seed=seed,
            **{k: v for k, v in settings.items() if k != "error_constant"},
        )  # fmt: skip
        settings["error_constant"], chosen = found["error_constant"], found["scale"]
    elif "error_constant" not in settings:
        settings["error_constant"] = error_constant(spec, error_scale)
    elif error_scale is not None:
        raise ValueError("give error_scale or settings['error_constant'], not both")
    env = make(spec)
    wrapper = TIPSWrapper(env, RuleSource(spec.rule), spec.space(), seed=seed, progress=False,
                          **settings)  # fmt: skip
    feedback, returns = 0, []
    try:
        for episode in range(episodes):
            obs, _ = wrapper.reset(seed=seed * 1000 + episode)
            done, total = False, 0.0
            while not done:
                obs, reward, terminated, truncated, info = wrapper.step(wrapper.predict(obs)[0])
                feedback += bool(info["tips"]["substituted"])
                total += float(reward)
                done = terminated or truncated
            returns.append(total)
        evaluation = make(spec)
        result = evaluate_policy(wrapper, env_id, episodes=eval_episodes, seed=EVAL_SEED,
                                 env=evaluation)  # fmt: skip
        evaluation.close()
        error = wrapper.error_constant.tolist()  # as sized, for error_constant="auto"
    finally:
        wrapper.close()
    return {"env_id": env_id, "seed": seed, "episodes": episodes, "feedback_steps": feedback,
            "error_constant": error, "calibrated_scale": chosen,
            "teaching_return": float(np.mean(returns[-5:])),
            "policy": _measure(result, spec.success)}  # fmt: skip


def run_suite(
    env_ids: Sequence[str] | None = None,
    *,
    seeds: int = 5,
    episodes: int = 20,
    eval_episodes: int = 10,
    workers: int = 1,
    settings: dict[str, Any] | None = None,
    error_scale: float | None = None,
    echo: Callable[[str], None] = print,
) -> list[dict[str, Any]]:
    """:func:`run_one` for every environment and seed; each row with its score."""
    names = list(env_ids or SUITE)
    unknown = sorted(set(names) - set(SUITE))
    if unknown:
        raise ValueError(f"unknown suite environment(s) {unknown}; the suite has {list(SUITE)}")
    jobs = [(n, s) for n in names for s in range(seeds)]
    kwargs: dict[str, Any] = {
        "episodes": episodes,
        "eval_episodes": eval_episodes,
        "settings": settings,
        "error_scale": error_scale,
    }
    refs = {n: reference(SUITE[n], eval_episodes) for n in names}
    rows = []
    with ProcessPoolExecutor(
        workers,
        mp_context=get_context("spawn"),
        initializer=start_pool_worker,
        initargs=(os.getpid(),),
    ) as pool:
        futures = [pool.submit(run_one, n, s, **kwargs) for n, s in jobs]
        for future in futures:
            row = future.result()
            ref = refs[row["env_id"]]
            row.update(ref, score=score(row["policy"], ref["rule"], ref["random"],
                                        SUITE[row["env_id"]].success))  # fmt: skip
            echo(_line(row))
            rows.append(row)
    return rows


def _line(row: dict[str, Any]) -> str:
    return (
        f"{row['env_id']:28} seed {row['seed']}: teaching {row['teaching_return']:9.3f}  "
        f"policy {row['policy']:9.3f}  rule "
        f"{row['rule']:9.3f}  random {row['random']:9.3f}  score {row['score']:.2f}"
    )


def summarise(rows: Sequence[dict[str, Any]], target: float = 0.8) -> list[dict[str, Any]]:
    """Per environment: the mean score with its 95 % t interval, and whether it meets ``target``."""
    out = []
    for env_id in dict.fromkeys(r["env_id"] for r in rows):
        mine = [r for r in rows if r["env_id"] == env_id]
        scores = {int(r["seed"]): float(r["score"]) for r in mine}
        interval = paired_difference(dict.fromkeys(scores, 0.0), scores)
        if interval is None:
            continue
        out.append({
            "env_id": env_id, "kind": SUITE[env_id].kind, "seeds": len(mine),
            "rule": mine[0]["rule"], "random": mine[0]["random"],
            "policy": float(np.mean([r["policy"] for r in mine])),
            "score": interval.mean, "low": interval.low, "high": interval.high,
            "meets": bool(interval.mean >= target),
        })  # fmt: skip
    return out


def write_rows(path: str | os.PathLike[str], rows: Sequence[dict[str, Any]]) -> None:
    """The per-seed rows as CSV."""
    columns = list(rows[0]) if rows else COLUMNS
    with atomic.atomic_file(Path(path), "w", newline="") as handle:
        writer = csv.DictWriter(handle, columns)
        writer.writeheader()
        writer.writerows(rows)


# ------------------------------------------------------------------------------ outputs

#: The page's table sits between these lines (the rest of the page is written by hand).
TABLE_START, TABLE_END = "<!-- anyenv-table:start -->", "<!-- anyenv-table:end -->"


def render_table(summary: Sequence[dict[str, Any]], target: float = 0.8) -> str:
    """The suite's Markdown table from :func:`summarise`'s rows."""
    lines = [
        "| environment | covers | rule | random | policy (mean) | score [95 % CI] | ≥ 0.8 |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in summary:
        interval = f"{r['score']:.2f} [{r['low']:.2f}, {r['high']:.2f}]"
        lines.append(
            f"| `{r['env_id']}` | {r['kind']} | {r['rule']:.3g} | {r['random']:.3g} | "
            f"{r['policy']:.3g} | {interval} | {'yes' if r['meets'] else 'no'} |"
        )
    met = sum(r["meets"] for r in summary)
    lines += ["", f"{met} of {len(summary)} environments reach a mean score of {target}."]
    return "\n".join(lines)


def plot(rows: Sequence[dict[str, Any]], summary: Sequence[dict[str, Any]], path: Path) -> Path:
    """Each environment's mean score with its interval and its seeds, against 0.8 and 1."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, ax = plt.subplots(figsize=(7.5, 0.45 * len(summary) + 1.4))
    for i, r in enumerate(summary):
        seeds = [float(x["score"]) for x in rows if x["env_id"] == r["env_id"]]
        ax.errorbar(r["score"], i, xerr=[[r["score"] - r["low"]], [r["high"] - r["score"]]],
                    fmt="o", color="C0", capsize=3)  # fmt: skip
        ax.scatter(seeds, [i + 0.18] * len(seeds), s=10, color="C1", alpha=0.7)
    ax.axvline(0.8, color="grey", ls="--", lw=1)
    ax.axvline(1.0, color="grey", lw=1)
    ax.set_yticks(range(len(summary)), [r["env_id"] for r in summary])
    ax.invert_yaxis()
    ax.set_xlabel("score: share of the rule's own performance (1 = the rule, 0 = random)")
    ax.set_title("Policy alone after 20 teaching episodes (defaults, calibrated e)")
    figure.tight_layout()
    atomic.save_figure(figure, path, dpi=110)
    plt.close(figure)
    return path


def write_outputs(
    rows: Sequence[dict[str, Any]],
    data: str | os.PathLike[str],
    *,
    page: str | os.PathLike[str] | None = None,
    figure: str | os.PathLike[str] | None = None,
    command: str | None = None,
) -> list[Path]:
    """The suite's tables, record, figure and page table.

    ``runs.csv``, ``summary.csv`` and ``suite.json`` (the command, commit and machine) go
    into ``data``; the figure into ``figure``; the table into ``page``.
    """
    data = Path(data)
    data.mkdir(parents=True, exist_ok=True)
    summary = summarise(rows)
    write_rows(data / "runs.csv", rows)
    write_rows(data / "summary.csv", summary)
    record = {
        "command": command,
        **provenance.commit(),
        "source_digest": provenance.source_digest(),
        "fingerprint": provenance.fingerprint(),
    }
    atomic.write_json(data / "suite.json", record)
    written = [data / "runs.csv", data / "summary.csv", data / "suite.json"]
    if figure is not None:
        Path(figure).parent.mkdir(parents=True, exist_ok=True)
        written.append(plot(rows, summary, Path(figure)))
    if page is not None:
        written.append(insert_table(Path(page), render_table(summary)))
    return written


def insert_table(
    page: Path, table: str, markers: tuple[str, str] = (TABLE_START, TABLE_END)
) -> Path:
    """Replace what stands between the table markers of ``page`` with ``table``."""
    text = page.read_text()
    first, last = markers
    start, end = text.find(first), text.find(last)
    if start < 0 or end < start:
        raise ValueError(f"{page} has no {first} ... {last} lines for the table")
    new = text[: start + len(first)] + "\n" + table + "\n" + text[end:]
    atomic.write_text(page, new)
    return page


def read_rows(path: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """Rows written by :func:`write_rows`, numbers as floats."""
    with Path(path).open(newline="") as handle:
        rows = list(csv.DictReader(handle))
    for row in rows:
        for key, value in row.items():
            try:
                row[key] = float(value)
            except (TypeError, ValueError):
                pass
    return rows


# ------------------------------------------------------------------------------ measurements

#: The page's second table sits between these lines.
COMPARE_START, COMPARE_END = "<!-- anyenv-comparisons:start -->", "<!-- anyenv-comparisons:end -->"
#: The measured changes: (change, baseline rows, rows with the change), files relative to
#: the suite's data folder; every environment both files hold is compared, seed by seed.
_PREVIOUS = "measurements/previous-defaults/runs.csv"  # e = 3x, the fixed 500-step phase
MEASUREMENTS = (
    ("self-sizing phase and calibrated e (not 3×, 500 steps)", _PREVIOUS, "runs.csv"),
    ("self-sizing phase (not 500 steps), e = 3×", _PREVIOUS, "measurements/sizing-e3x/runs.csv"),
    ("keep_exploring (not off)", "runs.csv", "measurements/keep-exploring/runs.csv"),
    ("e = 1× one step's change (not 3×)", "measurements/e3x/runs.csv", "measurements/e1x/runs.csv"),
    ("e = 0.3× one step's change (not 3×)", _PREVIOUS, "measurements/ip-e0.3x/runs.csv"),
    ("e = 1× one step's change (not 3×)", _PREVIOUS, "measurements/ip-e1x/runs.csv"),
    ("policy_hidden (64, 64)", _PREVIOUS, "measurements/policy64/runs.csv"),
    ("learning_rate 1e-3", _PREVIOUS, "measurements/lr1e-3/runs.csv"),
    ("t_update 2", _PREVIOUS, "measurements/t_update2/runs.csv"),
    ("n_exploration_steps 2000", _PREVIOUS, "measurements/explore2000/runs.csv"),
    ("policy_hidden (64, 64) and n_exploration_steps 2000", _PREVIOUS,
     "measurements/policy64-explore2000/runs.csv"),
)  # fmt: skip


def render_comparisons(data: str | os.PathLike[str]) -> str:
    """The Markdown table of :data:`MEASUREMENTS`: arm − baseline of the score, by seed."""
    data = Path(data)
    lines = [
        "| change | environment | seeds | without | with | difference [95 % CI] | better |",
        "|---|---|---|---|---|---|---|",
    ]
    for change, before, after in MEASUREMENTS:
        base, arm = read_rows(data / before), read_rows(data / after)
        for env_id in dict.fromkeys(r["env_id"] for r in arm):
            a = {int(r["seed"]): float(r["score"]) for r in base if r["env_id"] == env_id}
            b = {int(r["seed"]): float(r["score"]) for r in arm if r["env_id"] == env_id}
            d = paired_difference(a, b)
            if d is None:
                continue
            mean_a, mean_b = np.mean([a[s] for s in b if s in a]), np.mean(list(b.values()))
            lines.append(
                f"| {change} | `{env_id}` | {d.n} | {mean_a:.2f} | {mean_b:.2f} | "
                f"{d.mean:+.2f} [{d.low:+.2f}, {d.high:+.2f}] | {d.better}/{d.n} |"
            )
    return "\n".join(lines)
