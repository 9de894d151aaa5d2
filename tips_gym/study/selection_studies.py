"""Measured studies of the selection options: horizon on CartPole, exploration strategies.

* :func:`cartpole_angle_study`: CartPole taught with feedback on the pole **angle** and
  ``horizon=H``, against the preset (the pole tip's velocity, ``horizon=1``). The
  simulated teacher of the angle looks ``H`` steps ahead with the action held
  (:class:`HeldActionLookahead`): one step ahead, Gymnasium's explicit Euler leaves the
  angle the same for both actions, so a one-step teacher would never say anything.
* :func:`exploration_study`: FDM validation error on held-out random transitions
  against the number of exploration samples, for ``exploration="random"`` and
  ``"disagreement"``.

Each returns a JSON-able dict; :func:`plot_exploration` draws the curves.
"""

from __future__ import annotations

import copy
import json
import os
import time
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from tips_gym import presets
from tips_gym.core import atomic
from tips_gym.core.actions import make_codec
from tips_gym.core.buffers import ExperienceBuffer
from tips_gym.core.ensemble import EnsembleDynamicsModel
from tips_gym.core.learners import DynamicsLearner
from tips_gym.core.protocol import NoFeedback
from tips_gym.core.spaces import FeedbackSpace
from tips_gym.core.wrapper import TIPSWrapper
from tips_gym.feedback.teachers import StateTeacher
from tips_gym.study import selection_bench

__all__ = [
    "HeldActionLookahead",
    "cartpole_angle_study",
    "exploration_study",
    "plot_exploration",
    "reach_study",
    "teach_and_evaluate",
]


class HeldActionLookahead:
    """Where ``steps`` steps with one action held would take a classic-control env.

    Copies ``state`` and ``steps_beyond_terminated`` of ``env.unwrapped``, steps it
    ``steps`` times and restores both (and the env's RNG).

    Args:
        env: A classic-control env (or a wrapper around one).
        steps: Steps to look ahead, at least 1.

    Example:
        >>> env = gym.make("CartPole-v1")
        >>> _ = env.reset(seed=0)
        >>> before = env.unwrapped.state.copy()
        >>> HeldActionLookahead(env, 2)(1).shape
        (4,)
        >>> bool((env.unwrapped.state == before).all())
        True

    """

    def __init__(self, env: gym.Env[Any, Any], steps: int) -> None:
        if not isinstance(steps, int) or steps < 1:
            raise ValueError(f"steps must be an int >= 1, got {steps!r}")
        self.env, self.steps = env, steps

    def __call__(self, action: Any) -> Any:
        """The observation after ``steps`` steps with ``action``; the env is left unchanged."""
        inner = self.env.unwrapped
        saved = (copy.deepcopy(inner.state), getattr(inner, "steps_beyond_terminated", None))  # type: ignore[attr-defined]
        rng = copy.deepcopy(inner.np_random.bit_generator.state)
        try:
            for _ in range(self.steps):
                obs, *_ = inner.step(action)
        finally:
            inner.state, inner.steps_beyond_terminated = saved  # type: ignore[attr-defined]
            inner.np_random.bit_generator.state = rng
        return obs


def teach_and_evaluate(
    wrapper: TIPSWrapper,
    episodes: int,
    eval_env: gym.Env[Any, Any],
    *,
    eval_episodes: int = 5,
    seed: int = 0,
    success: Callable[[dict[str, Any]], bool] | None = None,
) -> dict[str, Any]:
    """Teach ``episodes`` episodes, then run the policy alone ``eval_episodes`` times."""
    returns, feedback = [], []
    for episode in range(episodes):
        obs, _ = wrapper.reset(seed=seed * 1000 + episode)
        done = False
        while not done:
            obs, _, terminated, truncated, _ = wrapper.step(wrapper.predict(obs)[0])
            done = terminated or truncated
        returns.append(float(wrapper.last_episode["return"]))
        feedback.append(float(wrapper.last_episode["feedback_rate"]))
    evaluation, successes = [], []
    for i in range(eval_episodes):
        obs, info = eval_env.reset(seed=10_000 + seed * 1000 + i)
        total, done = 0.0, False
        while not done:
            obs, reward, terminated, truncated, info = eval_env.step(wrapper.predict(obs)[0])
            total += float(reward)
            done = terminated or truncated
        evaluation.append(total)
        if success is not None:
            successes.append(bool(success(info)))
    out: dict[str, Any] = {
        "teaching_returns": returns,
        "feedback_rate": feedback,
        "eval_returns": evaluation,
    }
    if success is not None:
        out["eval_success"] = successes
    return out


