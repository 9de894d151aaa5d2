"""Action selection: the action whose predicted feedback coordinates are nearest the desired.

Three selectors share one objective. For a candidate encoded action ``a`` the forward
dynamics model (FDM) is rolled ``horizon`` steps from the current state with ``a`` held;
every ensemble member rolls its own trajectory. With ``g_k`` the feedback coordinates
member ``k`` predicts at the last step,

* the prediction is ``ḡ = mean_k g_k`` and the **selection error**
  ``‖ḡ − g_des‖`` (Euclidean, in the feedback coordinates' own units, not divided by
  the error constant: the paper's objective; ``norm="l1"`` sums the absolute
  differences instead, as the authors' code);
* the **disagreement** is ``‖std_k g_k‖`` (population std per coordinate, then the
  Euclidean norm: the same units as the error); it is ``NaN`` for a single model;
* the **proximity** is ``‖a − a_ref‖``, the distance (in the action box scaled to
  ``[-1, 1]``) of the candidate from a reference action, the agent's own action when
  the wrapper selects;
* the selector minimises
  ``error + uncertainty_weight · disagreement + proximity_weight · proximity``.

With redundant actions (more action dimensions than feedback coordinates, as seven
joints for an end effector's x-y-z) many actions realise the desired coordinates
equally well, and a selector picks among them at random; a small ``proximity_weight``
picks the one nearest what the agent already does, so that successive demonstrations
of a similar correction agree and the policy can fit them.

:class:`UniformSelector` scores ``N_a`` uniform candidates (the paper's), :class:`CEMSelector`
refines a Gaussian over the action box by the cross-entropy method, and
:class:`GradientSelector` descends the objective through the differentiable FDM from
several starts, projecting onto the bounds. For ``Discrete`` actions every selector
scores all actions.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np
import torch
from gymnasium import spaces

from tips_gym.core.actions import ActionCodec
from tips_gym.core.ensemble import DynamicsModel, EnsembleDynamicsModel
from tips_gym.core.spaces import FeedbackSpace, batch_unflatten

__all__ = [
    "NORMS",
    "SELECTORS",
    "CEMSelector",
    "GradientSelector",
    "Objective",
    "Predictions",
    "Selection",
    "UniformSelector",
    "make_selector",
    "member_mean",
    "rollout",
    "torch_coordinates",
    "unrealisable",
]

SELECTORS = ("uniform", "cem", "gradient")
"""The names ``TIPSWrapper(selector=...)`` accepts."""

NORMS = ("l2", "l1")
"""The selection error's norms ``TIPSWrapper(selection_norm=...)`` accepts."""

NumpyCoordinates = Callable[[np.ndarray], np.ndarray]
TorchCoordinates = Callable[[torch.Tensor], torch.Tensor]


class Selection(NamedTuple):
    """The outcome of one selection.

    Attributes:
        action: The chosen raw action, flat float32.
        error: ``‖ḡ(a_des) − g_des‖`` of the chosen action.
        spread: Per feedback coordinate, max − min of the predictions over the
            candidates scored first (uniform ones), to detect unrealisable feedback.
        disagreement: The ensemble's disagreement on the chosen action (``0.0`` for
            one model, which cannot disagree with itself).

    """

    action: np.ndarray
    error: float
    spread: np.ndarray
    disagreement: float = 0.0


CHUNK = 2048
"""Candidates evaluated in one pass through the FDM; more are split into chunks of this
size (the activations of a chunk stay in the processor's cache)."""


def rollout(fdm: DynamicsModel, obs: torch.Tensor, encoded: torch.Tensor, horizon: int) -> Any:
    """Each member's predicted observation after ``horizon`` steps with ``encoded`` held.

    More than :data:`CHUNK` candidates are rolled in chunks of that size (without
    autograd; with it, in one pass).

    Args:
        fdm: A single model or an ensemble.
        obs: The current flat observation, shape ``(1, D)``.
        encoded: Candidate encoded actions, shape ``(n, A)``.
        horizon: Steps to roll, at least 1.

    Returns:
        A tensor of shape ``(K, n, D)`` (``K = 1`` for a single model).

    """
    if len(encoded) > CHUNK and not torch.is_grad_enabled():
        parts = [_rollout(fdm, obs, chunk, horizon) for chunk in encoded.split(CHUNK)]
        return torch.cat(parts, dim=1)
    return _rollout(fdm, obs, encoded, horizon)


