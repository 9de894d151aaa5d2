"""TIPS's options measured against the paper's rule: paired arms over the same seeds.

Each :class:`Option` is a change to TIPS that the paper's rule leaves off (a wrapper
setting, a preset variant, a teacher's HOLD key). :func:`measure` teaches the baseline
arm (the preset as it is, with the paper's rule where the preset departs from it:
:data:`PAPER_RULE`) and each option's arm on the same tasks with the same seeds, and
:func:`paired_difference` compares them seed by seed: AUC20 (the mean policy-alone
normalised return over the 20 teaching episodes) and the final normalised return.

The seeds' and the differences' CSV files and the page are written by
:mod:`tips_gym.study.options_page`.

Folders: ``<out>/<teacher model>/<arm>/<env>/seed<k>/`` holds the run and a
``result.json``; a job whose ``result.json`` says ``ok`` is not run again, so the same
call continues after Ctrl-C. Arms with the same task and settings are run once and
shared (every option on Reacher is paired with the same baseline runs).
"""

from __future__ import annotations

import csv
import dataclasses
import json
import os
import shutil
import time
import traceback
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from contextlib import redirect_stderr, redirect_stdout
from dataclasses import asdict, dataclass, field
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np

from tips_gym import presets, runs
from tips_gym.core import atomic
from tips_gym.core.config import TIPSConfig
from tips_gym.core.parent_watch import exit_with_parent
from tips_gym.runs.folder import METRICS_FILE, read_metrics
from tips_gym.runs.labels import LABELS_FILE
from tips_gym.study.paired import PairedDifference, paired_difference
from tips_gym.study.reproduce import DEFAULT_EVAL_EPISODES, FINAL_EVAL_EPISODES, FINAL_EVAL_SEED
from tips_gym.tasks.fair import VELOCITY_ID, fair_state_teacher
from tips_gym.tasks.lunar_lander import AUTHORS_RULES
from tips_gym.tasks.reacher import HELD_STEPS, ONE_STEP

__all__ = [
    "MEASURES",
    "OPTIONS",
    "PAPER_RULE",
    "TEACHER_MODELS",
    "Arm",
    "Option",
    "arm_settings",
    "arms",
    "check",
    "compare",
    "finished_results",
    "label_agreement",
    "measure",
    "run_arm",
]

CARTPOLE, REACHER, LUNAR = "CartPole-v1", "TIPS/ReacherFixedTarget-v0", "LunarLanderContinuous-v3"
#: The paper's rule where a preset departs from it: each arm on the task (the baseline
#: too) starts from these settings, so that an option is measured against the paper.
#: Reacher's preset holds 5 steps (``held-5``); its options keep the one-step rule.
PAPER_RULE: dict[str, dict[str, Any]] = {REACHER: dict(ONE_STEP)}
#: The simulated teachers an option is measured with (see :mod:`tips_gym.tasks.fair`).
TEACHER_MODELS = ("fair", "oracle")
#: The compared measures: result key -> label (``agreement``: the label agreement, the
#: share of checked feedback steps where the FDM chose what the true dynamics would).
MEASURES = {"auc_20": "AUC20", "final_normalised_return": "final", "label_agreement": "agreement"}
#: The share of each run's feedback steps checked for label quality (``label_share``).
LABEL_SHARE = 0.1
#: The FDM ensemble's size of the ``ensemble`` option.
ENSEMBLE = 5
#: The horizons measured on Reacher's fingertip position (``horizon-<H>``).
HORIZONS = (3, 5, 10)
#: The held steps of the ``held-<H>`` options: the horizon, with ``e`` grown to match.
HELD = (5,)
#: Teaching episodes of every arm (the study's).
EPISODES = 20
#: The fair teacher's HOLD band on Reacher: 2 cm from the target in x and y.
HOLD_BAND = 0.02


