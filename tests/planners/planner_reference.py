"""Tiny models, exactly enumerated posteriors and brute-force IG references for the planners.

The references use only :meth:`SpatialConceptModel.log_joint` (the terms of Eq. qn, tested
by the core's own tests) and plain loops over the support: none of the planners' tables,
deduplication or matrix tricks. On a state holding *every* assignment of the observed data
with its exact posterior weight they give the ``R -> ∞`` limit of each IG form.
"""

from __future__ import annotations

import contextlib
import itertools
import math
from collections.abc import Iterator, Sequence
from typing import Any

import torch
from torch import Tensor

from spcoae_torch.engine import ParticleFilter
from spcoae_torch.engine.concept_prior import ConceptPrior
from spcoae_torch.engine.model import SpatialConceptModel
from spcoae_torch.engine.particles import Genealogy, ParticleState
from spcoae_torch.models.bag_of_words import BagOfWords
from spcoae_torch.models.base import Component, Stats, add_to_slot
from spcoae_torch.models.gaussian_position import GaussianPosition

DTYPE = torch.float64
WORDS = ["kitchen", "bedroom", "toilet"]

#: N = 5 observations in two rooms and a corridor, one word each (Experiment I's kind).
OBSERVATIONS: list[dict[str, Any]] = [
    {"position": [-1.0, 0.0], "words": ["kitchen"]},
    {"position": [1.1, 0.2], "words": ["bedroom"]},
    {"position": [-0.7, 0.4], "words": ["kitchen"]},
    {"position": [0.9, -0.3], "words": ["toilet"]},
    {"position": [0.1, 1.2], "words": ["bedroom"]},
]

#: Candidates: on the data, between the rooms, and far away.
CANDIDATES = torch.tensor(
    [[-1.0, 0.1], [1.0, 0.0], [0.0, 1.0], [0.0, -1.5], [3.0, 3.0]], dtype=DTYPE
)


def tiny_model(
    *, L: int = 3, K: int = 3, words: Sequence[str] = WORDS, extra: Sequence[Component] = ()
) -> SpatialConceptModel:
    """The paper's model (Experiment I hyperparameters) at ``L = K = 3``, a fixed vocabulary."""
    components: list[Component] = [
        GaussianPosition(m0=(0.0, 0.0), kappa0=0.001, V0=((1.5, 0.0), (0.0, 1.5)), nu0=4.0),
        BagOfWords(0.01, vocabulary=list(words), pseudo_length=1),
        *extra,
    ]
    return SpatialConceptModel(components, ConceptPrior(alpha=1.0, gamma=0.1, L=L, K=K))


@contextlib.contextmanager
def observed_lengths(model: SpatialConceptModel) -> Iterator[None]:
    """Inside: the words' pseudo-utterances as long as those heard (``pseudo_length=
    "observed"``), which have no finite support."""
    words = model.component("words")
    length = words.pseudo_length
    words.pseudo_length = "observed"
    try:
        yield
    finally:
        words.pseudo_length = length


