"""Each resampler is its definition, draw for draw, and takes its randomness from the
generator it is given alone (found by mutation testing, docs/testing.md).

tests/test_resampling.py checks the laws of the ancestor counts; here the schemes are written
out in numpy (Douc, Cappé and Moulines 2005) on the same uniforms, drawn from a generator with
the same seed in the weights' dtype: multinomial sorts M independent uniforms, stratified
takes (m + u_m) / M, systematic (m + u) / M with one u, residual keeps ⌊M w⌋ copies and draws
the rest multinomially from the residuals; the ancestor of a uniform v is the first particle
whose cumulative weight exceeds v.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from spcoae_torch.engine.resampling import RESAMPLERS, get_resampler

WEIGHTS = torch.tensor([0.07, 0.31, 0.0, 0.17, 0.33, 0.12], dtype=torch.float64)


def inverse_cdf(weights: np.ndarray, v: np.ndarray) -> np.ndarray:
    cdf = np.cumsum(weights) / weights.sum()
    return np.minimum(np.searchsorted(cdf, v, side="right"), len(weights) - 1)


def by_definition(name: str, weights: torch.Tensor, seed: int, M: int) -> np.ndarray:
    g = torch.Generator().manual_seed(seed)
    w = weights.numpy()

    def uniforms(shape):
        return torch.rand(shape, generator=g, dtype=weights.dtype).numpy()

    if name == "multinomial":
        return inverse_cdf(w, np.sort(uniforms(M)))
    if name == "stratified":
        return inverse_cdf(w, (np.arange(M) + uniforms(M)) / M)
    if name == "systematic":
        return inverse_cdf(w, (np.arange(M) + uniforms(())) / M)
    assert name == "residual"
    copies = np.floor(M * w).astype(int)
    kept = np.repeat(np.arange(len(w)), copies)
    rest = M - copies.sum()
    if rest == 0:
        return kept
    residual = M * w - copies
    drawn = inverse_cdf(residual, np.sort(uniforms(rest)))
    return np.sort(np.concatenate([kept, drawn]))


@pytest.mark.parametrize("name", sorted(RESAMPLERS))
@pytest.mark.parametrize("M", [6, 50, 601])
def test_each_scheme_is_its_definition(name, M):
    got = get_resampler(name)(WEIGHTS, torch.Generator().manual_seed(7), M).numpy()
    np.testing.assert_array_equal(got, by_definition(name, WEIGHTS, 7, M))


@pytest.mark.parametrize("name", sorted(RESAMPLERS))
def test_the_generator_alone_decides(name):
    resample = get_resampler(name)
    torch.manual_seed(0)
    first = resample(WEIGHTS, torch.Generator().manual_seed(3), 101)
    torch.manual_seed(1)  # another global stream
    again = resample(WEIGHTS, torch.Generator().manual_seed(3), 101)
    assert torch.equal(first, again)
    other = resample(WEIGHTS, torch.Generator().manual_seed(4), 101)
    assert not torch.equal(first, other)


def test_residual_with_one_left_to_draw():
    """M = 4, w = (0.3, 0.3, 0.4): one copy each, one more drawn from the residuals."""
    weights = torch.tensor([0.3, 0.3, 0.4], dtype=torch.float64)
    for seed in range(20):
        ancestors = get_resampler("residual")(weights, torch.Generator().manual_seed(seed), 4)
        counts = np.bincount(ancestors.numpy(), minlength=3)
        assert counts.sum() == 4 and (counts >= 1).all()
