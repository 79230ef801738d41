"""Planners: how the robot chooses its next destination (paper, Algorithms 2 and 3).

Every planner scores a batch of candidates against the particle state,
:meth:`Planner.score` -> :class:`Scores` (utilities ``[A]`` and the information gain ``[A]``
where the planner computes one), and :meth:`Planner.select` takes the argmax of the utilities
over the allowed ones. :func:`make_planner` builds one by its command-line name
(:func:`planners` lists them; a module saved in this package registers itself with
:func:`register_planner`).
"""

from spcoae_torch.planners.base import Planner, Scores, ScoringInputs, select
from spcoae_torch.planners.baselines import IGMin, Random
from spcoae_torch.planners.entropy import EntropyPlanner
from spcoae_torch.planners.information_gain import (
    SAMPLERS,
    AutoSampler,
    ComponentSampler,
    ExactSum,
    InformationGain,
    PooledSampler,
    Sampler,
    SupportSampler,
)
from spcoae_torch.planners.registry import (
    PlannerSpec,
    make_planner,
    option,
    planner_names,
    planner_spec,
    planners,
    register_planner,
)
from spcoae_torch.planners.travel_cost import TravelCost, TravelPenalty, WithTravelCost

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
    "SAMPLERS",
    "AutoSampler",
    "ComponentSampler",
    "ExactSum",
    "PooledSampler",
    "Sampler",
    "Scores",
    "ScoringInputs",
    "SupportSampler",
    "TravelCost",
    "TravelPenalty",
    "WithTravelCost",
    "make_planner",
    "select",
]
