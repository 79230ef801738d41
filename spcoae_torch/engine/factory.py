"""The paper's model, position + words, built from :class:`Hyperparameters` (glue code)."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Literal

from spcoae_torch.engine.concept_prior import ConceptPrior
from spcoae_torch.engine.hyperparams import Hyperparameters
from spcoae_torch.engine.model import SpatialConceptModel
from spcoae_torch.models.bag_of_words import BagOfWords, Predictive
from spcoae_torch.models.base import Component
from spcoae_torch.models.gaussian_position import GaussianPosition


def paper_model(
    hyper: Hyperparameters | None = None,
    *,
    word_predictive: Predictive = "paper",
    pseudo_length: int | Literal["observed"] = 1,
    vocabulary: Iterable[str] | None = None,
    extra: Iterable[Component] = (),
) -> SpatialConceptModel:
    """SpCoAE's model: ``GaussianPosition`` ("position", on i) and ``BagOfWords`` ("words", on
    C), with any ``extra`` components (another modality) added unchanged."""
    h = hyper or Hyperparameters()
    components: list[Component] = [
        GaussianPosition(m0=h.m0, kappa0=h.kappa0, V0=h.V0, nu0=h.nu0),
        BagOfWords(
            h.beta, vocabulary=vocabulary, predictive=word_predictive, pseudo_length=pseudo_length
        ),
        *extra,
    ]
    return SpatialConceptModel(components, ConceptPrior(alpha=h.alpha, gamma=h.gamma, L=h.L, K=h.K))
