"""Benchmark of the selectors on a known model (``tips-gym bench --selection``).

The model is a fixed random MLP wrapped as a :class:`~tips_gym.core.models.ForwardDynamicsModel`
(10-D state, 64×64 hidden units, the action's input weights tripled so that the map
is clearly nonlinear in the action), with feedback on the first three state
dimensions. Each problem draws a state ``s`` and a hidden action ``a*`` uniformly in
``[-1, 1]^d`` and asks for ``g_des = g(f(s, a*))``: the desired coordinates are
realisable by construction, so the best achievable selection error is exactly 0.
Reported per selector and action dimension: the selection error
``‖g(f(s, a_sel)) − g_des‖`` (its excess over the optimum, which is 0), the same
divided by the mean error of a uniform random action on that problem (0 is the
optimum, 1 is no better than chance), and the wall time per selection on one torch
thread.
"""

from __future__ import annotations

import datetime
import json
import os
import platform
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from gymnasium import spaces

from tips_gym.core.actions import make_codec
from tips_gym.core.atomic import save_figure, write_json
from tips_gym.core.models import ForwardDynamicsModel
from tips_gym.core.selection import GradientSelector, Selector, make_selector, torch_coordinates
from tips_gym.core.spaces import FeedbackSpace

__all__ = ["DIMENSIONS", "SELECTORS", "format_table", "known_model", "plot", "run_benchmark"]

DIMENSIONS = (2, 4, 7, 14)
"""Action dimensions benchmarked."""

STATE_DIM, FEEDBACK_INDICES = 10, (0, 1, 2)
"""The known model's state size and the feedback coordinates (x-y-z like)."""

SELECTORS: dict[str, dict[str, Any]] = {
    "uniform N_a=1000": {"name": "uniform", "n_samples": 1000},
    "uniform N_a=10000": {"name": "uniform", "n_samples": 10000},
    "cem": {"name": "cem"},
    "gradient": {"name": "gradient"},
}
"""Label -> selector settings (defaults of TIPSWrapper where not given)."""

CEM_DEFAULTS = {"population": 100, "iterations": 10, "elites": 10}
"""TIPSWrapper's defaults (``cem_population``, ``cem_iterations``, ``cem_elites``)."""

GRADIENT_DEFAULTS = {"starts": 16, "steps": 10, "step_size": 0.1}
"""TIPSWrapper's defaults (``gradient_starts``, ``gradient_steps``, ``gradient_step_size``)."""


