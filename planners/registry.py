"""Planners by their command-line names (``--planner``), with their options.

============== ======================================================== =====================
name           planner                                                  paper
============== ======================================================== =====================
``ig``         ``InformationGain(form, num_pseudo, mode, normalise)``   (A) SpCoAE, Alg. 2
``ig-cost``    ``WithTravelCost(InformationGain(...), eta=0.005)``      (B) Eq. argmax_IG_cost
``entropy``    ``EntropyPlanner(num_pseudo, per_candidate, ...)``       Alg. 3 (App. B.2)
``entropy-cost`` ``WithTravelCost(EntropyPlanner(...), eta=0.005)``     Alg. 3 with the cost
``random``     ``Random()``                                             (C) Random
``nearest``    ``TravelCost()``                                         (D) Travel cost
``ig-min``     ``IGMin(...)`` (``−IG``)                                 (E) IG min
============== ======================================================== =====================
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from typing import Any

from spcoae_torch.planners.base import Planner
from spcoae_torch.planners.baselines import IGMin, Random
from spcoae_torch.planners.entropy import EntropyPlanner
from spcoae_torch.planners.information_gain import InformationGain
from spcoae_torch.planners.travel_cost import TravelCost, WithTravelCost

#: The command-line names, in the paper's order of comparison methods.
PLANNERS: list[str] = ["ig", "ig-cost", "entropy", "entropy-cost", "random", "nearest", "ig-min"]

_BASE: dict[str, tuple[Callable[..., Planner], bool]] = {
    "ig": (InformationGain, False),
    "ig-cost": (InformationGain, True),
    "entropy": (EntropyPlanner, False),
    "entropy-cost": (EntropyPlanner, True),
    "random": (Random, False),
    "nearest": (TravelCost, False),
    "ig-min": (InformationGain, False),
}


def _accepted(factory: Callable[..., Planner]) -> list[str]:
    return [p for p in inspect.signature(factory).parameters if p not in ("self",)]


def make_planner(name: str, **options: Any) -> Planner:
    """The planner called ``name`` (one of :data:`PLANNERS`) built with ``options``.

    ``form`` (``--ig-form``), ``num_pseudo``, ``mode``, ``normalise`` ... go to the IG or entropy
    planner, ``eta`` (default 0.005, the paper's) to the travel-cost wrapper of the ``-cost``
    names. ``None`` values are ignored (unset command-line flags). An unknown name or an option
    the planner does not take raises ``ValueError`` listing what is accepted.
    """
    if name not in _BASE:
        raise ValueError(f"unknown planner {name!r}; choose one of {PLANNERS}")
    factory, with_cost = _BASE[name]
    options = {key: value for key, value in options.items() if value is not None}
    eta = options.pop("eta", 0.005) if with_cost else None
    accepted = _accepted(factory)
    unknown = sorted(set(options) - set(accepted))
    if unknown:
        allowed = accepted + (["eta"] if with_cost else [])
        raise ValueError(f"planner {name!r} does not take {unknown}; it takes {allowed}")
    planner = IGMin(**options) if name == "ig-min" else factory(**options)
    if with_cost:
        assert eta is not None
        planner = WithTravelCost(planner, eta=eta)
    return planner


def planner_options(name: str) -> list[str]:
    """The option names :func:`make_planner` accepts for ``name`` (``eta`` for ``-cost``)."""
    if name not in _BASE:
        raise ValueError(f"unknown planner {name!r}; choose one of {PLANNERS}")
    factory, with_cost = _BASE[name]
    return _accepted(factory) + (["eta"] if with_cost else [])
