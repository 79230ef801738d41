"""The planners take ``VisionFeatures`` as a sampled modality with no edit.

Two particles that agree on positions and words but not on the concepts: particle 0 puts the
images of both rooms into one concept, particle 1 gives each room its own. The words ("room"
everywhere) cannot tell them apart; the images can when the rooms look different. The
information gain at a room must then grow with vision in the model, and stay where the words
alone put it when both rooms look the same (at J = 2000 per particle: 0.27 nats per
pseudo-observation at each room with distinct images, 0.01 with alike ones, 0.00 without vision).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch

from spcoae_torch.engine.concept_prior import ConceptPrior
from spcoae_torch.engine.model import SpatialConceptModel
from spcoae_torch.models import BagOfWords, GaussianPosition, VisionFeatures
from spcoae_torch.planners import EntropyPlanner, InformationGain

F64 = torch.float64
CPU = torch.device("cpu")
ROOMS = np.array([[0.0, 0.0], [4.0, 4.0]])
CANDIDATES = torch.tensor([[0.0, 0.2], [4.0, 3.8], [8.0, -4.0]], dtype=F64)
CLASSES = 10


def build(vision: VisionFeatures | None) -> SpatialConceptModel:
    components = [
        GaussianPosition(kappa0=0.01, V0=[[0.5, 0.0], [0.0, 0.5]], nu0=4.0),
        BagOfWords(0.1, vocabulary=["room", "hall"]),
    ]
    return SpatialConceptModel(
        [*components, *([vision] if vision else [])], ConceptPrior(1.0, 0.5, L=3, K=3)
    )


def image(room: int, looks_alike: bool) -> np.ndarray:
    f = np.zeros(CLASSES)
    f[0 if looks_alike else room] = 90
    f[5] = 10
    return f


def two_particles(model: SpatialConceptModel, looks_alike: bool = False):
    """Particle 0: one concept for both rooms; particle 1: a concept per room (4 visits each)."""
    state = model.init_state(2, device=CPU, dtype=F64)
    n_ci, stats = state.n_ci, state.stats
    rng = np.random.default_rng(0)
    for n in range(8):
        room = n % 2
        observation = {
            "position": (ROOMS[room] + rng.normal(0, 0.2, 2)).tolist(),
            "words": ["room"],
            "vision": image(room, looks_alike),
        }
        observation = {k: v for k, v in observation.items() if k in model.names}
        encoded = model.encode(observation, device=CPU, dtype=F64)
        batched = {name: x.unsqueeze(0) for name, x in encoded.items()}
        concept = torch.tensor([0, room])
        position = torch.tensor([room, room])
        n_ci, stats = model.assign(n_ci, stats, batched, concept, position)
    return replace(state, n_ci=n_ci, stats=stats)


def ig(model, state, form="conditional", seed=0, J=300):
    planner = InformationGain(form, J, normalise=True)
    generator = torch.Generator().manual_seed(seed)
    return planner.score(model, state, {"position": CANDIDATES}, generator=generator).utilities


def test_information_gain_scores_candidates_with_vision_sampled(monkeypatch):
    vision = VisionFeatures(CLASSES, 0.1)
    model = build(vision)
    calls = []
    original = vision.sample
    monkeypatch.setattr(vision, "sample", lambda *a: calls.append(a[1].shape) or original(*a))
    for form in ("paper", "conditional", "bayes"):
        value = ig(model, two_particles(model), form, J=10)
        assert value.shape == (3,) and torch.isfinite(value).all()
    assert calls  # the images were drawn through the component
    with pytest.raises(ValueError, match="finite support"):  # images have none: no exact mode
        InformationGain(mode="exact").score(model, two_particles(model), {"position": CANDIDATES})


def test_information_gain_counts_what_the_robot_would_see():
    words_only = build(None)
    baseline = ig(words_only, two_particles(words_only))
    with_vision = build(VisionFeatures(CLASSES, 0.1))
    informative = ig(with_vision, two_particles(with_vision, looks_alike=False))
    alike = ig(with_vision, two_particles(with_vision, looks_alike=True))
    # At both rooms the images tell the particles apart: the mutual information grows.
    assert (informative[:2] > baseline[:2] + 0.05).all(), (informative, baseline)
    # When the rooms look alike, the images add little (only through the concepts' sizes:
    # 8 images in one concept against 4 and 4 make predictives of different sharpness).
    assert ((alike - baseline)[:2] < 0.2 * (informative - baseline)[:2]).all(), (alike, baseline)


def test_entropy_planner_takes_vision_too():
    model = build(VisionFeatures(CLASSES, 0.1))
    generator = torch.Generator().manual_seed(0)
    value = (
        EntropyPlanner(num_pseudo=4)
        .score(model, two_particles(model), {"position": CANDIDATES}, generator=generator)
        .utilities
    )
    assert value.shape == (3,) and torch.isfinite(value).all()
