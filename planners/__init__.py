"""Planners: how the robot chooses its next destination (paper, Algorithms 2 and 3).

Every planner scores a batch of candidates against the particle state,
:meth:`Planner.score` -> utilities ``[A]``, and :meth:`Planner.select` takes the argmax over the
allowed ones. :func:`make_planner` builds one by its command-line name (:func:`planners` lists them;
a module saved in this package registers itself with :func:`register_planner`).
"""

from spcoae_torch.planners.base import Planner, select
from spcoae_torch.planners.baselines import IGMin, Random
from spcoae_torch.planners.entropy import EntropyPlanner
from spcoae_torch.planners.information_gain import InformationGain
from spcoae_torch.planners.registry import (
    PlannerSpec,
    make_planner,
    option,
    planner_names,
    planner_spec,
    planners,
    register_planner,
)
from spcoae_torch.planners.travel_cost import TravelCost, WithTravelCost

__all__ = [
    "PlannerSpec",
    "option",
    "planner_names",
    "planner_spec",
    "planners",
    "register_planner",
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
