"""The planner interface: score candidate destinations, then pick the best allowed one.

A planner answers one question per decision: given the current particles (their state and
normalised weights), how useful is each of ``A`` candidate observations? The candidates fix the
*given* modalities (for the paper, the position ``x_a`` a candidate stands for): a mapping from
component name to a batch ``[A, *event]``. Every other component of the model is a *sampled*
modality of the pseudo-observation (the words today; an image feature tomorrow) and is drawn
from the model, so no planner names a modality.

Planners reach the model only through :class:`~spcoae_torch.engine.model.SpatialConceptModel`
and the :class:`~spcoae_torch.models.base.Component` methods (``log_predictive``, ``sample``,
``update``, ``entropy``, ``enumerate_support``, ``unique_slots``), never through a
component's tensors.

:meth:`Planner.score` checks and converts its inputs into one :class:`ScoringInputs` and hands it
to :meth:`Planner.evaluate`, the method a planner implements; it returns :class:`Scores`, the
utilities ``[A]`` and whatever else the planner measured (the information gain before any
travel cost). A wrapper (the travel cost, IG min) calls the wrapped planner's ``evaluate`` on
the same inputs, so they are checked once and every planner sees the same normalised weights.

Selection (Algorithm 2, line 11) is the argmax of the utilities over the allowed candidates:
the unvisited ones (Experiment I) or all of them when revisits are on (Experiment II).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import torch
from torch import Tensor

from spcoae_torch.engine.model import SpatialConceptModel
from spcoae_torch.engine.particles import ParticleState
from spcoae_torch.models.base import Component

#: Default bound on the number of elements of the planners' largest intermediate tensors.
MAX_ELEMENTS = 2**22


def check_num_pseudo(num_pseudo: object) -> None:
    """``ValueError`` unless ``num_pseudo`` (the ``J`` pseudo-observations) is an int >= 1.

    The one check of ``J`` for the planners and their options dataclasses (a bool is refused).
    """
    if isinstance(num_pseudo, bool) or not isinstance(num_pseudo, int) or num_pseudo < 1:
        raise ValueError(f"num_pseudo (J) must be an int >= 1, got {num_pseudo!r}")


@dataclass(frozen=True)
class Scores:
    """What one scoring of ``A`` candidates measured.

    Attributes:
        utilities: ``[A]`` larger is better; :meth:`Planner.select` takes their argmax.
        information_gain: ``[A]`` the information gain before any travel cost, for the
            planners that compute one (Algorithm 2's Eq. draw_Z_X_a; Algorithm 3's
            ``J (H_now − H̄_a)``), else ``None``: a diagnostic, e.g. for a stopping rule on
            the largest IG.
    """

    utilities: Tensor
    information_gain: Tensor | None = None


@dataclass(frozen=True)
class ScoringInputs:
    """The validated inputs of one scoring, as :meth:`Planner.evaluate` receives them.

    Attributes:
        model: the composed model.
        state: the particles (every tensor's first dim is the particle).
        candidates: given modality name -> ``[A, *event]`` on the state's device and dtype.
        weights: ``[R]`` normalised particle weights ``ω``.
        generator: the source of randomness (on the state's device), or ``None``.
        travel_cost: ``[A]`` path lengths in cells from the robot (``inf``: unreachable), or
            ``None``.
        visited: ``[A]`` bool, the candidates observed so far, or ``None`` (not said).
    """

    model: SpatialConceptModel
    state: ParticleState
    candidates: dict[str, Tensor]
    weights: Tensor
    generator: torch.Generator | None
    travel_cost: Tensor | None
    visited: Tensor | None = None

    @property
    def num_candidates(self) -> int:
        return next(iter(self.candidates.values())).shape[0]

    def require_generator(self, who: str) -> torch.Generator:
        if self.generator is None:
            raise ValueError(f"{who} draws random numbers: pass generator=torch.Generator()")
        return self.generator

    def require_travel_cost(self, who: str) -> Tensor:
        if self.travel_cost is None:
            raise ValueError(f"{who} needs travel_cost: a tensor [A] of path lengths in cells")
        return self.travel_cost


class Planner(ABC):
    """Scores ``A`` candidates against the particle state: one utility per candidate.

    Subclasses implement :meth:`evaluate` on validated inputs; :meth:`score` validates and
    calls it, :meth:`select` picks the argmax over allowed candidates.
    """

    #: The name of the planner on the command line (see :mod:`spcoae_torch.planners.registry`).
    name: str = "planner"

    def score(
        self,
        model: SpatialConceptModel,
        state: ParticleState,
        candidates: Mapping[str, Any],
        *,
        weights: Tensor | None = None,
        generator: torch.Generator | None = None,
        travel_cost: Tensor | Any | None = None,
        visited: Tensor | Any | None = None,
    ) -> Scores:
        """The :class:`Scores` of the candidates: utilities ``[A]`` (larger is better) and the
        information gain ``[A]`` where the planner computes one.

        Args:
            model: the composed model.
            state: the particles.
            candidates: given modality name -> a batch ``[A, *event]`` of encoded values (for
                the paper: the position component's name -> ``xy [A, 2]``); all names must
                be model components, all batches the same ``A >= 1``; the other components
                are sampled.
            weights: ``[R]`` particle weights, normalised here; ``None`` takes the state's
                (uniform right after resampling, Algorithm 2 with ω = 1/R).
            generator: a ``torch.Generator`` on the state's device (planners that sample need
                it; the exact and deterministic ones do not).
            travel_cost: ``[A]`` travel costs (A* path lengths in cells, ``inf`` if
                unreachable), for the planners that use it.
            visited: ``[A]`` bool, the candidates observed so far (EPIG's targets, the
                farthest-first baseline).

        Raises:
            ValueError: naming the problem, for an empty candidate set, a name the model lacks,
                a batch of the wrong event shape, non-finite values, or bad weights or costs.
        """
        inputs = validate(model, state, candidates, weights, generator, travel_cost, visited)
        scores = self.evaluate(inputs)
        A = inputs.num_candidates
        for what, value in (
            ("utilities", scores.utilities),
            ("information_gain", scores.information_gain),
        ):
            if value is not None and tuple(value.shape) != (A,):
                raise ValueError(
                    f"{self!r} returned {what} of shape {tuple(value.shape)}, not [A] = [{A}]"
                )
        return scores

    @abstractmethod
    def evaluate(self, inputs: ScoringInputs) -> Scores:
        """The :class:`Scores` of validated inputs (utilities and IG ``[A]``)."""

    def select(
        self,
        utilities: Tensor,
        allowed: Tensor | None = None,
        *,
        generator: torch.Generator | None = None,
        prefer: Tensor | None = None,
    ) -> int:
        """Index of the best allowed candidate (see :func:`select`)."""
        return select(utilities, allowed, generator=generator, prefer=prefer)

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"


#: Utilities closer than this to the best (times ``max(1, |best|)``) tie in :func:`select`:
#: 1e-9, far below any information or travel difference (η = 0.005 per cell, IG differences
#: of 1e-3 nats and more) and far above float64 rounding of the IG (about 1e-16).
TIE_TOLERANCE = 1e-9


def select(
    utilities: Tensor,
    allowed: Tensor | None = None,
    *,
    generator: torch.Generator | None = None,
    prefer: Tensor | None = None,
) -> int:
    """``argmax`` of ``utilities [A]`` over ``allowed [A]`` (bool; ``None``: all allowed).

    Utilities within :data:`TIE_TOLERANCE` (relative to the best, at least absolute) of the
    best are ties: they differ by rounding, not by information (after the first observation
    every particle predicts every candidate alike and the IG is 0 to about 1e-16 everywhere;
    without the tolerance the choice would follow the rounding of the arithmetic, and change
    with it). ``prefer [A]`` (bool) narrows the ties to the preferred ones when any of them is
    preferred: the explorer prefers the candidates not yet visited, so that with revisits a
    visited candidate is chosen only when it is strictly better (when every particle is the
    same, the IG is 0 everywhere and a robot that took the first tie would stay where it is
    for good). The ties left go to the first index, or to a uniformly drawn one of them when
    a ``generator`` is given. Raises ``ValueError`` when ``allowed`` or ``prefer`` is not a
    bool mask of the utilities' shape, when no candidate is allowed, when an allowed utility is
    NaN, or when every allowed utility is ``-inf`` (e.g. every allowed candidate is
    unreachable).
    """
    utilities = torch.as_tensor(utilities)
    if utilities.dim() != 1 or utilities.shape[0] == 0:
        raise ValueError(f"utilities must be a non-empty [A] tensor, got {tuple(utilities.shape)}")
    if allowed is None:
        allowed = torch.ones_like(utilities, dtype=torch.bool)
    allowed = torch.as_tensor(allowed, device=utilities.device)
    if allowed.dtype != torch.bool or allowed.shape != utilities.shape:
        raise ValueError(
            f"allowed must be a bool tensor of shape {tuple(utilities.shape)}, got "
            f"{allowed.dtype} {tuple(allowed.shape)}"
        )
    if prefer is not None:
        prefer = torch.as_tensor(prefer, device=utilities.device)
        if prefer.dtype != torch.bool or prefer.shape != utilities.shape:
            raise ValueError(
                f"prefer must be a bool tensor of shape {tuple(utilities.shape)}, got "
                f"{prefer.dtype} {tuple(prefer.shape)}"
            )
    if not bool(allowed.any()):
        raise ValueError("no candidate is allowed (every candidate was visited?)")
    if bool(torch.isnan(utilities[allowed]).any()):
        raise ValueError("an allowed candidate has a NaN utility")
    masked = torch.where(allowed, utilities, torch.full_like(utilities, -torch.inf))
    best = masked.max()
    if best == -torch.inf:
        raise ValueError("every allowed candidate has utility -inf (unreachable?)")
    ties = torch.nonzero(masked >= best - TIE_TOLERANCE * max(1.0, abs(float(best)))).flatten()
    if prefer is not None:
        preferred = ties[prefer[ties]]
        ties = preferred if preferred.numel() else ties
    if generator is None or ties.numel() == 1:
        return int(ties[0])
    pick = torch.randint(ties.numel(), (1,), generator=generator, device=generator.device)
    return int(ties[int(pick)])


def validate(
    model: SpatialConceptModel,
    state: ParticleState,
    candidates: Mapping[str, Any],
    weights: Tensor | None,
    generator: torch.Generator | None,
    travel_cost: Tensor | Any | None,
    visited: Tensor | Any | None = None,
) -> ScoringInputs:
    """Check and convert the inputs of :meth:`Planner.score` (``ValueError`` naming the issue)."""
    device, dtype = state.n_ci.device, state.n_ci.dtype
    if not isinstance(candidates, Mapping) or not candidates:
        raise ValueError(
            "candidates must map at least one modality name to a batch [A, *event] (the "
            f"given modalities); the model has {model.names}"
        )
    converted: dict[str, Tensor] = {}
    size: int | None = None
    for name, value in candidates.items():
        if name not in model.names:
            raise ValueError(f"candidates name {name!r}, not a component of {model.names}")
        component = model.component(name)
        try:
            x = torch.as_tensor(value, device=device, dtype=dtype)
        except (TypeError, ValueError, RuntimeError) as error:
            raise ValueError(f"candidates[{name!r}] is not numeric: {error}") from error
        if x.dim() != 1 + component.event_dim:
            raise ValueError(
                f"candidates[{name!r}] must be a batch [A, *event] with {component.event_dim} "
                f"event dim(s), got shape {tuple(x.shape)}"
            )
        if x.shape[0] == 0:
            raise ValueError(
                f"empty candidate set: candidates[{name!r}] has shape {tuple(x.shape)}"
            )
        if size is not None and x.shape[0] != size:
            raise ValueError(
                f"candidate batches differ in size: {size} and {x.shape[0]} ({name!r})"
            )
        size = x.shape[0]
        if not bool(torch.isfinite(x).all()):
            raise ValueError(f"candidates[{name!r}] has non-finite values")
        _check_event(component, x[0], name)
        converted[name] = x
    assert size is not None
    R = state.num_particles
    if weights is None:
        w = state.normalized_weights()
    else:
        w = torch.as_tensor(weights, device=device, dtype=dtype)
        if w.shape != (R,):
            raise ValueError(f"weights must be [R] = [{R}], got shape {tuple(w.shape)}")
        if not bool(torch.isfinite(w).all()) or bool((w < 0).any()) or not float(w.sum()) > 0:
            raise ValueError("weights must be finite, non-negative and not all zero")
        w = w / w.sum()
    cost = None
    if travel_cost is not None:
        cost = torch.as_tensor(travel_cost, device=device, dtype=dtype)
        if cost.shape != (size,):
            raise ValueError(f"travel_cost must be [A] = [{size}], got shape {tuple(cost.shape)}")
        if bool(torch.isnan(cost).any()) or bool((cost < 0).any()):
            raise ValueError("travel_cost must be >= 0 (inf for unreachable), without NaN")
    if generator is not None and generator.device.type != device.type:
        raise ValueError(f"generator is on {generator.device}, the particles on {device}")
    seen = None
    if visited is not None:
        seen = torch.as_tensor(visited, device=device)
        if seen.dtype != torch.bool or seen.shape != (size,):
            raise ValueError(
                f"visited must be a bool tensor [A] = [{size}], got {seen.dtype} "
                f"{tuple(seen.shape)}"
            )
    return ScoringInputs(model, state, converted, w, generator, cost, seen)


def _check_event(component: Component, row: Tensor, name: str) -> None:
    """Raise ``ValueError`` unless ``row`` is one encoded value of ``component``.

    A row its ``validate`` accepts as a raw value is fine (a position); otherwise the row must
    be one that its ``log_predictive`` takes (an encoded bag of words); if neither, the message
    of ``validate`` is the error.
    """
    try:
        component.validate(row)
        return
    except ValueError as error:
        problem = error
    stats = component.init_stats(1, 1, device=row.device, dtype=row.dtype)
    try:
        out = component.log_predictive(stats, row.unsqueeze(0))
        if out.shape == (1, 1):
            return
    except (RuntimeError, ValueError, IndexError):
        pass
    raise ValueError(f"candidates[{name!r}]: {problem}") from problem