def _angle_maker(horizon: int, noise: str) -> Callable[[int], TIPSWrapper]:
    return lambda seed: _angle_wrapper(horizon, seed, noise)


def _angle_wrapper(horizon: int, seed: int, noise: str) -> TIPSWrapper:
    env = gym.make("CartPole-v1")
    space = FeedbackSpace.from_indices([2], names=["pole_angle"])
    expert = presets.make_expert(env, "CartPole-v1")
    teacher = StateTeacher(
        env,
        expert,
        space,
        threshold=0.0,
        noise=noise,
        lookahead=HeldActionLookahead(env, max(horizon, 2)),
        seed=seed + 7919,
    )
    settings = {**presets.get("CartPole-v1").wrapper, "horizon": horizon}
    return TIPSWrapper(env, teacher, space, seed=seed, progress=False, **settings)


def cartpole_angle_study(
    horizons: Sequence[int] = (1, 2, 3),
    seeds: Sequence[int] = (0, 1, 2),
    episodes: int = 10,
    noise: str = "non_expert",
    out: str | os.PathLike[str] | None = None,
) -> dict[str, Any]:
    """Teach CartPole on the pole angle at each horizon, and the velocity preset at 1.

    Every configuration gets the same seeds, teacher noise and preset settings (Table 1:
    ``error_constant=0.1``, 10 candidates = both actions, 500 exploration steps).
    """
    torch.set_num_threads(1)
    rows = []
    configs: list[tuple[str, Callable[[int], TIPSWrapper]]] = [
        (
            "velocity (preset), horizon 1",
            lambda s: presets.make_wrapper("CartPole-v1", noise, seed=s, progress=False),
        ),
    ]
    configs += [(f"angle, horizon {h}", _angle_maker(h, noise)) for h in horizons]
    for label, make in configs:
        for seed in seeds:
            start = time.perf_counter()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)  # horizon 1: unrealisable
                result = teach_and_evaluate(
                    make(seed), episodes, gym.make("CartPole-v1"), seed=seed
                )
            rows.append(
                {"config": label, "seed": seed, "seconds": time.perf_counter() - start, **result}
            )
    result = {"study": "cartpole angle horizon", "episodes": episodes, "noise": noise, "rows": rows}
    _write(out, result)
    return result


def reach_study(
    selectors: Sequence[str] = ("cem", "uniform"),
    seeds: Sequence[int] = (0,),
    episodes: int = 30,
    eval_episodes: int = 20,
    noise: str = "non_expert",
    env_id: str = "TIPS/IiwaReach-v0",
    out: str | os.PathLike[str] | None = None,
    **overrides: Any,
) -> dict[str, Any]:
    """Teach a reaching task with each selector, then count successes of the policy alone.

    Every selector gets the same preset settings, seeds and teacher noise; only
    ``selector`` differs. Success is ``info["is_success"]`` at an episode's last step.
    """
    torch.set_num_threads(1)
    rows = []
    for selector in selectors:
        for seed in seeds:
            start = time.perf_counter()
            wrapper = presets.make_wrapper(
                env_id, noise, seed=seed, progress=False, selector=selector, **overrides
            )
            result = teach_and_evaluate(
                wrapper,
                episodes,
                presets.get(env_id).make_env(),
                eval_episodes=eval_episodes,
                seed=seed,
                success=lambda info: bool(info.get("is_success", False)),
            )
            rows.append(
                {
                    "selector": selector,
                    "seed": seed,
                    "seconds": time.perf_counter() - start,
                    "success_rate": float(np.mean(result["eval_success"])),
                    **result,
                }
            )
    result = {
        "study": "reach",
        "env_id": env_id,
        "episodes": episodes,
        "noise": noise,
        "eval_episodes": eval_episodes,
        "overrides": overrides,
        "rows": rows,
    }
    _write(out, result)
    return result


