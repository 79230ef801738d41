"""What is recorded at each step: small collectors, each giving a few columns of a row.

As in N. Chopin's ``particles.collectors``: a collector has ``columns`` and
``fetch(explorer, step) -> {column: value}``; a run records with a list of them (the columns of
``steps.csv`` are theirs, in order), so a new measure is one class here and one entry in the
list, and a measure that needs what a run lacks (the ARIs need a ground truth) is left out of
that run's list instead of being filled with meaningless numbers. Each collector rounds its
values to what they mean (:attr:`Collector.decimals`: 1e-6 m for positions and travel, four
digits of an ARI), so ``steps.csv``, the checkpoint's rows and TensorBoard hold the same numbers.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from types import MappingProxyType
from typing import Any

import numpy as np
import torch

from spcoae_torch.exploration.explorer import Explorer, Step
from spcoae_torch.records.evaluation import learning_scores


class Collector(ABC):
    """One group of columns of a step's row."""

    columns: tuple[str, ...] = ()
    #: Decimal places each column is rounded to (a column not named is kept as it is).
    decimals: Mapping[str, int] = MappingProxyType({})

    @abstractmethod
    def fetch(self, explorer: Explorer, step: Step) -> dict[str, float]:
        """The values of :attr:`columns` after ``step``."""

    def rounded(self, values: Mapping[str, Any]) -> dict[str, Any]:
        """``values`` with each column of :attr:`decimals` rounded (NaN stays NaN)."""
        return {
            k: round(float(v), self.decimals[k]) if k in self.decimals else v
            for k, v in values.items()
        }


class Where(Collector):
    """The step number, the candidate chosen and its coordinates (metres)."""

    columns = ("step", "candidate", "x", "y")
    decimals = MappingProxyType({"x": 6, "y": 6})

    def fetch(self, explorer: Explorer, step: Step) -> dict[str, float]:
        d = step.decision
        return {
            "step": step.number,
            "candidate": d.index,
            "x": float(d.position[0]),
            "y": float(d.position[1]),
        }


class GroundTruthScores(Collector):
    """The weighted ARIs of C and i against the ground truth, step by step (the observed
    candidates) and with predictive padding (every candidate), as in the paper."""

    columns = ("ari_C", "ari_i", "ari_C_padded", "ari_i_padded")
    decimals = MappingProxyType(dict.fromkeys(columns, 4))

    def fetch(self, explorer: Explorer, step: Step) -> dict[str, float]:
        pf = explorer.filter
        observed = [int(a) for a in explorer.history]
        return learning_scores(
            pf.model,
            pf.state,
            pf.weights(),
            explorer.given_candidates,
            explorer.env.place_of,
            observed,
        )


class Travel(Collector):
    """The step's path length and the run's total, in cells (the paper's unit) and metres."""

    columns = ("travel_cells", "travel_m", "cumulative_cells", "cumulative_m")
    decimals = MappingProxyType(dict.fromkeys(columns, 6))  # 1e-6 m; cells of 5 cm: 5e-8 m

    def fetch(self, explorer: Explorer, step: Step) -> dict[str, float]:
        d = step.decision
        return {
            "travel_cells": d.travel_cells,
            "travel_m": d.travel_m,
            "cumulative_cells": explorer.state.travel_cells,
            "cumulative_m": explorer.state.travel_m,
        }


class InformationGainSpread(Collector):
    """The IG over the allowed candidates of the decision: max, min, mean, std (NaN for a
    planner without IG)."""

    columns = ("ig_max", "ig_min", "ig_mean", "ig_std")
    decimals = MappingProxyType(dict.fromkeys(columns, 6))  # micro-nats

    def fetch(self, explorer: Explorer, step: Step) -> dict[str, float]:
        d = step.decision
        if d.information_gain is None:
            return dict.fromkeys(self.columns, np.nan)
        ig = d.information_gain[torch.as_tensor(d.allowed)].double()
        return {
            "ig_max": float(ig.max()),
            "ig_min": float(ig.min()),
            "ig_mean": float(ig.mean()),
            "ig_std": float(ig.std()) if ig.numel() > 1 else 0.0,
        }


class FilterHealth(Collector):
    """The ESS of the update *before* resampling (after it, it is R by construction), and the
    weighted numbers of concepts and position distributions in use."""

    columns = ("ess", "concepts_used", "positions_used")
    decimals = MappingProxyType({"ess": 3, "concepts_used": 4, "positions_used": 4})

    def fetch(self, explorer: Explorer, step: Step) -> dict[str, float]:
        pf = explorer.filter
        weights = pf.weights()
        occupied = pf.occupied()
        return {
            "ess": step.update.ess,
            "concepts_used": float((weights * occupied["concepts"].to(weights)).sum()),
            "positions_used": float((weights * occupied["positions"].to(weights)).sum()),
        }


class Timing(Collector):
    """Seconds of the decision and of the update."""

    columns = ("seconds_decision", "seconds_update")
    decimals = MappingProxyType(dict.fromkeys(columns, 6))  # microseconds

    def fetch(self, explorer: Explorer, step: Step) -> dict[str, float]:
        return {"seconds_decision": step.decision.seconds, "seconds_update": step.seconds_update}


class Evidence(Collector):
    """The running log evidence ``log p(X_1:n)`` estimated by the filter."""

    columns = ("log_evidence",)
    decimals = MappingProxyType({"log_evidence": 6})

    def fetch(self, explorer: Explorer, step: Step) -> dict[str, float]:
        return {"log_evidence": explorer.filter.log_evidence}


def default_collectors(ground_truth: bool = True) -> list[Collector]:
    """The collectors of ``steps.csv``; without ``ground_truth`` no ARI is recorded."""
    scores: list[Collector] = [GroundTruthScores()] if ground_truth else []
    return [
        Where(),
        *scores,
        Travel(),
        InformationGainSpread(),
        FilterHealth(),
        Timing(),
        Evidence(),
    ]


def columns_of(collectors: Sequence[Collector]) -> list[str]:
    """The columns of a row, in order."""
    return [column for c in collectors for column in c.columns]


def measure(
    explorer: Explorer, step: Step, collectors: Sequence[Collector] | None = None
) -> dict[str, Any]:
    """One row: every collector's values after ``step`` (default: :func:`default_collectors`),
    rounded (:meth:`Collector.rounded`)."""
    row: dict[str, Any] = {}
    for collector in collectors if collectors is not None else default_collectors():
        row.update(collector.rounded(collector.fetch(explorer, step)))
    return row
