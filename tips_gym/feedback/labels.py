"""Label quality: whether the forward dynamics model chooses what the true dynamics would.

At a state where the teacher gives ``h``, TIPS scores action candidates through its
forward dynamics model (FDM) and labels the one whose predicted feedback coordinates
lie nearest ``g_des = g(s) + h * e``. :class:`LabelCheck` scores the same candidates
through the true dynamics, with an exact one-step look-ahead, and compares:

* **agreement**: the FDM's choice is the true choice within a tolerance. With
  ``E(a) = ‖g(s'(a)) − g_des‖`` the true error of candidate ``a`` (the selection's
  norm), ``E*`` the best candidate's and ``E_0 = ‖g(s) − g_des‖`` where the state
  starts, the best candidate gets ``E_0 − E*`` closer (its *progress*); the FDM's choice
  ``â`` agrees when ``E(â) − E* <= tolerance * max(E_0 − E*, 0)``: it makes at least
  ``1 − tolerance`` of the best progress (where no candidate gets closer, only a best
  candidate agrees);
* per action dimension (Box actions with several): the best candidate with that one
  dimension replaced by the FDM's choice, within the same tolerance;
* the **realised error** ``E(â)`` of the FDM's choice and the **best error** ``E*``, in
  the feedback coordinates' units;
* with an expert: the distance (Euclidean, in the env's action units; for ``Discrete``
  actions 1 where the label differs from the expert's action, else 0) to the expert's
  action of TIPS's label, of the true-dynamics choice (TIPS with a perfect model), of
  the agent's own action and, with an action-space teacher, of D-COACH's label
  ``clip(a + h_a * e_a)`` at the same state.

:class:`LabelProbe` wraps a feedback source: on the steps where the source gives
feedback it measures a record before the wrapper acts on the feedback, and changes
nothing the run computes: the env, the wrapper's random generators and the source's
answers are left as they were (predictions the wrapper made ahead of the step are made
again, to the same numbers, so its ``prepared_ahead`` count is lower).

:class:`TrueDynamicsSelector` is the other use of the same look-ahead: TIPS with a
perfect model. It draws the candidates the wrapper would, and chooses the one that the
true dynamics bring nearest ``g_des`` (``LabelProbe(perfect_model=True)`` puts it in the
wrapper): the rule carried out without model error, the most that a better FDM can
bring by realising ``g_des`` better.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import numpy as np
import torch

from tips_gym.core.credit import declared
from tips_gym.core.realiser import Realiser, zero_mask
from tips_gym.core.selection import Predictions, Selection, UniformSelector, member_mean
from tips_gym.feedback.lookahead import Lookahead

__all__ = [
    "TOLERANCES",
    "LabelCheck",
    "LabelProbe",
    "LabelRecord",
    "TrueDynamicsSelector",
    "agrees",
    "summarise",
]

#: The tolerances :func:`summarise` reports the agreement at (``agreement_at``).
TOLERANCES = (0.0, 0.05, 0.1, 0.25, 0.5)


def agrees(realised: float, best: float, start: float, tolerance: float) -> bool:
    """Whether ``realised - best <= tolerance * max(start - best, 0)`` (see the module)."""
    return realised - best <= tolerance * max(start - best, 0.0)


class LabelRecord(NamedTuple):
    """One feedback step's label quality (see the module docstring).

    Attributes:
        agree: The FDM's choice is the true choice within the tolerance.
        realised_error: ``E(â)``, the true error of the FDM's choice.
        best_error: ``E*``, the smallest true error over the candidates.
        start_error: ``E_0 = ‖g(s) − g_des‖``, before the step.
        predicted_error: The error the FDM predicted for its choice.
        asked: ``‖h * e‖``, the change asked for.
        dim_errors: Per action dimension (Box actions with several; else empty), the
            true error of the best candidate with that dimension the FDM's.
        candidates: Candidates scored through the true dynamics.
        distance_tips: TIPS's label to the expert's action (NaN without an expert).
        distance_true: The true choice to the expert's action.
        distance_agent: The agent's action to the expert's action.
        distance_dcoach: D-COACH's label to the expert's action (NaN where its teacher
            is silent or there is none).

    """

    agree: bool
    realised_error: float
    best_error: float
    start_error: float
    predicted_error: float
    asked: float
    dim_errors: tuple[float, ...]
    candidates: int
    distance_tips: float = math.nan
    distance_true: float = math.nan
    distance_agent: float = math.nan
    distance_dcoach: float = math.nan


class LabelCheck:
    """Scores the FDM's candidates through the true dynamics at the realiser's state.

    Args:
        realiser: The wrapper's realiser (``wrapper.realiser``): its FDM, selection
            settings, feedback space and current state.
        lookahead: ``action -> next observation`` from the env's current state, leaving
            the env as it was (with ``horizon > 1`` it needs a ``rollout`` method, as
            :class:`~tips_gym.feedback.lookahead.SimulatorLookahead` has).
        tolerance: The agreement's tolerance as a share of the best candidate's progress,
            at least 0.
        max_candidates: Score at most this many of the candidates through the true
            dynamics (the first ones drawn, and the FDM's choice); ``None``: all.
        expert: The expert's ``obs -> action``, for the label distances.
        action_teacher: An action-space feedback source (D-COACH's teacher) for D-COACH's
            label at the same state.
        dcoach_error: D-COACH's error constant in action units (Box actions).

    Raises:
        ValueError: A negative tolerance, ``max_candidates < 1``, or ``horizon > 1``
            with a look-ahead that cannot roll out.

    """

    def __init__(
        self,
        realiser: Realiser,
        lookahead: Lookahead,
        *,
        tolerance: float = 0.1,
        max_candidates: int | None = None,
        expert: Callable[[Any], Any] | None = None,
        action_teacher: Any = None,
        dcoach_error: float | Sequence[float] = 1.0,
    ) -> None:
        if not (isinstance(tolerance, int | float) and tolerance >= 0):
            raise ValueError(f"tolerance must be a number >= 0, got {tolerance!r}")
        if max_candidates is not None and not (
            isinstance(max_candidates, int) and max_candidates >= 1
        ):
            raise ValueError(f"max_candidates must be an int >= 1 or None, got {max_candidates!r}")
        settings = realiser.settings
        if settings.horizon > 1 and not callable(getattr(lookahead, "rollout", None)):
            raise ValueError(
                f"horizon={settings.horizon} needs a look-ahead with rollout(policy, obs, "
                f"steps), as SimulatorLookahead has; got {lookahead!r}"
            )
        self.realiser, self.lookahead = realiser, lookahead
        self.tolerance, self.max_candidates = float(tolerance), max_candidates
        self.expert, self.action_teacher = expert, action_teacher
        self._dcoach_error = np.asarray(dcoach_error, dtype=np.float64)
        self._zero = zero_mask(realiser.space, settings.zero_targets)
        selector = realiser.selector
        if not isinstance(selector, UniformSelector):  # the paper's candidates, whatever it is
            selector = UniformSelector(
                realiser.codec, settings.n_action_samples, realiser.coordinates,
                realiser.generator, horizon=settings.horizon, norm=settings.selection_norm,
                proximity_weight=settings.proximity_weight,
            )  # fmt: skip
        self._selector = selector

    def measure(self, obs: Any, action: Any, h: np.ndarray) -> LabelRecord:
        """The label quality of feedback ``h`` at the env's (and the realiser's) state.

        ``obs`` is the current observation (as the env gives it), ``action`` the
        agent's proposed action.
        """
        realiser, codec = self.realiser, self.realiser.codec
        h = np.asarray(h, dtype=np.float64)
        desired = self._desired(h)
        encoded, predicted = self._predicted(action, desired)
        chosen = int(np.argmin(predicted))
        raws = [codec.from_encoded(row) for row in encoded]
        scored = self._scored(len(raws), chosen)
        errors = self.true_errors([raws[i] for i in scored], desired)
        at = scored.index(chosen)
        best = int(np.argmin(errors))
        start = self._norm(realiser.coordinates(realiser.flat[None])[0] - desired)
        dims: tuple[float, ...] = ()
        if not codec.discrete and codec.raw_dim > 1:
            dims = self._dimensions(raws[scored[best]], raws[chosen], desired)
        record = LabelRecord(
            agree=agrees(float(errors[at]), float(errors[best]), start, self.tolerance),
            realised_error=float(errors[at]),
            best_error=float(errors[best]),
            start_error=start,
            predicted_error=float(predicted[chosen]),
            asked=self._norm(h * realiser.error),
            dim_errors=dims,
            candidates=len(scored),
        )
        if self.expert is None:
            return record
        return self._distances(record, obs, action, raws[chosen], raws[scored[best]])

    # ------------------------------------------------------------------ parts
    def _desired(self, h: np.ndarray) -> np.ndarray:
        realiser = self.realiser
        desired = realiser.coordinates(realiser.flat[None])[0] + h * realiser.error
        if self._zero is not None:
            desired[self._zero & (h == 0)] = 0.0
        return np.asarray(desired, dtype=np.float64)

    def _predicted(self, action: Any, desired: np.ndarray) -> tuple[torch.Tensor, np.ndarray]:
        """The wrapper's next candidates (its generator copied) and their FDM objective."""
        realiser = self.realiser
        generator = torch.Generator()
        generator.set_state(realiser.generator.get_state())
        fdm = realiser.fdm  # its pending update done
        obs = torch.as_tensor(realiser.flat, device=realiser.device)[None]
        predictions = self._selector.prepare(fdm, obs, generator)
        reference = None
        if realiser.settings.proximity_weight > 0 and action is not None:
            raw = torch.as_tensor(realiser.codec.to_raw(action), device=realiser.device)
            reference = realiser.codec.encode(raw[None])[0]
        objective = self._selector.objective.score(
            predictions.g, desired, predictions.encoded, reference
        )[0]
        return predictions.encoded, objective

    def _scored(self, n: int, chosen: int) -> list[int]:
        """The candidates to score through the true dynamics: all, or the first few."""
        cap = self.max_candidates
        if cap is None or n <= cap:
            return list(range(n))
        return sorted({*range(cap), chosen})

    def true_errors(self, raws: Sequence[np.ndarray], desired: np.ndarray) -> np.ndarray:
        """The true error, in the selection's norm, of each raw action held from here."""
        realiser = self.realiser
        flats = np.stack([realiser.flatten(self._ahead(raw)) for raw in raws])
        g = np.asarray(realiser.coordinates(flats), dtype=np.float64)
        return self._selector.objective.score(g[None], desired)[1]

    def _ahead(self, raw: np.ndarray) -> Any:
        """The true observation after the candidate (held ``horizon`` steps)."""
        action = self.realiser.codec.to_env(raw)
        horizon = self.realiser.settings.horizon
        if horizon == 1:
            return self.lookahead(action)
        rollout = self.lookahead.rollout  # type: ignore[attr-defined]
        return rollout(lambda _obs: action, None, horizon)

    def _dimensions(
        self, best: np.ndarray, chosen: np.ndarray, desired: np.ndarray
    ) -> tuple[float, ...]:
        """Per dimension: the true error of the best candidate with that dimension the FDM's."""
        mixed = []
        for j in range(len(best)):
            raw = best.copy()
            raw[j] = chosen[j]
            mixed.append(raw)
        return tuple(float(err) for err in self.true_errors(mixed, desired))

    def _distances(
        self, record: LabelRecord, obs: Any, action: Any, tips: np.ndarray, true: np.ndarray
    ) -> LabelRecord:
        """``record`` with the labels' distances to the expert's action."""
        codec = self.realiser.codec
        assert self.expert is not None
        expert = codec.to_raw(self.expert(obs)).astype(np.float64)
        agent = codec.to_raw(action).astype(np.float64)
        label = self._dcoach_label(obs, action, agent)
        return record._replace(
            distance_tips=self._distance(tips, expert),
            distance_true=self._distance(true, expert),
            distance_agent=self._distance(agent, expert),
            distance_dcoach=math.nan if label is None else self._distance(label, expert),
        )

    def _dcoach_label(self, obs: Any, action: Any, agent: np.ndarray) -> np.ndarray | None:
        """D-COACH's label at this state (``None`` where its teacher is silent)."""
        if self.action_teacher is None:
            return None
        h_a = np.asarray(self.action_teacher(obs, action, {}), dtype=np.float64).ravel()
        if not np.isfinite(h_a).all() or not h_a.any():
            return None
        codec = self.realiser.codec
        if codec.discrete:
            return np.clip(agent + h_a[:1], codec.start, codec.start + codec.n - 1)
        space = codec.action_space
        low = np.asarray(space.low, dtype=np.float64).ravel()  # type: ignore[attr-defined]
        high = np.asarray(space.high, dtype=np.float64).ravel()  # type: ignore[attr-defined]
        return np.clip(agent + h_a * self._dcoach_error, low, high)

    def _distance(self, label: np.ndarray, expert: np.ndarray) -> float:
        label = np.asarray(label, dtype=np.float64)
        if self.realiser.codec.discrete:
            return float(label[0] != expert[0])
        return float(np.linalg.norm(label - expert))

    def _norm(self, x: np.ndarray) -> float:
        if self.realiser.settings.selection_norm == "l1":
            return float(np.abs(x).sum())
        return float(np.linalg.norm(x))


class TrueDynamicsSelector(UniformSelector):
    """The paper's selector with a perfect model: candidates scored by the true dynamics.

    It draws the candidates that the realiser's own selector would (its generator, its
    number of candidates) and chooses the one whose true feedback coordinates, after
    the candidate held for the realiser's ``horizon`` steps through ``check``'s
    look-ahead, lie nearest ``g_des`` in the selection's norm. The FDM still predicts
    them (its spread warns of feedback it cannot realise) and still learns; only the
    choice is the physics'. The look-ahead starts from the env's current state, so the
    selector scores the current state only: credit assignment, which labels past
    states, is refused by :meth:`LabelProbe.attach`.

    Args:
        check: A :class:`LabelCheck` on the wrapper's realiser and the env's look-ahead.

    """

    def __init__(self, check: LabelCheck) -> None:
        realiser, settings = check.realiser, check.realiser.settings
        super().__init__(
            realiser.codec, settings.n_action_samples, realiser.coordinates,
            realiser.generator, horizon=settings.horizon, norm=settings.selection_norm,
        )  # fmt: skip
        self.check = check

    @torch.inference_mode()
    def finish(
        self, predictions: Predictions, desired: np.ndarray, reference: Any = None
    ) -> Selection:
        """The candidate the true dynamics bring nearest ``desired``."""
        encoded, g = predictions
        raws = [self.codec.from_encoded(row) for row in encoded]
        errors = self.check.true_errors(raws, np.asarray(desired, dtype=np.float64))
        best = int(np.argmin(errors))
        return Selection(raws[best], float(errors[best]), np.ptp(member_mean(g), axis=0), 0.0)


class LabelProbe:
    """A feedback source that measures label quality on its feedback steps.

    It asks the source it wraps, and on a step with feedback (with probability
    ``share``, at most ``limit`` times) it measures a :class:`LabelRecord` at that
    state, before the wrapper acts on the feedback. The answer is passed on unchanged;
    every other attribute is the wrapped source's. Nothing is measured until
    :meth:`attach` has given it the wrapper's realiser.

    Args:
        source: The feedback source to wrap (the task's simulated teacher).
        lookahead: The env's exact look-ahead (``action -> next observation``).
        share: The share of feedback steps measured, in ``(0, 1]``.
        limit: Measure at most this many steps; ``None``: no limit.
        seed: Seeds the draw of the measured steps (its own generator).
        perfect_model: At :meth:`attach`, make the wrapper choose with the true dynamics
            (:class:`TrueDynamicsSelector`, the wrapper's uniform candidates); the
            records still measure what the FDM would have chosen.
        **check: :class:`LabelCheck`'s keyword arguments (``tolerance``,
            ``max_candidates``, ``expert``, ``action_teacher``, ``dcoach_error``).

    Attributes:
        records: The records measured so far, in order.
        episode: The episode in progress: ``first_episode`` (of :meth:`attach`) at the
            first reset after it, then one more at each reset.

    """

    def __init__(
        self,
        source: Any,
        lookahead: Lookahead,
        *,
        share: float = 1.0,
        limit: int | None = None,
        seed: int = 0,
        perfect_model: bool = False,
        **check: Any,
    ) -> None:
        if not isinstance(perfect_model, bool):
            raise TypeError(f"perfect_model must be True or False, got {perfect_model!r}")
        if not (isinstance(share, int | float) and 0 < share <= 1):
            raise ValueError(f"share must be a number in (0, 1], got {share!r}")
        if limit is not None and not (isinstance(limit, int) and limit >= 0):
            raise ValueError(f"limit must be an int >= 0 or None, got {limit!r}")
        self.source, self.lookahead = source, lookahead
        self.share, self.limit = float(share), limit
        self._rng = np.random.default_rng(seed)
        self._check_kwargs = check
        self.perfect_model = perfect_model
        self.check: LabelCheck | None = None
        self.records: list[LabelRecord] = []
        self.episode = -1
        self._episodes: list[int] = []  # the episode of each record

    def attach(self, realiser: Realiser, first_episode: int = 0) -> LabelProbe:
        """Measure with ``realiser`` (``wrapper.realiser``) from now on; ``self``.

        ``first_episode``: the number of the next episode (a resumed run's episodes done).
        With ``perfect_model``, the realiser's selector becomes a
        :class:`TrueDynamicsSelector` from here on.

        Raises:
            ValueError: ``perfect_model`` with a source that answers late (its
                ``reaction_time``): credit assignment would label past states, which
                the look-ahead cannot start from.

        """
        self.check = LabelCheck(realiser, self.lookahead, **self._check_kwargs)
        self.episode = int(first_episode) - 1
        if self.perfect_model:
            if not declared(self.source).none:
                raise ValueError(
                    "perfect_model scores candidates from the env's current state; a "
                    f"source with a reaction time ({declared(self.source)}) has its "
                    "feedback credited to past states: use a source that answers at once"
                )
            realiser.selector = TrueDynamicsSelector(self.check)
        return self

    def reset(self, obs: Any, info: dict[str, Any]) -> None:
        """An episode starts: the source's reset."""
        self.episode += 1
        self.source.reset(obs, info)

    def __call__(self, obs: Any, action: Any, info: dict[str, Any]) -> Any:
        """The source's answer, measured first when it is feedback and drawn."""
        h = self.source(obs, action, info)
        if self.check is None or (self.limit is not None and len(self.records) >= self.limit):
            return h
        arr = np.asarray(h, dtype=np.float64)
        if arr.size and np.isfinite(arr).all() and arr.any() and self._draw():
            self.records.append(self.check.measure(obs, action, arr))
            self._episodes.append(self.episode)
        return h

    def close(self) -> None:
        """Close the source."""
        self.source.close()

    def episode_records(self, episode: int) -> list[LabelRecord]:
        """The records measured in episode ``episode`` (numbered as :attr:`episode`)."""
        return [r for r, e in zip(self.records, self._episodes, strict=True) if e == episode]

    def _draw(self) -> bool:
        return self.share >= 1 or bool(self._rng.random() < self.share)

    def __getattr__(self, name: str) -> Any:
        if name in ("source", "__setstate__") or name.startswith("__"):
            raise AttributeError(name)
        return getattr(self.source, name)


#: The entries of :func:`summarise` that are means (``None`` without records).
_SUMMARY_NUMBERS = (
    "agreement", "realised_error", "best_error", "start_error", "predicted_error",
    "excess_error_e", "best_progress_e", "label_distance_tips", "label_distance_true",
    "label_distance_agent", "label_distance_dcoach", "candidates",
)  # fmt: skip


def summarise(records: Sequence[LabelRecord], tolerance: float | None = None) -> dict[str, Any]:
    """Means over ``records``: agreement (overall and per action dimension), errors, distances.

    ``agreement`` and ``agreement_dims`` at ``tolerance`` (default 0.1), ``agreement_at``
    at each of :data:`TOLERANCES`; ``agreement_dims`` is empty for one action dimension;
    ``excess_error_e`` is the mean of ``(E(â) − E*) / ‖h * e‖`` and ``best_progress_e``
    of ``(E_0 − E*) / ‖h * e‖`` (the share of the asked change one step can make); a
    distance is ``None`` where no record has it; ``steps_dcoach`` counts the records with
    D-COACH's label.
    """
    if not records:
        return {**dict.fromkeys(_SUMMARY_NUMBERS), "steps": 0, "agreement_dims": [],
                "agreement_at": dict.fromkeys(f"{t:g}" for t in TOLERANCES),
                "steps_dcoach": 0}  # fmt: skip
    tolerance = tolerance if tolerance is not None else 0.1
    dims = np.array(
        [
            [agrees(d, r.best_error, r.start_error, tolerance) for d in r.dim_errors]
            for r in records
        ],
        dtype=float,
    )
    excess = [(r.realised_error - r.best_error) / r.asked for r in records if r.asked > 0]
    progress = [(r.start_error - r.best_error) / r.asked for r in records if r.asked > 0]
    dcoach = [r.distance_dcoach for r in records if not math.isnan(r.distance_dcoach)]
    return {
        "steps": len(records),
        "agreement": _agreement(records, tolerance),
        "agreement_at": {f"{t:g}": _agreement(records, t) for t in TOLERANCES},
        "agreement_dims": dims.mean(axis=0).tolist() if dims.size else [],
        "realised_error": _mean([r.realised_error for r in records]),
        "best_error": _mean([r.best_error for r in records]),
        "start_error": _mean([r.start_error for r in records]),
        "predicted_error": _mean([r.predicted_error for r in records]),
        "excess_error_e": _mean(excess),
        "best_progress_e": _mean(progress),
        "label_distance_tips": _mean([r.distance_tips for r in records]),
        "label_distance_true": _mean([r.distance_true for r in records]),
        "label_distance_agent": _mean([r.distance_agent for r in records]),
        "label_distance_dcoach": _mean(dcoach),
        "steps_dcoach": len(dcoach),
        "candidates": int(np.median([r.candidates for r in records])),
    }


def _agreement(records: Sequence[LabelRecord], tolerance: float) -> float | None:
    """The share of ``records`` that agree at ``tolerance``."""
    return _mean(
        [agrees(r.realised_error, r.best_error, r.start_error, tolerance) for r in records]
    )


def _mean(values: Sequence[float]) -> float | None:
    """The mean of the finite ``values``; ``None`` when there are none."""
    kept = [float(v) for v in values if math.isfinite(float(v))]
    return float(np.mean(kept)) if kept else None
