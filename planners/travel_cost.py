"""Travel cost: the wrapper of Eq. argmax_IG_cost and the nearest-first baseline.

``TravelCost(a)`` is the A* path length in cells from the robot's position to candidate ``a``
(the environment's ``travel_costs(from_xy)``); it reaches the planners as ``travel_cost [A]``
(``inf`` for an unreachable candidate).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from torch import Tensor

from spcoae_torch.planners.base import Decision, Planner
from spcoae_torch.planners.entropy import EntropyOptions, EntropyPlanner
from spcoae_torch.planners.information_gain import InformationGain, InformationGainOptions
from spcoae_torch.planners.registry import option, register_planner


class WithTravelCost(Planner):
    """``utility(a) = planner(a) − η · TravelCost(a)`` (paper, Eq. argmax_IG_cost).

    Wraps any planner without editing it (as BoTorch's ``PenalizedAcquisitionFunction`` wraps
    an acquisition function). The paper's ``η = 0.005`` per cell is traded against the IG at
    its own scale (summed over the ``J`` pseudo-observations).

    Args:
        planner: the wrapped planner.
        eta: ``η >= 0``; with ``η = 0`` the utilities are exactly the wrapped planner's.
    """

    def __init__(self, planner: Planner, eta: float = 0.005) -> None:
        if not isinstance(planner, Planner):
            raise ValueError(f"WithTravelCost wraps a Planner, got {planner!r}")
        eta = float(eta)
        if not (math.isfinite(eta) and eta >= 0):
            raise ValueError(f"eta must be a finite number >= 0, got {eta}")
        self.planner, self.eta = planner, eta
        self.name = f"{planner.name}-cost"

    def __repr__(self) -> str:
        return f"WithTravelCost({self.planner!r}, eta={self.eta})"

    @property  # type: ignore[override]
    def last_information_gain(self) -> Tensor | None:
        """The wrapped planner's IG of the last decision, before the cost."""
        return self.planner.last_information_gain

    def _score(self, decision: Decision) -> Tensor:
        cost = decision.require_travel_cost(self.name)
        utilities = self.planner._score(decision)
        if self.eta == 0:
            return utilities  # and not 0 · inf = NaN for unreachable candidates
        return utilities - self.eta * cost


class TravelCost(Planner):
    """The nearest candidate by path length first: ``utility(a) = −TravelCost(a)``
    (comparison method (D), "Travel cost")."""

    name = "nearest"

    def _score(self, decision: Decision) -> Tensor:
        return 0.0 - decision.require_travel_cost(self.name)


@dataclass(frozen=True)
class TravelCostOptions:
    """The option of every ``-cost`` planner: the weight of the travel cost."""

    eta: float = option(0.005, "travel-cost weight η per cell (Eq. argmax_IG_cost)", flag="eta")

    def __post_init__(self) -> None:
        if isinstance(self.eta, bool) or not isinstance(self.eta, int | float):
            raise ValueError(f"eta must be a finite number >= 0, got {self.eta!r}")
        if not (math.isfinite(self.eta) and self.eta >= 0):
            raise ValueError(f"eta must be a finite number >= 0, got {self.eta}")


def _without_eta(options: object) -> dict:
    return {f.name: getattr(options, f.name) for f in fields(options) if f.name != "eta"}  # type: ignore[arg-type]


@dataclass(frozen=True)
class InformationGainCostOptions(TravelCostOptions, InformationGainOptions):
    """``ig-cost``: the IG options and ``eta``."""

    def __post_init__(self) -> None:
        InformationGainOptions.__post_init__(self)
        TravelCostOptions.__post_init__(self)


@dataclass(frozen=True)
class EntropyCostOptions(TravelCostOptions, EntropyOptions):
    """``entropy-cost``: the entropy planner's options and ``eta``."""

    def __post_init__(self) -> None:
        EntropyOptions.__post_init__(self)
        TravelCostOptions.__post_init__(self)


@register_planner(
    "ig-cost",
    options=InformationGainCostOptions,
    label="SpCoAE with travel cost",
    summary="(B) SpCoAE with travel cost: IG − η · A* cells",
    order=1,
)
def _information_gain_cost(options: InformationGainCostOptions) -> WithTravelCost:
    return WithTravelCost(InformationGain(**_without_eta(options)), eta=options.eta)


@register_planner(
    "entropy-cost",
    options=EntropyCostOptions,
    label="Algorithm 3 with travel cost",
    summary="Algorithm 3 minus η · A* cells",
    order=3,
)
def _entropy_cost(options: EntropyCostOptions) -> WithTravelCost:
    return WithTravelCost(EntropyPlanner(**_without_eta(options)), eta=options.eta)


@register_planner(
    "nearest", label="Travel cost", summary="(D) Travel cost: the nearest candidate", order=5
)
def _nearest(options: object) -> TravelCost:
    return TravelCost()
