"""``farthest``: farthest-first traversal, the covering baseline.

    utility(a) = min_{v ∈ V} d(v, a),

the A* path length in cells from candidate ``a`` to the nearest of the places ``V`` the robot
has stood at when it chose so far: the start at the first decision, the visited candidates
after it. The planner is given ``TravelCost(a)`` from the robot's current position only
(``inputs.travel_cost``), and the robot stands at the candidate it visited last, so the
planner keeps the running minimum of the travel costs it is given during one exploration:

    m_1 = d(start, ·),   m_n = min(m_{n−1}, d(v_{n−1}, ·)),

and the argmax over the unvisited candidates is the next point of a farthest-first traversal
(Gonzalez 1985) seeded at the start. The start counts as a visited place (it is where the
robot has been); a call with nothing visited (``inputs.visited`` all false, or not given)
starts a new exploration. A visited candidate's own value is 0 whatever cost it is given:
with revisits the explorer prices a stay as the cheapest move
(:func:`~spcoae_torch.planners.travel_cost.price_stays`), which would otherwise keep the
robot's own candidate the farthest. The memory is the planner's only state: a planner resumed from a
checkpoint mid-exploration starts again from the robot's position (a ``UserWarning`` says so).
No information gain: it does not look at the particles.
"""

from __future__ import annotations

import warnings

import torch
from torch import Tensor

from spcoae_torch.planners.base import Planner, Scores, ScoringInputs
from spcoae_torch.planners.registry import register_planner


class Farthest(Planner):
    """The candidate farthest (A* cells) from every place visited so far."""

    name = "farthest"

    def __init__(self) -> None:
        self._nearest: Tensor | None = None  # m_n: [A] cells to the nearest visited place
        self._visited = -1  # how many candidates were visited when m_n was last updated

    def evaluate(self, inputs: ScoringInputs) -> Scores:
        cost = inputs.require_travel_cost(self.name)
        visited = 0 if inputs.visited is None else int(inputs.visited.sum())
        fresh = (
            visited == 0
            or self._nearest is None
            or self._nearest.shape != cost.shape
            or not self._visited <= visited <= self._visited + 1
        )
        if fresh and visited > 0:
            warnings.warn(
                f"farthest: {visited} candidates visited but no memory of where the robot "
                "stood before (a resumed or reused planner): farthest from the robot's "
                "position only",
                UserWarning,
                stacklevel=3,
            )
        nearest = cost if fresh else torch.minimum(self._nearest, cost)
        if inputs.visited is not None:  # a visited candidate is 0 cells from the visited set,
            nearest = torch.where(inputs.visited, torch.zeros_like(nearest), nearest)
            # whatever cost it was given (with revisits a stay is priced as the cheapest move)
        self._nearest, self._visited = nearest, visited
        return Scores(nearest.clone())


@register_planner(
    "farthest",
    label="Farthest first",
    summary="the candidate farthest (A* cells) from every place visited so far",
    order=30,
)
def _farthest(options: object) -> Farthest:
    return Farthest()
