"""The filter's factorised draw of (C_n, i_n) (``SpatialConceptModel.sample_assignment``)
against the ``[R, L, K]`` table it replaces: the same normaliser as the logsumexp of
``log_joint`` (1e-12 relative and absolute), the same cell as ``rng.categorical`` of the
flattened table from the same uniforms (every particle, several states and seeds), for each
modality left unobserved and with batch dims in front of the particles; and its two blocks,
``ConceptPrior.log_concept_mass`` against the sum over k of ``log_prob``, and
``rng.inverse_cdf_remainder`` against the flat inverse CDF of a product categorical on a grid
of uniforms."""

from __future__ import annotations

import pytest
import torch

from spcoae_torch.engine import ParticleFilter
from spcoae_torch.engine.concept_prior import ConceptPrior
from spcoae_torch.engine.factory import paper_model
from spcoae_torch.models.base import add_to_slot
from spcoae_torch.rng import categorical, inverse_cdf, inverse_cdf_remainder

F64 = torch.float64


def learned(steps: int, seed: int, R: int = 200) -> ParticleFilter:
    """A filter after ``steps`` observations of 4 places, 4 words (some concepts shared)."""
    pf = ParticleFilter(paper_model(), R, seed=seed)
    g = torch.Generator().manual_seed(seed)
    centres = torch.tensor([[0.0, 0.0], [3.0, 0.0], [0.0, 3.0], [3.0, 3.0]], dtype=F64)
    for n in range(steps):
        place = n % 4
        x = centres[place] + 0.4 * torch.randn(2, generator=g, dtype=F64)
        pf.update({"position": x.tolist(), "words": [f"w{place % 3}"]})
    return pf


OBSERVATIONS = {
    "both": {"position": [1.0, 2.5], "words": ["w1"]},
    "position only": {"position": [2.9, 0.2]},
    "words only": {"words": ["w2"]},
    "nothing": {},
}