class Flag(Component):
    """A toy 0/1 modality with a Beta(a, b) prior per slot (for planners that never name it)."""

    event_dim = 0

    def __init__(self, name: str = "flag", attach: str = "C", a: float = 0.7, b: float = 1.3):
        super().__init__(name, attach)  # type: ignore[arg-type]
        self.a, self.b = a, b

    def validate(self, value: Any) -> None:
        if float(value) not in (0.0, 1.0):
            raise ValueError(f"{self.name} must be 0 or 1, got {value!r}")

    def encode(self, value: Any, *, device: torch.device, dtype: torch.dtype) -> Tensor:
        return torch.tensor(float(value), device=device, dtype=dtype)

    def init_stats(self, num_particles, num_slots, *, device, dtype) -> Stats:
        zeros = torch.zeros(num_particles, num_slots, device=device, dtype=dtype)
        return {"ones": zeros, "n": zeros.clone()}

    def _p_one(self, stats: Stats) -> Tensor:
        return (stats["ones"] + self.a) / (stats["n"] + self.a + self.b)

    def log_predictive(self, stats: Stats, x: Tensor) -> Tensor:
        p = self._p_one(stats)
        x = x.unsqueeze(-1)
        return x * p.log() + (1 - x) * (1 - p).log()

    def update(self, stats: Stats, x: Tensor, slot: Tensor) -> Stats:
        return {
            "ones": add_to_slot(stats["ones"], slot, x),
            "n": add_to_slot(stats["n"], slot, 1.0),
        }

    def posterior_mean(self, stats: Stats) -> dict[str, Tensor]:
        return {"p": self._p_one(stats)}

    def sample(self, stats: Stats, slot: Tensor, generator: torch.Generator) -> Tensor:
        p = self._p_one(stats).expand(*slot.shape, -1).gather(-1, slot.unsqueeze(-1))
        u = torch.rand(p.shape, generator=generator, device=p.device, dtype=p.dtype)
        return (u < p).to(p.dtype).squeeze(-1)

    def entropy(self, stats: Stats) -> Tensor:
        a, b = stats["ones"] + self.a, stats["n"] - stats["ones"] + self.b
        return torch.distributions.Beta(a, b).entropy()

    def enumerate_support(self, *, device, dtype) -> Tensor:
        return torch.tensor([0.0, 1.0], device=device, dtype=dtype)


def enumerated_state(model: SpatialConceptModel, observations: Sequence[dict]) -> ParticleState:
    """One particle per assignment ``(C_1:N, i_1:N)`` with its exact log posterior weight.

    ``log_weights[h] = log p(C, i, X)`` (product of the terms of Eq. qn at the assignment).
    """
    L, K, N = model.L, model.K, len(observations)
    histories = torch.tensor(list(itertools.product(range(L * K), repeat=N)), dtype=torch.long)
    H = histories.shape[0]
    state = model.init_state(H, device=torch.device("cpu"), dtype=DTYPE)
    n_ci, stats = state.n_ci, state.stats
    log_w = torch.zeros(H, dtype=DTYPE)
    genealogy = Genealogy()
    for n, observation in enumerate(observations):
        encoded = model.encode(observation, device=torch.device("cpu"), dtype=DTYPE)
        batched = {name: x.unsqueeze(0) for name, x in encoded.items()}
        terms = model.log_joint(n_ci, stats, batched).flatten(-2)  # [H, L K]
        choice = histories[:, n]
        log_w = log_w + terms.gather(1, choice.unsqueeze(1)).squeeze(1)
        concept, position = choice // K, choice % K
        n_ci, stats = model.assign(n_ci, stats, batched, concept, position)
        genealogy = genealogy.append(concept, position)
    return ParticleState(
        n_ci=n_ci,
        stats=stats,
        log_weights=log_w,
        log_evidence=torch.logsumexp(log_w, 0),
        genealogy=genealogy,
    )


def filtered_state(
    model: SpatialConceptModel, observations: Sequence[dict], R: int, seed: int
) -> ParticleState:
    """The particle filter's state after the observations (resampling every step)."""
    pf = ParticleFilter(model, R, seed=seed, dtype=DTYPE)
    for observation in observations:
        pf.update(observation)
    return pf.state


