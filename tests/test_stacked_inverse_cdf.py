"""The bag of words' stacked search (``rng.stacked_inverse_cdf``): the indices of one
``searchsorted`` over the rows' CDFs stacked and shifted by their rank, to the bit, for rows
with empty bins, with CDF values and uniforms exactly on the guide table's bucket edges, with
uniforms that round up to the next row, for many rows of high rank and for a table too large
to build (every uniform searched)."""

from __future__ import annotations

import pytest
import torch

import spcoae_torch.rng as rng
from spcoae_torch.rng import guide_buckets, stacked_inverse_cdf


def stacked_search(cdf: torch.Tensor, rank: torch.Tensor, uniforms: torch.Tensor) -> torch.Tensor:
    """The definition: one search of ``rank + u`` in the stacked, shifted CDFs."""
    Q, G = cdf.shape
    stacked = (cdf + torch.arange(Q, dtype=cdf.dtype).unsqueeze(-1)).reshape(-1)
    index = torch.searchsorted(stacked, rank.unsqueeze(-1).to(cdf.dtype) + uniforms, right=True)
    return (index - rank.unsqueeze(-1) * G).clamp_(0, G - 1)


def cdfs(Q: int, G: int, generator: torch.Generator) -> torch.Tensor:
    """``[Q, G]`` normalised CDFs, a third of the bins empty, some values on bucket edges."""
    weights = torch.rand(Q, G, generator=generator, dtype=torch.float64)
    weights = torch.where(weights < 1 / 3, 0.0, weights)
    weights[:, G // 2] += 1.0
    cdf = weights.cumsum(-1)
    cdf = cdf / cdf[:, -1:]
    edges = torch.randint(1, 64, (Q, G), generator=generator).to(torch.float64) / 64
    on_edge = torch.rand(Q, G, generator=generator) < 0.2  # values j / B exactly (B >= 64)
    return torch.where(on_edge, edges, cdf).sort(-1).values.contiguous()


def uniforms(N: int, num: int, cdf: torch.Tensor, g: torch.Generator) -> torch.Tensor:
    """Uniforms, a quarter of them on the CDF's own values or on bucket edges, some just
    below 1 (where ``rank + u`` rounds to ``rank + 1`` for a high rank)."""
    u = torch.rand(N, num, generator=g, dtype=torch.float64)
    picks = cdf.reshape(-1)[torch.randint(cdf.numel(), (N, num), generator=g)]
    edges = torch.randint(0, 4096, (N, num), generator=g).to(torch.float64) / 4096
    kind = torch.randint(0, 8, (N, num), generator=g)
    u = torch.where(kind == 0, picks.clamp(max=1 - 2**-53), u)
    u = torch.where(kind == 1, edges, u)
    return torch.where(kind == 2, torch.full_like(u, 1 - 2**-53), u)


@pytest.mark.parametrize("Q, G", [(1, 1), (3, 7), (57, 200), (40, 1000), (3000, 50)])
@pytest.mark.parametrize("seed", range(3))
def test_the_indices_of_the_stacked_search(Q, G, seed):
    g = torch.Generator().manual_seed(seed)
    cdf = cdfs(Q, G, g)
    rank = torch.randint(0, Q, (4000,), generator=g)
    buckets = guide_buckets(Q, G, 2**40)  # the table's size, given uniforms enough
    num = max(5, -(-Q * buckets // 4000))  # that many
    assert guide_buckets(Q, G, 4000 * num) == buckets  # every case here builds one
    u = uniforms(4000, num, cdf, g)
    assert torch.equal(stacked_inverse_cdf(cdf, rank, u), stacked_search(cdf, rank, u))


def test_without_a_guide_table_every_uniform_is_searched(monkeypatch):
    """A table of too many entries is not built (fewer buckets than categories)."""
    monkeypatch.setattr(rng, "GUIDE_ENTRIES", 8)
    assert guide_buckets(20, 30, 1500) is None
    g = torch.Generator().manual_seed(9)
    cdf = cdfs(20, 30, g)
    rank = torch.randint(0, 20, (500,), generator=g)
    u = uniforms(500, 3, cdf, g)
    assert torch.equal(stacked_inverse_cdf(cdf, rank, u), stacked_search(cdf, rank, u))


def test_values_that_round_onto_a_bucket_edge_at_a_high_rank():
    """At rank 2047 the stacked values are rounded to multiples of 2⁻⁴²: a CDF value just above
    the edge 1/4 and a uniform just below it both round to ``2047.25``, so the search counts
    that value (index 1). Only the values the search compares, ``(cdf + q) − q``, put it at
    or below the uniform's bucket; the CDF itself would leave that bucket free of values and
    answer 0."""
    Q, delta = 2048, 2.0**-45  # G = 4 categories
    cdf = torch.tensor([0.25, 0.5, 0.75, 1.0], dtype=torch.float64).repeat(Q, 1)
    cdf[-1, 0] += delta
    rank = torch.tensor([Q - 1, Q - 1, 0])
    u = torch.tensor([[0.25 - delta], [0.25 - 2**-41], [0.25 - delta]], dtype=torch.float64)
    u = u.repeat(1, Q * 64 // 3 + 1)  # enough uniforms for the table (B = 64)
    assert guide_buckets(Q, 4, u.numel()) == 64
    expected = stacked_search(cdf, rank, u)
    assert expected[:, 0].tolist() == [1, 0, 0]
    assert torch.equal(stacked_inverse_cdf(cdf, rank, u), expected)


def test_a_uniform_of_one_and_few_uniforms_are_the_search_s_too():
    """``u = 1`` (outside ``[0, 1)``, in the last bucket, which is always searched), and fewer
    uniforms than the table's buckets (the plain search, no table built)."""
    g = torch.Generator().manual_seed(10)
    cdf = cdfs(6, 9, g)
    rank = torch.randint(0, 6, (3000,), generator=g)
    u = torch.where(torch.rand(3000, 2, generator=g) < 0.3, 1.0, uniforms(3000, 2, cdf, g))
    assert guide_buckets(6, 9, u.numel()) is not None
    assert torch.equal(stacked_inverse_cdf(cdf, rank, u), stacked_search(cdf, rank, u))
    few = rank[:5], u[:5]
    assert guide_buckets(6, 9, few[1].numel()) is None
    assert torch.equal(stacked_inverse_cdf(cdf, *few), stacked_search(cdf, *few))