@dataclass(frozen=True)
class Arm:
    """One way of teaching a task: what the runs of one arm share.

    Attributes:
        task: The task the arm is measured on (a study env id).
        env_id: The preset taught (``task`` itself, or a preset variant of it).
        overrides: Wrapper settings replacing the preset's.
        hold: The fair state teacher's HOLD band (``None``: no HOLD key).
        perfect_model: TIPS chooses with the true dynamics instead of its FDM
            (``runs.teach(perfect_model=True)``).

    """

    task: str
    env_id: str
    overrides: dict[str, Any] = field(default_factory=dict)
    hold: float | None = None
    perfect_model: bool = False

    @property
    def name(self) -> str:
        """A folder name that says what differs from the preset (``baseline``: nothing)."""
        parts = [] if self.env_id == self.task else [self.env_id.split("/")[-1]]
        parts += [f"{k}={_short(v)}" for k, v in sorted(self.overrides.items())]
        parts += [] if self.hold is None else [f"hold={self.hold:g}"]
        parts += ["perfect_model"] if self.perfect_model else []
        return "-".join(parts) or "baseline"


def _short(value: Any) -> str:
    if isinstance(value, list):
        return "+".join(str(v) for v in value)
    return str(value)


@dataclass(frozen=True)
class Option:
    """One option: the tasks it is measured on and the arm that turns it on.

    Attributes:
        name: The command line's name for it.
        title: What it is, in a line.
        tasks: The tasks where it matters.
        arm: ``task -> Arm`` with the option on.
        teachers: The teacher models it can be measured with.
        deviation: What it changes relative to the paper or the authors' code.
        preset: The tasks whose preset has it on (measured from :data:`PAPER_RULE`).

    """

    name: str
    title: str
    tasks: tuple[str, ...]
    arm: Callable[[str], Arm]
    teachers: tuple[str, ...] = TEACHER_MODELS
    deviation: str = ""
    preset: tuple[str, ...] = ()


def _velocity(task: str) -> Arm:
    return Arm(task, VELOCITY_ID)


def _paper_rules(task: str) -> Arm:
    """The preset without the authors' rules: TIPSConfig's defaults for each of them."""
    defaults = {f.name: f.default for f in dataclasses.fields(TIPSConfig)}
    rules = {name: defaults[name] for name in AUTHORS_RULES}
    return Arm(task, task, {k: list(v) if isinstance(v, tuple) else v for k, v in rules.items()})


def _zero_init(task: str) -> Arm:
    return Arm(task, task, {"policy_init_scale": 0.01})


def _full_batches(task: str) -> Arm:
    return Arm(task, task, {"full_batches": True})


def _hold(task: str) -> Arm:
    return Arm(task, task, hold=HOLD_BAND)


#: The authors' exploration schedule on Reacher: a new random action every 3rd step and,
#: between, the neutral action (zero torque). LunarLander's preset has its own
#: (``AUTHORS_RULES``).
AUTHORS_EXPLORATION = {
    REACHER: {"exploration_period": 3, "exploration_between": "neutral"},
}
#: The authors' learning rate, one for the policy and the FDM on every task.
AUTHORS_LEARNING_RATE = 1e-3


def _exploration(task: str) -> Arm:
    return Arm(task, task, dict(AUTHORS_EXPLORATION[task]))


def _l1(task: str) -> Arm:
    return Arm(task, task, {"selection_norm": "l1"})


def _rates(task: str) -> Arm:
    rate = AUTHORS_LEARNING_RATE
    return Arm(task, task, {"learning_rate": rate, "fdm_learning_rate": rate})


def _raw(task: str) -> Arm:
    return Arm(task, task, {"normalise": False})


def _ensemble(task: str) -> Arm:
    return Arm(task, task, {"fdm_members": ENSEMBLE})


def _horizon(steps: int) -> Callable[[str], Arm]:
    return lambda task: Arm(task, task, {"horizon": steps})