def disputed_state(
    model: SpatialConceptModel, R: int = 20, *, at_b: int = 2, spread: float = 0.0
) -> ParticleState:
    """Half the particles heard "kitchen" twice at A = (-2, 0), half "bedroom" (in another
    concept); all heard "toilet" ``at_b`` times at B = (2, 0): the particles disagree about
    the words at A only. Visit ``n`` is moved by ``spread · (n % 3 − 1, n // 3 % 3 − 1)`` m (a
    3 x 3 pattern), so that the positions heard at a place are not all alike."""
    A, B = [-2.0, 0.0], [2.0, 0.0]
    state = model.init_state(R, device=torch.device("cpu"), dtype=DTYPE)
    n_ci, stats, genealogy = state.n_ci, state.stats, Genealogy()
    eye = torch.eye(3, dtype=DTYPE)
    half = torch.arange(R) < R // 2
    at_a = torch.where(half[:, None], eye[0], eye[1])  # kitchen | bedroom, per particle
    concept_a = torch.where(half, 0, 2)
    toilet, one = eye[2].expand(R, 3), torch.ones(R, dtype=torch.long)
    visits = [(A, at_a, concept_a, 0)] * 2 + [(B, toilet, one, 1)] * at_b
    for n, (position, words, concept, k) in enumerate(visits):
        x = torch.tensor([position], dtype=DTYPE)  # [1, 2]
        if spread:
            x = x + spread * torch.tensor([[n % 3 - 1.0, n // 3 % 3 - 1.0]], dtype=DTYPE)
        slot = torch.full((R,), k)
        n_ci, stats = model.assign(n_ci, stats, {"position": x, "words": words}, concept, slot)
        genealogy = genealogy.append(concept, slot)
    return ParticleState(
        n_ci=n_ci,
        stats=stats,
        log_weights=torch.zeros(R, dtype=DTYPE),
        log_evidence=torch.zeros((), dtype=DTYPE),
        genealogy=genealogy,
    )


def joint_support(model: SpatialConceptModel, given: Sequence[str]) -> list[dict[str, Tensor]]:
    """Every joint value of the sampled modalities, each ``{name: [*event]}``."""
    sampled = [c for c in model.components if c.name not in given]
    supports = [c.enumerate_support(device=torch.device("cpu"), dtype=DTYPE) for c in sampled]
    return [
        {c.name: s[i] for c, s, i in zip(sampled, supports, index, strict=True)}
        for index in itertools.product(*[range(s.shape[0]) for s in supports])
    ]


def brute_force_ig(
    model: SpatialConceptModel,
    state: ParticleState,
    candidate: dict[str, Tensor],
    form: str,
    weights: Tensor | None = None,
) -> float:
    """Per-pseudo-observation IG of one candidate (``candidate[name] [*event]``), exactly over
    the support: the expectation of the planner's sampling estimate given the particles."""
    w = state.normalized_weights() if weights is None else weights / weights.sum()
    given = {name: x.unsqueeze(0) for name, x in candidate.items()}
    log_px = torch.logsumexp(model.log_joint(state.n_ci, state.stats, given).flatten(-2), -1)
    total = 0.0
    q = torch.softmax(w.log() + log_px, 0)
    for value in joint_support(model, list(candidate)):
        encoded = {**given, **{name: x.unsqueeze(0) for name, x in value.items()}}
        log_joint = torch.logsumexp(
            model.log_joint(state.n_ci, state.stats, encoded).flatten(-2), -1
        )  # log p(x_a, S | Z^r) [R]
        log_cond = log_joint - log_px  # log p(S | x_a, Z^r)
        p_cond = log_cond.exp()
        if form == "paper":
            ratio = log_joint - torch.logsumexp(w.log() + log_joint, 0)
            total += float((w * p_cond * ratio).sum())
        elif form == "conditional":
            ratio = log_cond - torch.logsumexp(w.log() + log_cond, 0)
            total += float((w * p_cond * ratio).sum())
        elif form == "bayes":
            ratio = log_joint - torch.logsumexp(w.log() + log_joint, 0)
            total += float((q * p_cond * ratio).sum())
        else:
            raise ValueError(form)
    return total


def kl(p: Tensor, q: Tensor) -> float:
    """KL(p || q) of two discrete distributions."""
    mask = p > 0
    return float((p[mask] * (p[mask].log() - q[mask].log())).sum())


def standard_error(values: Sequence[float]) -> float:
    n = len(values)
    mean = sum(values) / n
    return math.sqrt(sum((v - mean) ** 2 for v in values) / (n - 1) / n)
