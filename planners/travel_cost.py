"""Travel cost: the wrapper of Eq. argmax_IG_cost and the nearest-first baseline.

``TravelCost(a)`` is the A* path length in cells from the robot's position to candidate ``a``
(the environment's ``travel_costs(from_xy)``); it reaches the planners as ``travel_cost [A]``
(``inf`` for an unreachable candidate). :class:`WithTravelCost` holds the penalty as its own
object, :class:`TravelPenalty` (as BoTorch's ``PenalizedAcquisitionFunction`` holds a penalty
module), and subtracts it from the wrapped planner's utilities.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, fields

import numpy as np
import torch
from torch import Tensor

from spcoae_torch.planners.base import Planner, Scores, ScoringInputs
from spcoae_torch.planners.entropy import EntropyOptions, EntropyPlanner
from spcoae_torch.planners.information_gain import InformationGain, InformationGainOptions
from spcoae_torch.planners.registry import option, register_planner


class TravelPenalty:
    """``η · TravelCost(a)``, the penalty of Eq. argmax_IG_cost: ``inputs`` -> ``[A]``.

    Args:
        eta: ``η >= 0`` per cell; with ``η = 0`` the penalty is exactly 0 (not ``0 · inf =
            NaN`` for an unreachable candidate).
    """

    def __init__(self, eta: float = 0.005) -> None:
        eta = float(eta)
        if not (math.isfinite(eta) and eta >= 0):
            raise ValueError(f"eta must be a finite number >= 0, got {eta}")
        self.eta = eta

    def __repr__(self) -> str:
        return f"TravelPenalty(eta={self.eta})"

    def __call__(self, inputs: ScoringInputs, who: str = "the travel penalty") -> Tensor:
        """``[A]`` from ``inputs.travel_cost`` (``ValueError`` naming ``who`` without it)."""
        cost = inputs.require_travel_cost(who)
        if self.eta == 0:
            return torch.zeros_like(cost)
        return self.eta * cost


def price_stays(costs: np.ndarray) -> np.ndarray:
    """Travel costs ``[A]`` (cells, ``inf`` unreachable) with a stay priced as a move: every
    candidate at cost 0 (where the robot stands) costs the cheapest move to another candidate
    plus one cell.

    Why. With revisits (Experiment II) the robot's own candidate may be chosen again, and its
    A* cost is 0. At the paper's ``η = 0.005`` the nearest other candidate (16 cells away on
    ``flat6``) costs 0.08 nats, more than any IG in the first steps, when every particle
    agrees and the IG is 0 to rounding everywhere; hearing the same sentence again keeps the
    particles agreeing, so ``ig-cost`` stayed on its first candidate for all 100 steps. A
    stay is not free: it takes a step and an answer, as a move does. Priced as the cheapest
    move, a stay is chosen only for its information; the extra cell makes a stay lose a tie
    (utilities equal to rounding) by ``η`` nats, and keeps it when its IG beats every move's
    by more than ``η`` per cell of difference. Without a move (one candidate, or none
    reachable) the costs are returned as they are. The explorer applies this only when
    revisits are allowed; the travel it records stays the true A* length.
    """
    costs = np.asarray(costs, dtype=float)
    stays = costs == 0
    moves = costs[~stays & np.isfinite(costs)]
    if not stays.any() or not moves.size:
        return costs
    return np.where(stays, moves.min() + 1.0, costs)


class WithTravelCost(Planner):
    """``utility(a) = planner(a) − η · TravelCost(a)`` (paper, Eq. argmax_IG_cost).

    Wraps any planner without editing it (as BoTorch's ``PenalizedAcquisitionFunction`` wraps
    an acquisition function): it calls the wrapped planner's :meth:`~Planner.evaluate` and
    subtracts its :class:`TravelPenalty`; the information gain is the wrapped planner's,
    before the cost. The paper's ``η = 0.005`` per cell is traded against the IG at its own
    scale (summed over the ``J`` pseudo-observations).

    Args:
        planner: the wrapped planner.
        eta: ``η >= 0``; with ``η = 0`` the utilities are exactly the wrapped planner's.
    """

    def __init__(self, planner: Planner, eta: float = 0.005) -> None:
        if not isinstance(planner, Planner):
            raise ValueError(f"WithTravelCost wraps a Planner, got {planner!r}")
        self.planner, self.penalty = planner, TravelPenalty(eta)
        self.name = f"{planner.name}-cost"

    @property
    def eta(self) -> float:
        """The penalty's weight ``η`` per cell."""
        return self.penalty.eta

    def __repr__(self) -> str:
        return f"WithTravelCost({self.planner!r}, eta={self.eta})"

    def evaluate(self, inputs: ScoringInputs) -> Scores:
        penalty = self.penalty(inputs, self.name)  # [A]; raises before any work without costs
        scores = self.planner.evaluate(inputs)
        return Scores(scores.utilities - penalty, scores.information_gain)


