"""Baselines of the paper ("Comparison methods"): Random and IG min.

(The travel-cost baseline, (D), is :class:`spcoae_torch.planners.travel_cost.TravelCost`.)
"""

from __future__ import annotations

from dataclasses import asdict
from typing import Any

import torch
from torch import Tensor

from spcoae_torch.planners.base import Decision, Planner
from spcoae_torch.planners.information_gain import InformationGain, InformationGainOptions
from spcoae_torch.planners.registry import register_planner


class Random(Planner):
    """(C) Random: i.i.d. uniform utilities, so the argmax over the allowed candidates is
    uniform over them."""

    name = "random"

    def _score(self, decision: Decision) -> Tensor:
        generator = decision.require_generator(self.name)
        return torch.rand(
            decision.num_candidates,
            generator=generator,
            device=generator.device,
            dtype=decision.weights.dtype,
        )


class IGMin(Planner):
    """(E) IG min: the smallest information gain first, ``utility = −IG`` (any IG options).

    Args:
        **options: passed to :class:`~spcoae_torch.planners.information_gain.InformationGain`.
    """

    name = "ig-min"

    def __init__(self, **options: Any) -> None:
        self.ig = InformationGain(**options)

    def __repr__(self) -> str:
        return f"IGMin({self.ig!r})"

    @property  # type: ignore[override]
    def last_information_gain(self) -> Tensor | None:
        """The IG of the last decision (the utility is its negative)."""
        return self.ig.last_information_gain

    def _score(self, decision: Decision) -> Tensor:
        return -self.ig._score(decision)


@register_planner("random", label="Random", summary="(C) Random: uniform over the allowed", order=4)
def _random(options: object) -> Random:
    return Random()


@register_planner(
    "ig-min",
    options=InformationGainOptions,
    label="IG min",
    summary="(E) IG min: the smallest information gain",
    order=6,
)
def _ig_min(options: InformationGainOptions) -> IGMin:
    return IGMin(**asdict(options))