def _rollout(fdm: DynamicsModel, obs: torch.Tensor, encoded: torch.Tensor, horizon: int) -> Any:
    state = obs.expand(len(encoded), -1)
    if not isinstance(fdm, EnsembleDynamicsModel):
        for _ in range(horizon):
            state = fdm.predict(state, encoded)
        return state[None]
    states = fdm.predict_members(state, encoded)
    held = encoded.expand(fdm.members, -1, -1)
    for _ in range(horizon - 1):
        states = fdm.predict_members(states, held)
    return states


def member_mean(g: np.ndarray) -> np.ndarray:
    """The mean over members (axis 0) of ``(K, n, k)`` predictions; a single model's own."""
    return g[0] if len(g) == 1 else g.mean(axis=0)


class Predictions(NamedTuple):
    """Candidates and what the FDM predicts for them (:meth:`UniformSelector.prepare`).

    Attributes:
        encoded: The encoded candidate actions, ``(n, A)``.
        g: Every member's predicted feedback coordinates, ``(K, n, k)``.

    """

    encoded: torch.Tensor
    g: np.ndarray


class Objective:
    """The selection objective shared by all selectors (see the module docstring).

    Args:
        coordinates: ``g`` on a numpy batch of flat observations ``(n, D) -> (n, k)``.
        horizon: FDM steps rolled with the candidate held.
        uncertainty_weight: ``λ``, the weight of the disagreement.
        torch_coordinates: ``g`` on torch tensors (differentiable), when available.
        proximity_weight: ``μ``, the weight of the distance to the reference action.
        norm: The selection error's norm, one of :data:`NORMS`.

    Raises:
        ValueError: An unknown ``norm``.

    """

    def __init__(
        self,
        coordinates: NumpyCoordinates,
        horizon: int = 1,
        uncertainty_weight: float = 0.0,
        torch_coordinates: TorchCoordinates | None = None,
        proximity_weight: float = 0.0,
        norm: str = "l2",
    ) -> None:
        if norm not in NORMS:
            raise ValueError(f"norm must be one of {NORMS}, got {norm!r}")
        self.norm = norm
        self.coordinates = coordinates
        self.horizon = horizon
        self.uncertainty_weight = uncertainty_weight
        self.torch_coordinates = torch_coordinates
        self.proximity_weight = proximity_weight

    def proximity(
        self, encoded: torch.Tensor, reference: torch.Tensor | None
    ) -> torch.Tensor | None:
        """``μ · ‖a − a_ref‖`` per candidate, or ``None`` without a reference or weight."""
        if reference is None or self.proximity_weight == 0:
            return None
        diff = encoded - reference.reshape(1, -1)
        return self.proximity_weight * torch.sqrt((diff * diff).sum(dim=1) + 1e-12)

    def predict(self, fdm: DynamicsModel, obs: torch.Tensor, encoded: torch.Tensor) -> np.ndarray:
        """Every member's predicted coordinates, a numpy array ``(K, n, k)``."""
        states = rollout(fdm, obs, encoded, self.horizon)
        k_members, n, dim = states.shape
        g = self.coordinates(states.reshape(k_members * n, dim).cpu().numpy())
        return g.reshape(k_members, n, -1)

    def score(
        self,
        g: np.ndarray,
        desired: np.ndarray,
        encoded: torch.Tensor | None = None,
        reference: torch.Tensor | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(objective, error, disagreement)`` per candidate from ``(K, n, k)`` predictions.

        ``encoded`` (the candidates) and ``reference`` add the proximity term.
        """
        diff = member_mean(g) - desired
        error = np.abs(diff).sum(axis=1) if self.norm == "l1" else np.linalg.norm(diff, axis=1)
        if len(g) == 1:
            objective, disagreement = error, np.zeros(len(error))
        else:
            disagreement = np.linalg.norm(g.std(axis=0), axis=1)
            objective = error + self.uncertainty_weight * disagreement
        near = None if encoded is None else self.proximity(encoded, reference)
        if near is not None:
            objective = objective + near.detach().cpu().numpy()
        return objective, error, disagreement

    def torch_score(
        self,
        fdm: DynamicsModel,
        obs: torch.Tensor,
        encoded: torch.Tensor,
        desired: torch.Tensor,
        reference: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """``(objective, error)`` per candidate as differentiable tensors."""
        if self.torch_coordinates is None:
            raise RuntimeError("this objective has no differentiable feedback coordinates")
        states = rollout(fdm, obs, encoded, self.horizon)
        k_members, n, dim = states.shape
        g = self.torch_coordinates(states.reshape(k_members * n, dim)).reshape(k_members, n, -1)
        diff = g.mean(dim=0) - desired
        if self.norm == "l1":
            error = diff.abs().sum(dim=1)
        else:
            error = torch.sqrt((diff * diff).sum(dim=1) + 1e-12)
        objective = error
        if k_members > 1 and self.uncertainty_weight != 0:
            std = g.std(dim=0, unbiased=False)
            objective = objective + self.uncertainty_weight * torch.sqrt(
                (std * std).sum(dim=1) + 1e-12
            )
        near = self.proximity(encoded, reference)
        return (objective if near is None else objective + near), error


def _chosen(
    codec: ActionCodec, encoded: torch.Tensor, scores: tuple[np.ndarray, ...], spread: np.ndarray
) -> Selection:
    objective, error, disagreement = scores
    best = int(np.argmin(objective))
    action = codec.from_encoded(encoded[best])
    return Selection(action, float(error[best]), spread, float(disagreement[best]))


class UniformSelector:
    """The paper's selector: score candidates drawn uniformly (or all discrete actions).

    Args:
        codec: Encodes candidates and draws them.
        n_samples: ``N_a``, candidates per selection (ignored for ``Discrete``: all are used).
        coordinates: Maps a batch of predicted flat observations ``(n, D)`` to ``(n, k)``.
        generator: The torch generator candidates are drawn with.
        horizon: FDM steps rolled with the candidate held.
        uncertainty_weight: ``λ``, the weight of the ensemble's disagreement.
        proximity_weight: ``μ``, the weight of the distance to the reference action.
        norm: The selection error's norm, one of :data:`NORMS`.

    Example:
        >>> import numpy as np, torch
        >>> from gymnasium import spaces
        >>> from tips_gym.core.actions import make_codec
        >>> from tips_gym.core.models import ForwardDynamicsModel
        >>> codec = make_codec(spaces.Box(-1, 1, (2,)))
        >>> select = UniformSelector(codec, 100, lambda s: s[:, :1].astype(float),
        ...                          torch.Generator().manual_seed(0))
        >>> fdm = ForwardDynamicsModel(3, 2, hidden=(8,))
        >>> select(fdm, torch.zeros(1, 3), np.zeros(1)).action.shape
        (2,)

    """

    def __init__(
        self,
        codec: ActionCodec,
        n_samples: int,
        coordinates: NumpyCoordinates,
        generator: torch.Generator,
        *,
        horizon: int = 1,
        uncertainty_weight: float = 0.0,
        proximity_weight: float = 0.0,
        norm: str = "l2",
    ) -> None:
        self.codec = codec
        self.n_samples = n_samples
        self.coordinates = coordinates
        self.generator = generator
        self.objective = Objective(
            coordinates, horizon, uncertainty_weight, proximity_weight=proximity_weight, norm=norm
        )
        self._fixed = codec.candidates(0, generator) if codec.discrete else None

    def _draw(self, generator: torch.Generator | None = None) -> torch.Tensor:
        if self._fixed is not None:
            return self._fixed
        return self.codec.candidates(self.n_samples, generator or self.generator)

    @torch.inference_mode()
    def __call__(
        self,
        fdm: DynamicsModel,
        obs: torch.Tensor,
        desired: np.ndarray,
        reference: torch.Tensor | None = None,
    ) -> Selection:
        """Choose ``a_des = argmin_i objective(a_i)`` over the candidates.

        Args:
            fdm: The forward dynamics model (or ensemble).
            obs: The current flat observation, shape ``(1, D)``.
            desired: ``g_des``, shape ``(k,)``.
            reference: The encoded reference action of the proximity term, ``(A,)``.

        """
        return self.finish(self.prepare(fdm, obs), desired, reference)

    @torch.inference_mode()
    def prepare(
        self, fdm: DynamicsModel, obs: torch.Tensor, generator: torch.Generator | None = None
    ) -> Predictions:
        """The part of a selection that the desired coordinates do not enter.

        The candidates (drawn with ``generator``, default :attr:`generator`) and every
        member's predicted coordinates for them; :meth:`finish` scores them.
        """
        encoded = self._draw(generator)
        return Predictions(encoded, self.objective.predict(fdm, obs, encoded))

    @torch.inference_mode()
    def finish(
        self,
        predictions: Predictions,
        desired: np.ndarray,
        reference: torch.Tensor | None = None,
    ) -> Selection:
        """The selection from :meth:`prepare`'s predictions (the two make one call)."""
        encoded, g = predictions
        spread = np.ptp(member_mean(g), axis=0)
        scores = self.objective.score(g, desired, encoded, reference)
        return _chosen(self.codec, encoded, scores, spread)


class CEMSelector:
    """Cross-entropy method over the FDM's predictions, in the (scaled) action box.

    The first population is uniform in the box; each later one is drawn from a
    Gaussian fitted (mean and per-dimension std) to the previous population's
    ``elites`` best candidates, clipped to the box. The best candidate seen in any
    iteration is returned. ``population * iterations`` FDM evaluations per selection.

    Args:
        codec: A ``Box`` action codec.
        coordinates: ``g`` on numpy batches of flat observations.
        generator: The torch generator populations are drawn with.
        population: Candidates per iteration.
        iterations: Populations drawn (the first uniform).
        elites: Best candidates the next Gaussian is fitted to.
        horizon: FDM steps rolled with the candidate held.
        uncertainty_weight: ``λ``, the weight of the ensemble's disagreement.
        proximity_weight: ``μ``, the weight of the distance to the reference action.
        norm: The selection error's norm, one of :data:`NORMS`.

    """

    def __init__(
        self,
        codec: ActionCodec,
        coordinates: NumpyCoordinates,
        generator: torch.Generator,
        *,
        population: int = 100,
        iterations: int = 10,
        elites: int = 10,
        horizon: int = 1,
        uncertainty_weight: float = 0.0,
        proximity_weight: float = 0.0,
        norm: str = "l2",
    ) -> None:
        if elites > population:
            raise ValueError(f"cem_elites ({elites}) must not exceed cem_population ({population})")
        self.codec = codec
        self.generator = generator
        self.population, self.iterations, self.elites = population, iterations, elites
        self.objective = Objective(
            coordinates, horizon, uncertainty_weight, proximity_weight=proximity_weight, norm=norm
        )

    @torch.inference_mode()
    def __call__(
        self,
        fdm: DynamicsModel,
        obs: torch.Tensor,
        desired: np.ndarray,
        reference: torch.Tensor | None = None,
    ) -> Selection:
        """Choose the best action the cross-entropy method finds (arguments as uniform)."""
        pop = self.codec.candidates(self.population, self.generator)
        dim = pop.shape[1]
        mean, std = torch.zeros_like(pop[0]), torch.ones_like(pop[0])
        best: tuple[float, torch.Tensor, float, float] | None = None
        spread = np.zeros(0)
        for it in range(self.iterations):
            if it:
                noise = torch.randn((self.population, dim), generator=self.generator)
                pop = (mean + std * noise.to(mean.device)).clamp(-1.0, 1.0)
            g = self.objective.predict(fdm, obs, pop)
            if not it:
                spread = np.ptp(member_mean(g), axis=0)
            objective, error, disagreement = self.objective.score(g, desired, pop, reference)
            order = np.argsort(objective, kind="stable")
            i = int(order[0])
            if best is None or objective[i] < best[0]:
                best = (float(objective[i]), pop[i].clone(), float(error[i]), disagreement[i])
            elite = pop[torch.as_tensor(order[: self.elites].copy(), device=pop.device)]
            mean, std = elite.mean(dim=0), elite.std(dim=0, unbiased=False).clamp_min(1e-3)
        assert best is not None
        return Selection(self.codec.from_encoded(best[1]), best[2], spread, float(best[3]))


class GradientSelector:
    """Projected gradient descent on the objective through the differentiable FDM.

    The ``starts`` best of ``SCREEN * starts`` uniform candidates are moved by Adam on the objective
    (its step size decays geometrically to a twentieth over the ``steps``) and
    projected back onto the box after each step; the best action met is returned.
    The FDM's own parameters get no gradient. ``starts * (steps + 1)`` FDM evaluations
    (forward and backward) per selection, plus ``SCREEN * starts`` forward ones.

    Args:
        codec: A ``Box`` action codec.
        coordinates: ``g`` on numpy batches (used for the uniform starts' spread).
        torch_coordinates: ``g`` on torch tensors, differentiable.
        generator: The torch generator starts are drawn with.
        starts: Starting actions.
        steps: Gradient steps from each start.
        step_size: Adam's initial step size, in the box scaled to ``[-1, 1]``.
        horizon: FDM steps rolled with the candidate held.
        uncertainty_weight: ``λ``, the weight of the ensemble's disagreement.
        proximity_weight: ``μ``, the weight of the distance to the reference action.
        norm: The selection error's norm, one of :data:`NORMS`.

    """

    SCREEN = 16
    """Uniform candidates screened per start."""

    def __init__(
        self,
        codec: ActionCodec,
        coordinates: NumpyCoordinates,
        torch_coordinates: TorchCoordinates,
        generator: torch.Generator,
        *,
        starts: int = 16,
        steps: int = 10,
        step_size: float = 0.1,
        horizon: int = 1,
        uncertainty_weight: float = 0.0,
        proximity_weight: float = 0.0,
        norm: str = "l2",
    ) -> None:
        self.codec = codec
        self.generator = generator
        self.starts, self.steps, self.step_size = starts, steps, step_size
        self.objective = Objective(
            coordinates, horizon, uncertainty_weight, torch_coordinates, proximity_weight, norm
        )

    def __call__(
        self,
        fdm: DynamicsModel,
        obs: torch.Tensor,
        desired: np.ndarray,
        reference: torch.Tensor | None = None,
    ) -> Selection:
        """Choose the best action projected gradient descent finds (arguments as uniform)."""
        a, spread = self._starts(fdm, obs, desired, reference)
        a.requires_grad_(True)
        target = torch.as_tensor(desired, dtype=obs.dtype, device=obs.device)
        optimizer = torch.optim.Adam([a], lr=self.step_size, foreach=False)
        decay = 0.05 ** (1.0 / max(self.steps, 1))
        best_value, best_action = math.inf, a.detach()[0].clone()
        for step in range(self.steps + 1):
            value, _ = self.objective.torch_score(fdm, obs, a, target, reference)
            detached = value.detach()
            i = int(detached.argmin())
            if float(detached[i]) < best_value:
                best_value, best_action = float(detached[i]), a.detach()[i].clone()
            if step == self.steps:
                break
            (a.grad,) = torch.autograd.grad(value.sum(), a)
            optimizer.step()
            optimizer.param_groups[0]["lr"] *= decay
            with torch.no_grad():
                a.clamp_(-1.0, 1.0)
        with torch.no_grad():
            g = self.objective.predict(fdm, obs, best_action[None])
        _, error, disagreement = self.objective.score(g, desired)
        return Selection(
            self.codec.from_encoded(best_action), float(error[0]), spread, float(disagreement[0])
        )

    @torch.no_grad()
    def _starts(
        self,
        fdm: DynamicsModel,
        obs: torch.Tensor,
        desired: np.ndarray,
        reference: torch.Tensor | None,
    ) -> tuple[torch.Tensor, np.ndarray]:
        """The best ``starts`` of ``SCREEN * starts`` uniform candidates, and their spread."""
        pool = self.codec.candidates(self.SCREEN * self.starts, self.generator)
        g = self.objective.predict(fdm, obs, pool)
        objective, _, _ = self.objective.score(g, desired, pool, reference)
        order = np.argsort(objective, kind="stable")[: self.starts]
        chosen = pool[torch.as_tensor(order.copy(), device=pool.device)].clone()
        return chosen, np.ptp(member_mean(g), axis=0)


Selector = UniformSelector | CEMSelector | GradientSelector


def torch_coordinates(
    obs_space: spaces.Space[Any], space: FeedbackSpace
) -> TorchCoordinates | None:
    """``g`` on torch batches of flat observations, or ``None`` when it is not differentiable.

    Raw state dimensions (:meth:`FeedbackSpace.from_indices`) always are; a custom map
    is when it turns a torch batch (a dict of them for ``Dict`` observations) into a
    torch tensor of shape ``(n, k)`` that carries gradients (torch operations only).
    """
    if space.indices is not None:
        return _TorchColumns(space.indices)
    mapped = _TorchMapped(obs_space, space)
    probe = torch.zeros((1, spaces.flatdim(obs_space)), requires_grad=True)
    try:
        out = mapped(probe)
    except Exception:  # numpy-only maps raise on tensors that require grad
        return None
    if not isinstance(out, torch.Tensor) or out.shape != (1, space.k) or not out.requires_grad:
        return None
    return mapped


class _TorchColumns:
    """Raw state dimensions of a torch batch (a class, not a closure: it pickles)."""

    def __init__(self, indices: Any) -> None:
        self.columns = torch.as_tensor(indices, dtype=torch.long)

    def __call__(self, flat: torch.Tensor) -> torch.Tensor:
        return flat[:, self.columns.to(flat.device)]


class _TorchMapped:
    """A feedback space's own map on a torch batch of flat observations."""

    def __init__(self, obs_space: spaces.Space[Any], space: FeedbackSpace) -> None:
        self.obs_space, self.space = obs_space, space

    def __call__(self, flat: torch.Tensor) -> torch.Tensor:
        out: Any = self.space.fn(batch_unflatten(self.obs_space, flat))  # type: ignore[arg-type]
        return out


def make_selector(
    name: str,
    codec: ActionCodec,
    coordinates: NumpyCoordinates,
    generator: torch.Generator,
    *,
    n_samples: int = 10,
    horizon: int = 1,
    uncertainty_weight: float = 0.0,
    proximity_weight: float = 0.0,
    norm: str = "l2",
    differentiable: TorchCoordinates | None = None,
    cem: dict[str, Any] | None = None,
    gradient: dict[str, Any] | None = None,
) -> Selector:
    """Build the selector called ``name`` (one of :data:`SELECTORS`).

    ``Discrete`` action spaces get a :class:`UniformSelector` whatever the name (it
    scores every action). ``cem`` holds ``population``, ``iterations``, ``elites``;
    ``gradient`` holds ``starts``, ``steps``, ``step_size``.

    Raises:
        ValueError: For an unknown name, or ``"gradient"`` without differentiable
            feedback coordinates.

    """
    if name not in SELECTORS:
        raise ValueError(f"selector must be one of {SELECTORS}, got {name!r}")
    common: dict[str, Any] = {
        "horizon": horizon,
        "uncertainty_weight": uncertainty_weight,
        "proximity_weight": proximity_weight,
        "norm": norm,
    }
    if name == "uniform" or codec.discrete:
        return UniformSelector(codec, n_samples, coordinates, generator, **common)
    if name == "cem":
        return CEMSelector(codec, coordinates, generator, **(cem or {}), **common)
    if differentiable is None:
        raise ValueError(
            "selector='gradient' needs differentiable feedback coordinates: a "
            "FeedbackSpace.from_indices(...), or a FeedbackSpace whose fn maps torch tensors "
            "to torch tensors with torch operations; use selector='cem' for other maps"
        )
    return GradientSelector(
        codec, coordinates, differentiable, generator, **(gradient or {}), **common
    )


def unrealisable(names: tuple[str, ...], spread: np.ndarray, error: np.ndarray) -> list[str]:
    """Names of the coordinates whose predictions differ by less than a tenth of ``e``."""
    return [name for name, s, e in zip(names, spread, error, strict=True) if s < 0.1 * e]