class TravelCost(Planner):
    """The nearest candidate by path length first: ``utility(a) = −TravelCost(a)``
    (comparison method (D), "Travel cost")."""

    name = "nearest"

    def evaluate(self, inputs: ScoringInputs) -> Scores:
        return Scores(0.0 - inputs.require_travel_cost(self.name))


@dataclass(frozen=True)
class TravelCostOptions:
    """The option of every ``-cost`` planner: the weight of the travel cost.

    A ``-cost`` planner's options derive from this class and the wrapped planner's options
    (``class XCostOptions(TravelCostOptions, XOptions)``): ``__post_init__`` checks the wrapped
    planner's options first (the next ``__post_init__`` in the MRO, if any), then ``eta``.
    """

    eta: float = option(0.005, "travel-cost weight η per cell (Eq. argmax_IG_cost)", flag="eta")

    def __post_init__(self) -> None:
        wrapped_check = getattr(super(), "__post_init__", None)
        if wrapped_check is not None:
            wrapped_check()
        check_eta(self.eta)


def check_eta(eta: object, name: str = "eta") -> None:
    """``ValueError`` unless the travel-cost weight ``eta`` is a finite number >= 0 (a bool or
    a string is refused): the one check of every ``-cost`` planner's options."""
    if isinstance(eta, bool) or not isinstance(eta, int | float):
        raise ValueError(f"{name} must be a finite number >= 0, got {eta!r}")
    if not (math.isfinite(eta) and eta >= 0):
        raise ValueError(f"{name} must be a finite number >= 0, got {eta}")


def _without_eta(options: object) -> dict:
    return {f.name: getattr(options, f.name) for f in fields(options) if f.name != "eta"}  # type: ignore[arg-type]


@dataclass(frozen=True)
class InformationGainCostOptions(TravelCostOptions, InformationGainOptions):
    """``ig-cost``: the IG options and ``eta``."""


@dataclass(frozen=True)
class EntropyCostOptions(TravelCostOptions, EntropyOptions):
    """``entropy-cost``: the entropy planner's options and ``eta``."""


def _register_cost(
    name: str,
    planner: Callable[..., Planner],
    options: type[TravelCostOptions],
    *,
    label: str,
    summary: str,
    order: int,
) -> None:
    """Register ``name`` as ``WithTravelCost(planner(options but eta), eta=options.eta)``."""

    def build(values: TravelCostOptions) -> WithTravelCost:
        return WithTravelCost(planner(**_without_eta(values)), eta=values.eta)

    register_planner(name, options=options, label=label, summary=summary, order=order)(build)


_register_cost(
    "ig-cost",
    InformationGain,
    InformationGainCostOptions,
    label="SpCoAE with travel cost",
    summary="(B) SpCoAE with travel cost: IG − η · A* cells",
    order=1,
)
_register_cost(
    "entropy-cost",
    EntropyPlanner,
    EntropyCostOptions,
    label="Algorithm 3 with travel cost",
    summary="Algorithm 3 minus η · A* cells",
    order=3,
)


@register_planner(
    "nearest", label="Travel cost", summary="(D) Travel cost: the nearest candidate", order=5
)
def _nearest(options: object) -> TravelCost:
    return TravelCost()
