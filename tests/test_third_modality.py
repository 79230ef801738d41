"""The engine never names a modality: a toy component defined only here is used unchanged.

``DoorOpen`` is a Beta-Bernoulli flag on the concept (a third modality beside position and
words). The filter with it matches exact enumeration that includes its closed-form evidence.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from reference import enumerate_posterior
from scipy.special import betaln, logsumexp
from test_filter_exact import ONE_WORD, XS, H, bags_of, build

from spcoae_torch.engine import ParticleFilter
from spcoae_torch.engine.model import SpatialConceptModel
from spcoae_torch.models.base import Component, Stats, add_to_slot
from spcoae_torch.observation import Observation

A, B = 0.7, 1.3
FLAGS = [1, 1, 0, 0]


class DoorOpen(Component):
    """A 0/1 flag with a Beta(a, b) prior per concept; stats ``ones, n [R, L]``."""

    event_dim = 0

    def __init__(self, a=A, b=B):
        super().__init__("door_open", "C")
        self.a, self.b = a, b

    def validate(self, value):
        if value not in (0, 1):
            raise ValueError(f"door_open must be 0 or 1, got {value!r}")

    def encode(self, value, *, device, dtype):
        return torch.tensor(float(value), device=device, dtype=dtype)

    def init_stats(self, num_particles, num_slots, *, device, dtype) -> Stats:
        zeros = torch.zeros(num_particles, num_slots, device=device, dtype=dtype)
        return {"ones": zeros, "n": zeros.clone()}

    def log_predictive(self, stats, x):
        p_one = (stats["ones"] + self.a) / (stats["n"] + self.a + self.b)
        x = x.unsqueeze(-1)
        return x * torch.log(p_one) + (1 - x) * torch.log1p(-p_one)

    def update(self, stats, x, slot):
        return {
            "ones": add_to_slot(stats["ones"], slot, x),
            "n": add_to_slot(stats["n"], slot, 1.0),
        }

    def posterior_mean(self, stats):
        return {"p": (stats["ones"] + self.a) / (stats["n"] + self.a + self.b)}

    def sample(self, stats, slot, generator):
        p = self.posterior_mean(stats)["p"].expand(*slot.shape, -1).gather(-1, slot[..., None])
        return torch.bernoulli(p.squeeze(-1), generator=generator)

    def entropy(self, stats):
        a, b = stats["ones"] + self.a, stats["n"] - stats["ones"] + self.b
        return torch.distributions.Beta(a, b).entropy()


def test_filter_with_a_third_modality_matches_enumeration():
    paper = build(3, 3, "paper")
    model = SpatialConceptModel([*paper.components, DoorOpen()], paper.prior)
    pf = ParticleFilter(model, 20000, seed=3)
    for x, w, f in zip(XS[:4], ONE_WORD[:4], FLAGS, strict=True):
        pf.update(Observation(position=x.tolist(), words=w, door_open=f))
    assignments, log_joints = enumerate_posterior(XS[:4], bags_of(ONE_WORD[:4]), L=3, K=3, **H)
    flags = np.array(FLAGS)
    for m, (c, _) in enumerate(assignments):
        c = np.array(c)
        for l in set(c.tolist()):
            ones, n = flags[c == l].sum(), (c == l).sum()
            log_joints[m] += betaln(A + ones, B + n - ones) - betaln(A, B)
    assert pf.log_evidence == pytest.approx(float(logsumexp(log_joints)), abs=0.03)
    means = pf.posterior_means()
    assert means["door_open.p"].shape == (20000, 3)


def test_an_observation_may_leave_a_modality_out():
    paper = build(2, 2, "paper")
    model = SpatialConceptModel([*paper.components, DoorOpen()], paper.prior)
    pf = ParticleFilter(model, 50, seed=0)
    pf.update(Observation(position=[0.0, 0.0], words=["a"]))
    pf.update(Observation(position=[0.0, 0.1], words=["a"], door_open=1))
    assert float(pf.state.stats["door_open"]["n"].sum(-1).max()) == 1.0