def known_model(action_dim: int, seed: int = 0) -> ForwardDynamicsModel:
    """The fixed random MLP ``s' = s + net(s, a)`` (identity normalisers)."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        fdm = ForwardDynamicsModel(STATE_DIM, action_dim, (64, 64))
    first = fdm.net[0]
    assert isinstance(first, torch.nn.Linear)
    with torch.no_grad():
        first.weight[:, STATE_DIM:] *= 3.0
    fdm.requires_grad_(False)
    return fdm


def _selector(label: str, action_dim: int, generator: torch.Generator) -> Selector:
    box = spaces.Box(-1.0, 1.0, (action_dim,), np.float32)
    obs_space = spaces.Box(-np.inf, np.inf, (STATE_DIM,), np.float32)
    space = FeedbackSpace.from_indices(list(FEEDBACK_INDICES))
    columns = np.asarray(FEEDBACK_INDICES)
    settings = dict(SELECTORS[label])
    return make_selector(
        settings.pop("name"),
        make_codec(box),
        lambda flat: flat[:, columns].astype(np.float64),
        generator,
        differentiable=torch_coordinates(obs_space, space),
        cem=CEM_DEFAULTS,
        gradient=GRADIENT_DEFAULTS,
        **settings,
    )


@torch.no_grad()
def _problems(fdm: ForwardDynamicsModel, n: int, rng: np.random.Generator) -> list[dict[str, Any]]:
    dim = fdm.config["action_dim"]
    out = []
    for _ in range(n):
        obs = torch.as_tensor(rng.normal(size=(1, STATE_DIM)), dtype=torch.float32)
        hidden = torch.as_tensor(rng.uniform(-1, 1, size=(1, dim)), dtype=torch.float32)
        desired = fdm.predict(obs, hidden)[0, list(FEEDBACK_INDICES)].double().numpy()
        random = torch.as_tensor(rng.uniform(-1, 1, size=(1000, dim)), dtype=torch.float32)
        g = fdm.predict(obs.expand(1000, -1), random)[:, list(FEEDBACK_INDICES)].double().numpy()
        chance = float(np.linalg.norm(g - desired, axis=1).mean())
        out.append({"obs": obs, "desired": desired, "chance": chance})
    return out


def _measure(label: str, fdm: ForwardDynamicsModel, problems: list[dict[str, Any]]) -> dict:
    dim = fdm.config["action_dim"]
    select = _selector(label, dim, torch.Generator().manual_seed(dim))
    for problem in problems[:3]:  # warm-up
        select(fdm, problem["obs"], problem["desired"])
    errors, relative, times = [], [], []
    for problem in problems:
        start = time.perf_counter()
        chosen = select(fdm, problem["obs"], problem["desired"])
        times.append(time.perf_counter() - start)
        with torch.no_grad():
            action = torch.as_tensor(chosen.action[None])
            g = fdm.predict(problem["obs"], action)[0, list(FEEDBACK_INDICES)].double().numpy()
        error = float(np.linalg.norm(g - problem["desired"]))
        errors.append(error)
        relative.append(error / problem["chance"])
    return {
        "selector": label,
        "action_dim": dim,
        "problems": len(problems),
        "error_mean": float(np.mean(errors)),
        "error_median": float(np.median(errors)),
        "relative_error_mean": float(np.mean(relative)),
        "relative_error_median": float(np.median(relative)),
        "ms_median": float(np.median(times) * 1e3),
        "ms_mean": float(np.mean(times) * 1e3),
        "fdm_evaluations": _evaluations(label),
    }


def _evaluations(label: str) -> int:
    settings = SELECTORS[label]
    if settings["name"] == "uniform":
        return int(settings["n_samples"])
    if settings["name"] == "cem":
        return CEM_DEFAULTS["population"] * CEM_DEFAULTS["iterations"]
    starts, steps = int(GRADIENT_DEFAULTS["starts"]), int(GRADIENT_DEFAULTS["steps"])
    return starts * (GradientSelector.SCREEN + steps + 1)


def run_benchmark(
    dims: Sequence[int] = DIMENSIONS,
    problems: int = 50,
    seed: int = 0,
    out: str | os.PathLike[str] | None = None,
) -> dict[str, Any]:
    """Measure every selector on ``problems`` realisable problems per action dimension."""
    torch.set_num_threads(1)
    rows = []
    for dim in dims:
        fdm = known_model(dim, seed)
        batch = _problems(fdm, problems, np.random.default_rng(seed + dim))
        rows += [_measure(label, fdm, batch) for label in SELECTORS]
    result = {
        "benchmark": "tips_gym selection",
        "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "machine": {
            "python": platform.python_version(),
            "torch": torch.__version__,
            "processor": platform.processor() or platform.machine(),
            "torch_threads": torch.get_num_threads(),
        },
        "model": {"state_dim": STATE_DIM, "hidden": [64, 64], "feedback": list(FEEDBACK_INDICES)},
        "settings": {"cem": CEM_DEFAULTS, "gradient": GRADIENT_DEFAULTS, "seed": seed},
        "notes": {
            "error": "‖g(f(s, a_sel)) − g_des‖; the optimum is 0 (g_des = g(f(s, a*)))",
            "relative_error": "error / mean error of a uniform random action on the problem",
            "ms": "wall time of one selection, one torch thread",
        },
        "rows": rows,
    }
    if out is not None:
        Path(out).parent.mkdir(parents=True, exist_ok=True)
        write_json(Path(out), result)
    return result


def format_table(result: dict[str, Any]) -> str:
    """A Markdown table of the benchmark rows."""
    lines = [
        "| action dim | selector | FDM evals | error (optimum 0) | relative error "
        "| ms / selection |",
        "|---:|---|---:|---:|---:|---:|",
    ]
    for row in result["rows"]:
        lines.append(
            f"| {row['action_dim']} | {row['selector']} | {row['fdm_evaluations']} | "
            f"{row['error_mean']:.2e} | {row['relative_error_mean']:.4f} | "
            f"{row['ms_median']:.2f} |"
        )
    return "\n".join(lines)


def plot(result: dict[str, Any] | str | os.PathLike[str], path: str | os.PathLike[str]) -> Path:
    """Draw relative error and time per selection against action dimension into ``path``."""
    from matplotlib.figure import Figure  # no pyplot: the user's backend stays as it is

    data: dict[str, Any] = (
        result if isinstance(result, dict) else json.loads(Path(result).read_text())
    )
    fig = Figure(figsize=(10, 4))
    left, right = fig.subplots(1, 2)
    labels = list(dict.fromkeys(row["selector"] for row in data["rows"]))
    for label in labels:
        rows = [r for r in data["rows"] if r["selector"] == label]
        dims = [r["action_dim"] for r in rows]
        left.plot(dims, [r["relative_error_mean"] for r in rows], "o-", label=label)
        right.plot(dims, [r["ms_median"] for r in rows], "o-", label=label)
    left.set(
        xlabel="action dimension",
        ylabel="selection error / random action's",
        yscale="log",
        title="Selection error (optimum 0)",
    )
    right.set(
        xlabel="action dimension",
        ylabel="ms per selection (median)",
        title="Time per selection, one torch thread",
    )
    for ax in (left, right):
        ax.set_xticks(sorted({r["action_dim"] for r in data["rows"]}))
        ax.grid(alpha=0.3)
    left.legend()
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    save_figure(fig, path, dpi=110)
    return path