def _transitions(
    env: gym.Env[Any, Any], n: int, seed: int, flatten: Callable[[Any], np.ndarray]
) -> ExperienceBuffer:
    """``n`` uniform-random transitions (the held-out set), never across a reset."""
    codec = make_codec(env.action_space)
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    flat = flatten(obs)
    buffer = ExperienceBuffer(n, flat.size, codec.raw_dim)
    while len(buffer) < n and not buffer.full:
        action = codec.random(rng)
        obs, _, terminated, truncated, _ = env.step(action)
        nxt = flatten(obs)
        buffer.add(flat, codec.to_raw(action), nxt)
        if terminated or truncated:
            obs, _ = env.reset()
            nxt = flatten(obs)
        flat = nxt
    return buffer


def _validation_error(
    data: ExperienceBuffer, n: int, held_out: ExperienceBuffer, codec: Any, settings: dict[str, Any]
) -> float:
    """Train a fresh ensemble on the first ``n`` transitions; its error on ``held_out``.

    The error is the mean squared error of the predicted state change, each dimension
    divided by the held-out changes' std (the same scale for every strategy).
    """
    first = ExperienceBuffer(n, data.all().observations.shape[1], data.all().actions.shape[1])
    batch = data.all()
    for i in range(n):
        first.add(batch.observations[i], batch.actions[i], batch.next_observations[i])
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(settings["seed"])
        fdm = EnsembleDynamicsModel(
            first.all().observations.shape[1],
            codec.encoded_dim,
            settings["hidden"],
            members=settings["members"],
        )
    learner = DynamicsLearner(fdm, codec, settings["learning_rate"], settings["batch_size"])
    learner.fit_normalisers(first)
    learner.train(first, settings["updates"], np.random.default_rng(settings["seed"]))
    test = held_out.all()
    with torch.no_grad():
        obs = torch.as_tensor(test.observations)
        change = fdm.predict(obs, codec.encode(torch.as_tensor(test.actions))) - obs
    truth = test.next_observations - test.observations
    scale = np.where(truth.std(axis=0) > 1e-6, truth.std(axis=0), 1.0)
    return float((((change.numpy() - truth) / scale) ** 2).mean())


def exploration_study(
    env_id: str,
    samples: Sequence[int],
    seeds: Sequence[int] = (0, 1),
    *,
    members: int = 5,
    hidden: Sequence[int] = (64, 64),
    updates: int = 1500,
    held_out: int = 2000,
    make_env: Callable[[], gym.Env[Any, Any]] | None = None,
    wrapper_settings: dict[str, Any] | None = None,
    out: str | os.PathLike[str] | None = None,
) -> dict[str, Any]:
    """FDM validation error against exploration samples, random vs disagreement-seeking.

    For each strategy and seed one wrapper explores ``max(samples)`` steps
    (``exploration=...``, an ensemble of ``members``); then, for every ``n`` in
    ``samples``, a fresh ensemble is trained ``updates`` steps on the first ``n``
    transitions (what exploration with ``n_exploration_steps=n`` collects) and scored
    on ``held_out`` random transitions of other seeds.
    """
    torch.set_num_threads(1)
    make_env = make_env or (lambda: gym.make(env_id))
    rows = []
    for seed in seeds:
        env = make_env()
        wrapper = _explorer_wrapper(
            env, "random", seed, members, hidden, max(samples), wrapper_settings
        )
        test = _transitions(make_env(), held_out, 50_000 + seed, wrapper.realiser.flatten)
        for strategy in ("random", "disagreement"):
            wrapper = _explorer_wrapper(
                make_env(), strategy, seed, members, hidden, max(samples), wrapper_settings
            )
            start = time.perf_counter()
            wrapper.learn_model()
            seconds = time.perf_counter() - start
            settings = {
                "seed": seed,
                "hidden": list(hidden),
                "members": members,
                "learning_rate": 1e-3,
                "batch_size": 64,
                "updates": updates,
            }
            errors = [
                _validation_error(wrapper.experience, n, test, wrapper.realiser.codec, settings)
                for n in samples
            ]
            rows.append(
                {
                    "strategy": strategy,
                    "seed": seed,
                    "samples": list(samples),
                    "validation_error": errors,
                    "exploration_seconds": seconds,
                }
            )
    result = {
        "study": "exploration",
        "env_id": env_id,
        "members": members,
        "updates": updates,
        "held_out": held_out,
        "rows": rows,
    }
    _write(out, result)
    return result