def _held(steps: int, perfect_model: bool = False, **more: Any) -> Callable[[str], Arm]:
    """The ``held-<steps>`` arm, with ``more`` settings on top (another option's)."""

    def arm(task: str) -> Arm:
        one_step = {**presets.get(task).wrapper, **PAPER_RULE.get(task, {})}
        error = np.multiply(steps, one_step["error_constant"]).tolist()
        held = {"horizon": steps, "error_constant": error}  # e: one number or a list
        return Arm(task, task, {**held, **more}, perfect_model=perfect_model)

    return arm


def _perfect_model(task: str) -> Arm:
    return Arm(task, task, perfect_model=True)


def _held_option(steps: int) -> Option:
    return Option(
        f"held-{steps}",
        f"the FDM rolled {steps} steps holding each candidate, toward {steps} times one "
        f"step's `e` (`horizon={steps}`, `error_constant` x {steps})",
        (REACHER,),
        _held(steps),
        preset=(REACHER,) if steps == HELD_STEPS else (),
        deviation="The paper scores each candidate by the FDM's one-step prediction "
        "against `g(s) + h e`. The option asks what a person holding the key for "
        f"{steps} steps asks: the change of {steps} steps, `g(s) + h ({steps} e)`, scored "
        f"where the FDM ends after {steps} steps with the candidate held (the `horizon-H` "
        "options keep `e`, a target that the arm's own motion over the held steps "
        "passes).",
    )


def _horizon_option(steps: int) -> Option:
    return Option(
        f"horizon-{steps}",
        f"the FDM rolled {steps} steps holding each candidate (`horizon={steps}`)",
        (REACHER,),
        _horizon(steps),
        deviation="The paper scores each candidate by the FDM's one-step prediction; "
        "one torque step barely moves Reacher's fingertip. The option rolls the FDM "
        f"{steps} steps with the candidate held (a person holding a key) and scores "
        "where that ends; the agreement checks it against the true dynamics' choice over "
        "the same held steps.",
    )


