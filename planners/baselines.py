"""Baselines of the paper ("Comparison methods"): Random and IG min.

(The travel-cost baseline, (D), is :class:`spcoae_torch.planners.travel_cost.TravelCost`.)
"""

from __future__ import annotations

from dataclasses import asdict
from typing import Any

import torch

from spcoae_torch.planners.base import Planner, Scores, ScoringInputs
from spcoae_torch.planners.information_gain import InformationGain, InformationGainOptions
from spcoae_torch.planners.registry import register_planner


class Random(Planner):
    """(C) Random: i.i.d. uniform utilities, so the argmax over the allowed candidates is
    uniform over them."""

    name = "random"

    def evaluate(self, inputs: ScoringInputs) -> Scores:
        generator = inputs.require_generator(self.name)
        utilities = torch.rand(
            inputs.num_candidates,
            generator=generator,
            device=generator.device,
            dtype=inputs.weights.dtype,
        )
        return Scores(utilities)


class IGMin(Planner):
    """(E) IG min: the smallest information gain first, ``utility = −IG`` (any IG options);
    the information gain is the wrapped planner's.

    Args:
        **options: passed to :class:`~spcoae_torch.planners.information_gain.InformationGain`.
    """

    name = "ig-min"

    def __init__(self, **options: Any) -> None:
        self.ig = InformationGain(**options)

    def __repr__(self) -> str:
        return f"IGMin({self.ig!r})"

    def evaluate(self, inputs: ScoringInputs) -> Scores:
        scores = self.ig.evaluate(inputs)
        return Scores(-scores.utilities, scores.information_gain)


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
