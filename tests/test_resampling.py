"""Resamplers: seeded histograms of ancestor counts against their expectations R·w."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy import stats

from spcoae_torch.engine.resampling import RESAMPLERS, get_resampler

WEIGHTS = torch.tensor([0.05, 0.3, 0.0, 0.15, 0.4, 0.1], dtype=torch.float64)
R = 600
TRIALS = 400


def counts(name: str, seed: int = 0) -> np.ndarray:
    g = torch.Generator().manual_seed(seed)
    resample = get_resampler(name)
    return np.stack(
        [
            np.bincount(resample(WEIGHTS, g, R).numpy(), minlength=len(WEIGHTS))
            for _ in range(TRIALS)
        ]
    )


@pytest.mark.parametrize("name", sorted(RESAMPLERS))
def test_mean_counts_are_r_times_weights(name):
    c = counts(name)
    expected = R * WEIGHTS.numpy()
    assert (c.sum(1) == R).all()
    assert (c[:, 2] == 0).all(), "a zero-weight particle was drawn"
    se = c.std(0, ddof=1) / np.sqrt(TRIALS) + 1e-9
    assert np.all(np.abs(c.mean(0) - expected) <= 4 * se + 1e-6)


def test_multinomial_counts_follow_the_multinomial_law():
    c = counts("multinomial")
    expected = R * WEIGHTS.numpy()
    keep = expected > 0
    pooled = c[:, keep].sum(0)
    _, p = stats.chisquare(pooled, TRIALS * expected[keep])
    assert p > 0.001
    # Variance of each count is R w (1 - w) for independent draws.
    var = R * WEIGHTS.numpy() * (1 - WEIGHTS.numpy())
    np.testing.assert_allclose(c.var(0, ddof=1)[keep], var[keep], rtol=0.2)


@pytest.mark.parametrize("name", ["systematic", "residual"])
def test_low_variance_schemes_keep_at_least_the_integer_part(name):
    c = counts(name)
    floor = np.floor(R * WEIGHTS.numpy())
    assert (c >= floor).all()
    if name == "systematic":
        assert (c <= np.ceil(R * WEIGHTS.numpy())).all()


def test_stratified_has_less_variance_than_multinomial():
    assert counts("stratified").var(0).sum() < counts("multinomial").var(0).sum()


def test_unknown_scheme_names_the_choices():
    with pytest.raises(ValueError, match="multinomial"):
        get_resampler("bootstrap")
