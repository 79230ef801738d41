"""Place-pair rates against a brute-force loop over pairs of observations."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from experiments.place_pairs import same_label_rates


def brute_force(truth, labels, weights, P):
    w = np.asarray(weights, float) / np.sum(weights)
    rates = np.full((P, P), np.nan)
    for p, q in itertools.product(range(P), repeat=2):
        pairs = [
            (m, n)
            for m, n in itertools.product(range(len(truth)), repeat=2)
            if truth[m] == p and truth[n] == q and m != n
        ]
        if pairs:
            rates[p, q] = sum(
                w[r] * np.mean([labels[r][m] == labels[r][n] for m, n in pairs])
                for r in range(len(w))
            )
    return rates


@pytest.mark.parametrize("seed", range(3))
def test_rates_are_the_weighted_fraction_of_pairs(seed):
    rng = np.random.default_rng(seed)
    P, N, R = 4, 13, 5
    truth = rng.integers(0, P - 1, N)  # place P - 1 is never observed: NaN
    truth[0] = 0
    labels = rng.integers(0, 3, (R, N))
    weights = rng.random(R)
    got = same_label_rates(truth, labels, weights, P)
    np.testing.assert_allclose(got, brute_force(truth, labels, weights, P), rtol=1e-12)
    assert np.isnan(got[P - 1]).all() and np.allclose(got, got.T, equal_nan=True)


def test_ideal_and_merged_partitions():
    truth = np.array([0, 0, 1, 1, 2, 2])
    ideal = same_label_rates(truth, truth[None], [1.0], 3)
    np.testing.assert_array_equal(ideal, np.eye(3))
    merged = same_label_rates(truth, np.array([[5, 5, 5, 5, 1, 1]]), [1.0], 3)
    assert merged[0, 1] == 1 and merged[0, 2] == 0 and merged[2, 2] == 1
    single = same_label_rates(np.array([0, 1, 1]), np.array([[0, 0, 1]]), [1.0], 2)
    assert np.isnan(single[0, 0]) and single[1, 1] == 0 and single[0, 1] == 0.5