#: The options, by name: the measured gains first, then the authors' code's differences.
OPTIONS: dict[str, Option] = {
    o.name: o
    for o in (
        Option(
            "velocity",
            "Reacher feedback on the fingertip velocity (e = 0.1 m/s, threshold 0.08 m/s)",
            (REACHER,),
            _velocity,
            deviation="The paper gives Reacher feedback on the fingertip position; one "
            "step barely moves it. The preset variant `TIPS/ReacherFixedTargetVelocity-v0` "
            "gives feedback on the fingertip velocity, which a torque changes within a step.",
        ),
        Option(
            "paper-rules",
            "LunarLander by the paper's text alone, without the authors' rules its preset follows",
            (LUNAR,),
            _paper_rules,
            deviation="Where the paper's text is silent the LunarLander preset follows the "
            "authors' code (`AUTHORS_RULES`): a velocity without feedback targets 0, "
            "'down' alone fires no engine, five policy steps per update once D holds a "
            "batch, exploration actions held 5 steps, the L1 norm and raw states. The "
            "option takes the paper's `g(s) + h e` for every feedback, chosen by the "
            "model, one policy step per update from the first demonstration, a new "
            "exploration action every step, the Euclidean norm and standardised inputs.",
        ),
        Option(
            "zero-init",
            "policy initialised near zero output (`policy_init_scale=0.01`)",
            (REACHER, CARTPOLE),
            _zero_init,
            deviation="The authors' untrained policy outputs about 0; torch's "
            "initialisation does not. `policy_init_scale=0.01` scales the output layer.",
        ),
        Option(
            "full-batches",
            "batch updates only once D holds a batch (`full_batches=True`)",
            (REACHER, CARTPOLE),
            _full_batches,
            deviation="The authors update on batches only once D holds a full batch; "
            "the default trains on a batch of what D holds from the first demonstration.",
        ),
        Option(
            "hold",
            f"a HOLD key: the fair teacher presses it within {100 * HOLD_BAND:g} cm of the "
            "target when the arm moves away",
            (REACHER,),
            _hold,
            teachers=("fair",),
            deviation="The authors' Reacher interface has a HOLD key (keep the state "
            "here), the paper none. `Control.HOLD` (KeyboardFeedback's `hold_key`, the "
            "fair teacher's `hold`) makes TIPS realise `g_des = g(s)`.",
        ),
        Option(
            "exploration",
            "the authors' exploration schedule on Reacher: a random action every 3rd "
            "step, zero torque between",
            (REACHER,),
            _exploration,
            deviation="The Reacher preset explores with a new random action at every "
            "step; the authors' Reacher draws one every 3rd step with zero torque between "
            "(`exploration_period`, `exploration_between`; the LunarLander preset holds "
            "each for 5 steps, as the authors' LunarLander).",
        ),
        Option(
            "l1",
            "the L1 selection norm (`selection_norm='l1'`)",
            (REACHER,),
            _l1,
            deviation="The Reacher preset chooses the candidate nearest `g_des` in the "
            "Euclidean norm; the authors' code (and the LunarLander preset) uses the sum "
            "of absolute differences.",
        ),
        Option(
            "rates",
            f"the authors' learning rate, {AUTHORS_LEARNING_RATE:g} for the policy and the FDM",
            (REACHER, LUNAR, CARTPOLE),
            _rates,
            deviation="The presets' Adam learning rates are Table 1's 0.005 for the policy "
            "and 0.001 for the FDM; the authors' code uses 0.001 for both.",
        ),
        Option(
            "raw-inputs",
            "no input normalisation (`normalise=False`)",
            (REACHER,),
            _raw,
            deviation="The Reacher preset standardises the FDM's and the policy's input "
            "states (and the FDM's target state changes) with the exploration's "
            "statistics; the authors' networks (and the LunarLander preset's) see raw "
            "states (their FDM predicts the next state, not its change).",
        ),
        Option(
            "ensemble",
            f"an ensemble of {ENSEMBLE} FDMs, the candidate scored by their mean "
            f"(`fdm_members={ENSEMBLE}`)",
            (LUNAR, REACHER, CARTPOLE),
            _ensemble,
            deviation="The paper learns one FDM. The option learns "
            f"{ENSEMBLE} (each from its own initialisation, on its own bootstrap batches) "
            "and scores each "
            "candidate by their mean prediction.",
        ),
        *(_horizon_option(steps) for steps in HORIZONS),
        *(_held_option(steps) for steps in HELD),
        Option(
            f"held-{HELD_STEPS}-ensemble",
            f"`held-{HELD_STEPS}` (Reacher's preset) with an ensemble of {ENSEMBLE} FDMs, "
            f"the candidate scored by their mean (`fdm_members={ENSEMBLE}`)",
            (REACHER,),
            _held(HELD_STEPS, fdm_members=ENSEMBLE),
            teachers=("oracle",),
            deviation=f"The `ensemble` option on top of the `held-{HELD_STEPS}` rule that "
            "Reacher's preset follows: whether a model that chooses more often what the "
            "true dynamics would also teaches better where the preset already holds.",
        ),
        Option(
            f"held-{HELD_STEPS}-rates",
            f"`held-{HELD_STEPS}` (Reacher's preset) with the authors' learning rate, "
            f"{AUTHORS_LEARNING_RATE:g} for the policy and the FDM",
            (REACHER,),
            _held(
                HELD_STEPS,
                learning_rate=AUTHORS_LEARNING_RATE,
                fdm_learning_rate=AUTHORS_LEARNING_RATE,
            ),
            deviation=f"The `rates` option on top of the `held-{HELD_STEPS}` rule that "
            "Reacher's preset follows. Table 1's policy rate is 0.005; the FDM's is "
            "already 0.001, so only the policy learns more slowly.",
        ),
        Option(
            "perfect-model",
            "TIPS with a perfect model: each label chosen by the true dynamics among the "
            "same candidates (`runs.teach(perfect_model=True)`)",
            (REACHER, LUNAR),
            _perfect_model,
            teachers=("oracle",),
            deviation="Not a way to teach: the rule carried out without model error. The "
            "candidates are scored by the simulator's exact look-ahead instead of the FDM "
            "(the baseline's rule, the same candidates): what a better model can bring at "
            "most, as far as it brings the realised change nearer `g(s) + h e`. Its "
            "agreement is that of the FDM it does not use.",
        ),
        Option(
            f"held-{HELD_STEPS}-perfect-model",
            f"`held-{HELD_STEPS}` (Reacher's preset) with a perfect model: each label "
            f"chosen by the true dynamics over the {HELD_STEPS} held steps",
            (REACHER,),
            _held(HELD_STEPS, perfect_model=True),
            teachers=("oracle",),
            deviation="`perfect-model` on the rule that Reacher's preset follows.",
        ),
    )
}