@pytest.mark.parametrize("steps", [0, 3, 12])
@pytest.mark.parametrize("seen", list(OBSERVATIONS))
def test_the_draw_and_normaliser_are_those_of_the_flattened_table(steps, seen):
    pf = learned(steps, seed=steps)
    model, state = pf.model, pf.state
    encoded = {k: v.unsqueeze(0) for k, v in pf.encode(OBSERVATIONS[seen]).items()}
    table = model.log_joint(state.n_ci, state.stats, encoded).flatten(-2)  # [R, L K]
    for seed in range(3):
        concept, position, log_z = model.sample_assignment(
            state.n_ci, state.stats, encoded, torch.Generator().manual_seed(seed)
        )
        choice = categorical(table, torch.Generator().manual_seed(seed))
        assert torch.equal(concept, choice // model.K)
        assert torch.equal(position, choice % model.K)
        torch.testing.assert_close(log_z, torch.logsumexp(table, -1), rtol=1e-12, atol=1e-12)


def test_batch_dims_in_front_of_the_particles():
    pf = learned(8, seed=1, R=50)
    model, state = pf.model, pf.state
    xy = torch.tensor([[0.0, 0.0], [3.0, 3.0], [1.5, 1.5]], dtype=F64)  # [B = 3, D]
    words = pf.encode({"words": ["w0"]})["words"].expand(3, -1)
    encoded = {"position": xy[:, None], "words": words[:, None]}  # [B, 1, *event]
    table = model.log_joint(state.n_ci, state.stats, encoded).flatten(-2)  # [B, R, L K]
    concept, position, log_z = model.sample_assignment(
        state.n_ci, state.stats, encoded, torch.Generator().manual_seed(5)
    )
    choice = categorical(table, torch.Generator().manual_seed(5))
    assert concept.shape == (3, 50)
    assert torch.equal(concept * model.K + position, choice)
    torch.testing.assert_close(log_z, torch.logsumexp(table, -1), rtol=1e-12, atol=1e-12)


def test_the_concept_mass_is_the_prior_summed_over_positions():
    prior = ConceptPrior(alpha=1.3, gamma=0.4, L=5, K=4)
    g = torch.Generator().manual_seed(0)
    n_ci = torch.randint(0, 4, (6, 5, 4), generator=g).to(F64)
    n_ci[0] = 0  # no observation yet
    log_w = torch.randn(6, 4, generator=g, dtype=F64) * 3
    want = torch.logsumexp(prior.log_prob(n_ci) + log_w[:, None, :], -1)
    got = prior.log_concept_mass(n_ci, log_w.exp())
    torch.testing.assert_close(got, want, rtol=1e-13, atol=1e-13)
    concept = torch.tensor([0, 4, 2, 2, 1, 3])
    within = prior.position_mass(n_ci, concept, log_w.exp())
    rows = prior.log_prob(n_ci)[torch.arange(6), concept] + log_w
    normalised = within.log() - within.log().logsumexp(-1, keepdim=True)
    want = rows - rows.logsumexp(-1, keepdim=True)
    torch.testing.assert_close(normalised, want, rtol=1e-13, atol=1e-13)


def test_one_uniform_draws_the_pair_of_the_flat_inverse_cdf():
    g = torch.Generator().manual_seed(3)
    outer = torch.rand(2, 4, generator=g, dtype=F64)  # p(first): 2 rows of 4 categories
    outer[1, 2] = 0.0  # a category of weight 0 is never drawn
    inner = torch.rand(2, 4, 3, generator=g, dtype=F64)  # p(second | first)
    inner[0, 1, 0] = 0.0
    joint = outer[..., None] * inner / inner.sum(-1, keepdim=True)  # [2, 4, 3]
    u = (torch.arange(997, dtype=F64) / 997).expand(2, -1).T.contiguous()  # [997, 2]
    for column in range(997):
        uniforms = u[column].unsqueeze(-1)  # [2, 1]
        flat = inverse_cdf(joint.flatten(-2).cumsum(-1), uniforms).squeeze(-1)
        first, rest = inverse_cdf_remainder(outer.cumsum(-1), uniforms)
        assert ((rest >= 0) & (rest < 1)).all()
        chosen = inner[torch.arange(2), first]  # [2, 3]
        second = inverse_cdf(chosen.cumsum(-1), rest).squeeze(-1)
        assert torch.equal(first * 3 + second, flat), column


@pytest.mark.parametrize(
    ("shape", "event_dims", "slot_shape"),
    [
        ((7, 5), 0, (7,)),
        ((7, 5, 3), 1, (7,)),
        ((7, 5, 2, 2), 2, (7,)),
        ((7, 5, 3), 1, (4, 7)),
        # batch dims in front whose sizes happen to equal the statistics' (broadcast all the same)
        ((1, 1), 0, (1, 1)),
        ((3, 3), 0, (3, 3)),
        ((5, 5, 5), 1, (5, 5)),
    ],
)
def test_add_to_slot_is_the_one_hot_sum(shape, event_dims, slot_shape):
    g = torch.Generator().manual_seed(0)
    t = torch.randn(shape, generator=g, dtype=F64)
    slot = torch.randint(0, shape[1], slot_shape, generator=g)
    event = shape[2:]
    value = torch.randn(*slot_shape[:-1], 1, *event, generator=g, dtype=F64)  # [*B, 1, *E]
    onehot = torch.nn.functional.one_hot(slot, shape[1]).to(F64)
    onehot = onehot.reshape(*onehot.shape, *(1,) * event_dims)
    want = t + onehot * value.unsqueeze(value.dim() - event_dims)
    got = add_to_slot(t, slot, value, event_dims=event_dims)
    assert torch.equal(got, want)
    assert torch.equal(add_to_slot(t, slot, -1.0, event_dims=event_dims), t - onehot)
