"""Optional modalities a run may add to the paper's position + words, by name (glue code).

A run's configuration lists them (``"modalities": ["vision"]``, ``spcoae explore --modality
vision``, a method ``ig-cost+vision``); each name gives the component added to the model
(:func:`spcoae_torch.factory.paper_model`'s ``extra``) and the per-candidate entry of the
environment (:attr:`Environment.extras`) that the teacher reads for it. Adding a modality to the
commands is one entry of :data:`MODALITIES`; the engine, the planners and the experiments take
the component as they take any other.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass

from models.base import Component
from models.vision_features import VisionFeatures
from spcoae_torch.errors import UserError


@dataclass(frozen=True)
class OptionalModality:
    """One optional modality: its observation key, the environment entry that holds each
    candidate's value, and how to make its component."""

    name: str
    source: str
    make: Callable[[], Component]
    description: str


#: The optional modalities, by the name a configuration gives.
MODALITIES: dict[str, OptionalModality] = {
    "vision": OptionalModality(
        name="vision",
        source="features_path",
        make=lambda: VisionFeatures(name="vision"),
        description="GoogLeNet class probabilities of the camera image (SIGVerse teaching mode), "
        "Dirichlet-multinomial on C, one image weighing as one draw",
    ),
}


def check_modalities(names: Iterable[str]) -> list[str]:
    """``names`` as a list, each known and given once; :class:`UserError` otherwise."""
    names = list(names)
    unknown = [n for n in names if n not in MODALITIES]
    if unknown:
        raise UserError(f"unknown modality {unknown[0]!r}; known: {', '.join(MODALITIES)}")
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise UserError(f"modality given twice: {', '.join(repeated)}")
    return names


def extra_components(names: Iterable[str]) -> list[Component]:
    """A fresh component for each named modality, in order."""
    return [MODALITIES[n].make() for n in check_modalities(names)]


def teacher_sources(names: Iterable[str]) -> dict[str, str]:
    """``{observation key: environment entry}`` for the teacher's ``include``."""
    return {n: MODALITIES[n].source for n in check_modalities(names)}