def _explorer_wrapper(
    env: gym.Env[Any, Any],
    strategy: str,
    seed: int,
    members: int,
    hidden: Sequence[int],
    steps: int,
    extra: dict[str, Any] | None,
) -> TIPSWrapper:
    space = FeedbackSpace.from_indices([0])
    options = {
        "error_constant": 0.1, "n_action_samples": 32, "candidate_bounds": None, **(extra or {}),
    }  # fmt: skip
    return TIPSWrapper(
        env,
        NoFeedback(1),
        space,
        fdm_members=members,
        fdm_hidden=hidden,
        exploration=strategy,
        n_exploration_steps=steps,
        fdm_initial_updates=0,
        seed=seed,
        progress=False,
        **options,
    )


def samples_to_reach(row_random: dict[str, Any], row_other: dict[str, Any]) -> float | None:
    """Where ``row_other`` first reaches ``row_random``'s final validation error.

    Returns that sample count as a fraction of random's final one (``None``: never).
    """
    target = row_random["validation_error"][-1]
    for n, error in zip(row_other["samples"], row_other["validation_error"], strict=True):
        if error <= target:
            return n / row_random["samples"][-1]
    return None


def plot_exploration(
    results: Sequence[dict[str, Any] | str | os.PathLike[str]], path: str | os.PathLike[str]
) -> Path:
    """Validation error against samples, one panel per task, mean over seeds (thin: each)."""
    from matplotlib.figure import Figure  # no pyplot: the user's backend stays as it is
    from matplotlib.ticker import NullFormatter

    loaded = [r if isinstance(r, dict) else json.loads(Path(r).read_text()) for r in results]
    fig = Figure(figsize=(5 * len(loaded), 4))
    axes = fig.subplots(1, len(loaded), squeeze=False)
    for ax, result in zip(axes[0], loaded, strict=True):
        for strategy, colour in (("random", "tab:blue"), ("disagreement", "tab:orange")):
            rows = [r for r in result["rows"] if r["strategy"] == strategy]
            samples = rows[0]["samples"]
            curves = np.array([r["validation_error"] for r in rows])
            for curve in curves:
                ax.plot(samples, curve, color=colour, alpha=0.25, lw=1)
            ax.plot(samples, curves.mean(axis=0), "o-", color=colour, label=strategy)
        ax.set(
            xscale="log",
            yscale="log",
            xlabel="exploration samples",
            ylabel="FDM validation error (normalised MSE)",
            title=result["env_id"],
        )
        ax.set_xticks(samples, [str(n) for n in samples])
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.grid(alpha=0.3)
        ax.legend()
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic.save_figure(fig, path, dpi=110)
    return path


def _write(out: str | os.PathLike[str] | None, result: dict[str, Any]) -> None:
    if out is not None:
        Path(out).parent.mkdir(parents=True, exist_ok=True)
        atomic.write_json(out, result)


