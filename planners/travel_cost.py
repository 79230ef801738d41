"""Travel cost: the wrapper of Eq. argmax_IG_cost and the nearest-first baseline.

``TravelCost(a)`` is the A* path length in cells from the robot's position to candidate ``a``
(the environment's ``travel_costs(from_xy)``); it reaches the planners as ``travel_cost [A]``
(``inf`` for an unreachable candidate).
"""

from __future__ import annotations

import math

from torch import Tensor

from spcoae_torch.planners.base import Decision, Planner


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