def arms(options: Sequence[str], tasks: Sequence[str] | None = None) -> dict[str, list[Arm]]:
    """The arms to run: per option name (and ``"baseline"``), its arms on its tasks.

    Args:
        options: Names from :data:`OPTIONS`.
        tasks: Only these tasks (default: each option's own).

    Raises:
        ValueError: An unknown option or task, or an option with no task left.

    """
    unknown = [o for o in options if o not in OPTIONS]
    if unknown or not options:
        raise ValueError(f"unknown options {unknown or options}; choose from {list(OPTIONS)}")
    out: dict[str, list[Arm]] = {"baseline": []}
    for name in options:
        chosen = [t for t in OPTIONS[name].tasks if tasks is None or t in tasks]
        if not chosen:
            raise ValueError(
                f"option {name!r} is measured on {list(OPTIONS[name].tasks)}, none of the "
                f"tasks {list(tasks or [])}"
            )
        out[name] = [OPTIONS[name].arm(task) for task in chosen]
        out["baseline"] += [Arm(t, t) for t in chosen if Arm(t, t) not in out["baseline"]]
    return out


# ------------------------------------------------------------------------------ one run


def job_folder(out: Path, teacher_model: str, arm: Arm, seed: int) -> Path:
    """Where one run of ``arm`` writes."""
    return out / teacher_model / arm.name / arm.task.replace("/", "_") / f"seed{seed}"


def run_arm(
    arm: Arm, seed: int, teacher_model: str, folder: str | os.PathLike[str], *, quick: bool = False
) -> dict[str, Any]:
    """Teach ``arm`` with ``seed`` into ``folder`` and evaluate it; its ``result.json``.

    Never raises: an exception is recorded as ``status: failed`` with its traceback.
    ``quick``: 2 episodes after 200 exploration steps and 100 FDM updates (a smoke
    test, not a result).
    """
    folder = Path(folder)
    if folder.exists():
        shutil.rmtree(folder)
    folder.mkdir(parents=True)
    start = time.perf_counter()
    result: dict[str, Any] = {
        "arm": asdict(arm), "seed": seed, "teacher_model": teacher_model, "status": "ok",
        "auc_20": None, "final_normalised_return": None, "error": None,
    }  # fmt: skip
    try:
        with (folder / "log.txt").open("w") as log, redirect_stdout(log), redirect_stderr(log):
            result.update(_teach_and_evaluate(arm, seed, teacher_model, folder / "run", quick))
    except Exception as exc:
        result.update(
            status="failed", error=f"{type(exc).__name__}: {exc}", traceback=traceback.format_exc()
        )
    result["wall_seconds"] = time.perf_counter() - start
    atomic.write_json(folder / "result.json", result, default=str)
    return result


def arm_settings(arm: Arm) -> dict[str, Any]:
    """The wrapper settings ``arm`` replaces in its preset: the paper's rule, then its own.

    A preset variant (``env_id`` other than ``task``) keeps its own settings.
    """
    if arm.env_id != arm.task:
        return dict(arm.overrides)
    return {**PAPER_RULE.get(arm.task, {}), **arm.overrides}


