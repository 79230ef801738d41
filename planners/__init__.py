"""Planners: how the robot chooses its next destination (paper, Algorithms 2 and 3).

Every planner scores a batch of candidates against the particle state,
:meth:`Planner.score` -> utilities ``[A]``, and :meth:`Planner.select` takes the argmax over the
allowed ones. :func:`make_planner` builds one by its command-line name (:data:`PLANNERS`).
"""

from planners.base import Planner, select
from planners.baselines import IGMin, Random
from planners.entropy import EntropyPlanner
from planners.information_gain import InformationGain
from planners.registry import PLANNERS, make_planner
from planners.travel_cost import TravelCost, WithTravelCost

__all__ = [
    "PLANNERS",
    "EntropyPlanner",
    "IGMin",
    "InformationGain",
    "Planner",
    "Random",
    "TravelCost",
    "WithTravelCost",
    "make_planner",
    "select",
]
