"""Place-pair rates against a brute-force loop over pairs of observations."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from spcoae_torch.experiments.methods import Method
from spcoae_torch.experiments.place_pairs import same_label_rates, summary_rows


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


def test_the_summary_averages_each_kind_of_pair():
    def row(a, b, shared, c, i=0.5):
        return {
            "method": "ig",
            "place_a": a,
            "place_b": b,
            "shared_word": shared,
            "same_C_mean": c,
            "same_i_mean": i,
        }

    rows = [
        row("bed_A", "bed_A", True, 0.9),
        row("bed_B", "bed_B", True, 0.7),
        row("bed_A", "bed_B", True, 0.6),
        row("bed_A", "bath", False, 0.1),
        row("bed_B", "bath", False, 0.3),
        row("bath", "bath", True, float("nan")),  # one observation only
        {**row("x", "y", False, 1.0), "method": "random"},
    ]
    (summary,) = summary_rows(rows, [Method("ig")])
    assert summary["pairs_shared_word"] == 1 and summary["pairs_other_words"] == 2
    assert summary["merged_shared_word_C"] == 0.6
    assert summary["merged_other_words_C"] == pytest.approx(0.2)
    assert summary["kept_together_C"] == pytest.approx(0.8)  # the NaN left out
    assert summary["kept_together_i"] == 0.5