def _teach_and_evaluate(
    arm: Arm, seed: int, teacher_model: str, run: Path, quick: bool
) -> dict[str, Any]:
    overrides = arm_settings(arm)
    if quick:
        overrides.update(n_exploration_steps=200, fdm_initial_updates=100)
    kwargs: dict[str, Any] = {"label_share": LABEL_SHARE}
    if arm.hold is not None:  # a teacher of the study's own: no label check
        kwargs.pop("label_share")
        kwargs["feedback"] = fair_state_teacher(
            presets.get(arm.env_id).make_env(), arm.env_id, "non_expert", seed + 7919,
            hold=arm.hold,
        )  # fmt: skip
    elif teacher_model != "oracle":
        kwargs["teacher_model"] = teacher_model
    episodes = 2 if quick else EPISODES
    path = runs.teach(
        arm.env_id, method="tips", teacher="non_expert", episodes=episodes, seed=seed, out=run,
        eval_episodes=1 if quick else DEFAULT_EVAL_EPISODES.get(arm.task, 5), quiet=True,
        overrides=overrides or None, figure=False, perfect_model=arm.perfect_model, **kwargs,
    )  # fmt: skip
    rows, _ = read_metrics(path / METRICS_FILE)
    curve = [float(r["eval_normalised_return"]) for r in rows]
    final = runs.evaluate(path, episodes=2 if quick else FINAL_EVAL_EPISODES, seed=FINAL_EVAL_SEED)
    return {
        "auc_20": sum(curve) / len(curve),
        "final_normalised_return": final["normalised_return"],
        "feedback_rate": sum(float(r["feedback_rate"]) for r in rows) / len(rows),
        "label_agreement": label_agreement(path),
    }


def label_agreement(run: Path) -> float | None:
    """The share of ``run``'s checked feedback steps where the FDM chose as the physics would.

    The episodes' agreements weighted by their checked steps (``labels.csv``); ``None``
    without a checked step.
    """
    try:
        with (run / LABELS_FILE).open(newline="") as handle:
            rows = [r for r in csv.DictReader(handle) if r["label_agreement"]]
    except OSError:
        return None
    steps = sum(int(r["label_steps"]) for r in rows)
    if not steps:
        return None
    return sum(int(r["label_steps"]) * float(r["label_agreement"]) for r in rows) / steps


def _worker(arm: dict[str, Any], seed: int, teacher_model: str, folder: str, quick: bool) -> Any:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import torch

    torch.set_num_threads(1)
    return run_arm(Arm(**arm), seed, teacher_model, folder, quick=quick)


def _finished(folder: Path) -> dict[str, Any] | None:
    path = folder / "result.json"
    try:
        result: dict[str, Any] = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return result if result.get("status") == "ok" else None


# ------------------------------------------------------------------------------ the study


def measure(
    options: Sequence[str],
    *,
    teacher_models: Sequence[str] = ("fair",),
    seeds: int = 10,
    workers: int = 1,
    out: str | os.PathLike[str] = "runs/options",
    tasks: Sequence[str] | None = None,
    quick: bool = False,
    echo: Callable[[str], None] = print,
) -> list[dict[str, Any]]:
    """Run every arm of ``options`` (and the baselines) with seeds ``0 .. seeds - 1``.

    Finished runs (``result.json`` with ``status: ok``) are reused. Returns every
    result, failed ones included.

    Raises:
        ValueError: Unknown options, tasks or teacher models; counts below 1.

    """
    plan = check(options, teacher_models, seeds, workers, tasks)
    todo = _todo(plan, teacher_models, seeds, Path(out).absolute())
    results, pending = [], []
    for job in todo:
        done = _finished(job[3])
        (results.append(done) if done is not None else pending.append(job))
    echo(f"{len(todo)} runs: {len(results)} finished before, {len(pending)} to run")
    with ProcessPoolExecutor(
        workers,
        mp_context=get_context("spawn"),
        initializer=exit_with_parent,
        initargs=(os.getpid(),),
    ) as pool:
        futures = [pool.submit(_worker, asdict(a), s, m, str(f), quick) for a, s, m, f in pending]
        for future in as_completed(futures):
            result = future.result()
            results.append(result)
            echo(
                f"{result['teacher_model']} {Arm(**result['arm']).name} {result['arm']['task']} "
                f"seed {result['seed']}: {result['status']} AUC20 {result['auc_20']} "
                f"({result['wall_seconds']:.0f} s)"
            )
    return results