def write_figures(
    data: str | os.PathLike[str] = "docs/data", images: str | os.PathLike[str] = "docs/images"
) -> list[Path]:
    """Redraw the docs page's figures from the committed JSON results."""
    data, images = Path(data), Path(images)
    written = []
    bench = data / "selection-bench.json"
    if bench.exists():
        written.append(selection_bench.plot(bench, images / "selection-bench.png"))
    explored = sorted(data.glob("selection-exploration-*.json"))
    if explored:
        written.append(plot_exploration(explored, images / "selection-exploration.png"))
    return written


def angle_table(result: dict[str, Any]) -> str:
    """Markdown: per configuration, teaching returns and the policy's evaluation returns."""
    lines = [
        "| configuration | seeds | teaching return, episodes 1-3 (mean) "
        "| teaching return, last 3 (mean) | policy alone (mean of 5 × seeds) "
        "| seeds at 500 alone |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for config in dict.fromkeys(row["config"] for row in result["rows"]):
        rows = [r for r in result["rows"] if r["config"] == config]
        first = np.mean([r["teaching_returns"][:3] for r in rows])
        last = np.mean([r["teaching_returns"][-3:] for r in rows])
        alone = np.mean([r["eval_returns"] for r in rows])
        perfect = sum(min(r["eval_returns"]) >= 500 for r in rows)
        lines.append(
            f"| {config} | {len(rows)} | {first:.1f} | {last:.1f} | {alone:.1f} "
            f"| {perfect}/{len(rows)} |"
        )
    return "\n".join(lines)


def exploration_table(results: Sequence[dict[str, Any]]) -> str:
    """Markdown: mean validation error per sample count, and samples to reach random's."""
    lines = [
        "| task | samples | random | disagreement | disagreement / random |",
        "|---|---:|---:|---:|---:|",
    ]
    for result in results:
        rand = [r for r in result["rows"] if r["strategy"] == "random"]
        dis = [r for r in result["rows"] if r["strategy"] == "disagreement"]
        r_mean = np.mean([r["validation_error"] for r in rand], axis=0)
        d_mean = np.mean([r["validation_error"] for r in dis], axis=0)
        for n, a, b in zip(rand[0]["samples"], r_mean, d_mean, strict=True):
            lines.append(f"| {result['env_id']} | {n} | {a:.2e} | {b:.2e} | {b / a:.2f} |")
    return "\n".join(lines)


def reach_fraction(result: dict[str, Any]) -> dict[str, Any]:
    """Per seed and on the seed-mean curve: samples disagreement needs for random's final error."""
    rand = {r["seed"]: r for r in result["rows"] if r["strategy"] == "random"}
    dis = {r["seed"]: r for r in result["rows"] if r["strategy"] == "disagreement"}
    per_seed = {seed: samples_to_reach(rand[seed], dis[seed]) for seed in rand}
    mean_random = {
        "samples": rand[next(iter(rand))]["samples"],
        "validation_error": list(np.mean([r["validation_error"] for r in rand.values()], axis=0)),
    }
    mean_dis = {
        "samples": mean_random["samples"],
        "validation_error": list(np.mean([r["validation_error"] for r in dis.values()], axis=0)),
    }
    return {"per_seed": per_seed, "mean_curves": samples_to_reach(mean_random, mean_dis)}


def reach_table(result: dict[str, Any]) -> str:
    """Markdown: per selector and seed, the success rate of the policy alone."""
    lines = [
        "| selector | seed | success alone (of "
        f"{result['eval_episodes']}) | feedback rate, last 5 episodes | minutes |",
        "|---|---:|---:|---:|---:|",
    ]
    for row in result["rows"]:
        rate = np.mean(row["feedback_rate"][-5:])
        lines.append(
            f"| {row['selector']} | {row['seed']} | {row['success_rate']:.0%} | "
            f"{rate:.2f} | {row['seconds'] / 60:.1f} |"
        )
    return "\n".join(lines)
