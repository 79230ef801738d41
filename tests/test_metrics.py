"""Metrics: the batched ARI equals scikit-learn's; NMS and LSR by hand."""

import numpy as np
import pytest
import torch
from sklearn.metrics import adjusted_rand_score

from spcoae_torch.records.metrics import batched_ari, lsr, nms, weighted_ari


@pytest.mark.parametrize("N", [1, 2, 5, 30, 100])
def test_batched_ari_equals_scikit_learn(N):
    rng = np.random.default_rng(N)
    truth = rng.integers(0, 4, N)
    labels = rng.integers(0, 6, (50, N))
    labels[0] = truth  # identical
    labels[1] = (truth + 1) % 4  # a relabelling
    labels[2] = 0  # one cluster
    got = batched_ari(torch.tensor(truth), torch.tensor(labels)).numpy()
    expected = [adjusted_rand_score(truth, row) for row in labels]
    np.testing.assert_allclose(got, expected, atol=1e-12)


def test_weighted_ari_uses_weights():
    truth = torch.tensor([0, 0, 1, 1])
    labels = torch.tensor([[0, 0, 1, 1], [0, 1, 0, 1]])
    expected = 0.25 * 1.0 + 0.75 * adjusted_rand_score([0, 0, 1, 1], [0, 1, 0, 1])
    got = weighted_ari(truth, labels, torch.tensor([0.25, 0.75]))
    assert got == pytest.approx(expected)


def test_nms_and_lsr():
    values = [0.1, 0.5, 0.7, 0.4, 0.8, 0.9, 0.95, 0.99, 0.6, 0.61]
    assert nms(values) == pytest.approx(30.0)  # step 3 of 10
    assert lsr(values) == pytest.approx(70.0)
    assert nms([0.1, 0.2]) == 100.0 and lsr([0.1, 0.2]) == 0.0