def check(
    options: Sequence[str],
    teacher_models: Sequence[str],
    seeds: int,
    workers: int,
    tasks: Sequence[str] | None = None,
) -> dict[str, list[Arm]]:
    """Refuse bad arguments of :func:`measure` (before anything is written); the arms.

    Raises:
        ValueError: Naming the bad value and what is accepted.

    """
    for name, value in (("seeds", seeds), ("workers", workers)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f"{name} must be an int >= 1, got {value!r}")
    bad = [t for t in teacher_models if t not in TEACHER_MODELS]
    if bad or not teacher_models:
        raise ValueError(
            f"unknown teacher models {bad or list(teacher_models)}; choose from "
            f"{list(TEACHER_MODELS)}"
        )
    return arms(options, tasks)


def _todo(
    plan: dict[str, list[Arm]], teacher_models: Sequence[str], seeds: int, root: Path
) -> list[tuple[Arm, int, str, Path]]:
    """The runs in the order they start: option by option as given, seed by seed.

    Each option's run comes right after the baseline's of that seed (so that, stopped
    early, the finished runs make pairs); a baseline run is queued once.
    """
    todo: list[tuple[Arm, int, str, Path]] = []
    queued: set[Path] = set()
    for model in teacher_models:
        for name, group in plan.items():
            if name == "baseline" or model not in OPTIONS[name].teachers:
                continue
            for arm in group:
                for seed in range(seeds):
                    for each in (Arm(arm.task, arm.task), arm):
                        folder = job_folder(root, model, each, seed)
                        if folder not in queued:
                            queued.add(folder)
                            todo.append((each, seed, model, folder))
    return todo


def finished_results(out: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """Every finished run's ``result.json`` below ``out`` (for a report without running)."""
    found = (_finished(path.parent) for path in sorted(Path(out).glob("**/seed*/result.json")))
    return [r for r in found if r is not None]


def compare(results: Sequence[dict[str, Any]], options: Sequence[str]) -> list[dict[str, Any]]:
    """Per option, task, teacher model and measure: the paired difference option - baseline."""
    by: dict[tuple[str, str, str], dict[int, float | None]] = {}
    for r in results:
        if r.get("status") != "ok":
            continue
        arm = Arm(**r["arm"])
        for key in MEASURES:
            by.setdefault((r["teacher_model"], arm.name + "|" + arm.task, key), {})[
                int(r["seed"])
            ] = r.get(key)
    rows = []
    for model in TEACHER_MODELS:
        for name, group in arms(options).items():
            if name == "baseline" or model not in OPTIONS[name].teachers:
                continue
            for arm in group:
                for key, label in MEASURES.items():
                    base = by.get((model, f"baseline|{arm.task}", key), {})
                    on = by.get((model, f"{arm.name}|{arm.task}", key), {})
                    diff = paired_difference(base, on)
                    if diff is not None:
                        rows.append(_row(name, model, arm, label, base, on, diff))
    return rows


def _row(
    option: str,
    model: str,
    arm: Arm,
    label: str,
    base: dict[int, float | None],
    on: dict[int, float | None],
    diff: PairedDifference,
) -> dict[str, Any]:
    seeds = [s for s in sorted(set(base) & set(on)) if base[s] is not None and on[s] is not None]
    mean = lambda d: sum(float(d[s]) for s in seeds) / len(seeds)  # noqa: E731
    return {
        "option": option, "teacher_model": model, "task": arm.task, "arm": arm.name,
        "measure": label, "n": diff.n, "baseline": mean(base), "with_option": mean(on),
        "difference": diff.mean, "low": diff.low, "high": diff.high,
        "better": diff.better, "worse": diff.worse,
    }  # fmt: skip
