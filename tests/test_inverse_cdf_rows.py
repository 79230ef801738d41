"""The inverse CDF of shared rows with a guess (``rng.inverse_cdf_rows``), which the
rejuvenation's Gibbs sites use: the categories of ``inverse_cdf`` on the gathered rows, to
the bit, whether the guess is right, wrong, of weight zero or at either end, and at the bin
edges themselves."""

from __future__ import annotations

import pytest
import torch

from spcoae_torch.rng import categorical_cdf, categorical_cdf_rows, inverse_cdf, inverse_cdf_rows


def rows_with_empty_bins(
    U: int, M: int, generator: torch.Generator, dtype: torch.dtype = torch.float64
) -> torch.Tensor:
    """``[U, M]`` CDFs of random weights, a third of them zero (empty bins), each row > 0."""
    weights = torch.rand(U, M, generator=generator, dtype=dtype)
    weights = torch.where(weights < 1 / 3, 0.0, weights)
    weights[:, M // 2] += 1.0
    return weights.cumsum(-1)


@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
@pytest.mark.parametrize("seed", range(6))
def test_the_draws_of_the_gathered_rows_whatever_the_guess(seed, dtype):
    g = torch.Generator().manual_seed(seed)
    U, M, N = 7, 12, 400
    cdf = rows_with_empty_bins(U, M, g, dtype)
    rows = torch.randint(0, U, (N,), generator=g)
    guesses = [
        torch.randint(0, M, (U,), generator=g),  # mostly wrong
        torch.zeros(U, dtype=torch.long),  # the first bin
        torch.full((U,), M - 1),  # the last bin
        (cdf.diff(dim=-1, prepend=cdf.new_zeros(U, 1)) == 0).long().argmax(-1),  # empty bins
    ]
    u = torch.rand(N, 1, generator=g, dtype=dtype)
    expected = inverse_cdf(cdf[rows], u).squeeze(-1)
    right = torch.zeros(U, dtype=torch.long)
    right[rows] = expected  # the draw of one of the row's uniforms: right for many
    guesses.append(right)
    for likely in guesses:
        assert torch.equal(inverse_cdf_rows(cdf, rows, u, likely), expected)


def test_uniforms_on_the_bin_edges():
    # F = [1, 2, 2, 4] / 4 (one empty bin): u F[M-1] lands exactly on every edge
    cdf = torch.tensor([[1.0, 2.0, 2.0, 4.0]]) / 4.0
    cdf = cdf.double()
    u = torch.tensor([[0.0], [0.25], [0.5], [0.75], [0.5 - 2**-54]], dtype=torch.float64)
    rows = torch.zeros(5, dtype=torch.long)
    expected = inverse_cdf(cdf[rows], u).squeeze(-1)
    assert expected.tolist() == [0, 1, 3, 3, 1]
    for guess in range(4):
        likely = torch.tensor([guess])
        assert torch.equal(inverse_cdf_rows(cdf, rows, u, likely), expected), guess


@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
def test_the_generator_is_used_as_categorical_cdf_uses_it(dtype):
    g = torch.Generator().manual_seed(3)
    cdf = rows_with_empty_bins(5, 9, g, dtype)
    rows = torch.randint(0, 5, (300,), generator=g)
    likely = torch.randint(0, 9, (5,), generator=g)
    g1, g2 = torch.Generator().manual_seed(11), torch.Generator().manual_seed(11)
    a = categorical_cdf_rows(cdf, rows, likely, g1)
    b = categorical_cdf(cdf[rows], g2)
    assert torch.equal(a, b)
    assert torch.equal(g1.get_state(), g2.get_state())
