"""The metrics at their edges (found by mutation testing, docs/testing.md): no observation yet,
one observation, a padded ARI exactly at the 0.6 threshold, particles on a GPU."""

import math

import pytest
import torch
from sklearn.metrics import adjusted_rand_score

from spcoae_torch.records.metrics import THRESHOLD, batched_ari, lsr, nms, weighted_ari


def test_no_observation_yet():
    """N = 0: the batched ARI is 1 for every particle (nothing to disagree on) without
    raising, the weighted ARI is NaN (undefined: summary.json shows none), LSR 0, NMS 100."""
    truth = torch.zeros(0, dtype=torch.long)
    labels = torch.zeros(3, 0, dtype=torch.long)
    assert batched_ari(truth, labels).tolist() == [1.0, 1.0, 1.0]
    assert math.isnan(weighted_ari(truth, labels, torch.full((3,), 1 / 3)))
    assert lsr([]) == 0.0
    assert nms([]) == 100.0


def test_one_observation_is_perfectly_clustered():
    truth = torch.tensor([2])
    labels = torch.tensor([[0], [5]])
    assert adjusted_rand_score([2], [0]) == 1.0
    assert weighted_ari(truth, labels, torch.tensor([0.5, 0.5])) == pytest.approx(1.0)


def test_the_threshold_itself_counts_as_reached():
    """NMS and LSR count a padded ARI >= 0.6 (the paper's "0.6 or more")."""
    assert THRESHOLD == 0.6
    values = [0.1, 0.6, 0.2, 0.9]
    assert nms(values) == pytest.approx(50.0)  # step 2 of 4
    assert lsr(values) == pytest.approx(50.0)
    assert nms([0.6]) == 100.0 and lsr([0.6]) == 100.0


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_batched_ari_with_the_labels_on_the_gpu_and_the_truth_on_the_cpu():
    truth = torch.tensor([0, 0, 1, 1, 2])
    labels = torch.tensor([[0, 0, 1, 1, 2], [1, 0, 1, 0, 0]], device="cuda")
    got = batched_ari(truth, labels)
    assert got.device.type == "cuda"
    expected = [1.0, adjusted_rand_score([0, 0, 1, 1, 2], [1, 0, 1, 0, 0])]
    assert got.cpu().tolist() == pytest.approx(expected)
    weights = torch.tensor([0.5, 0.5], device="cuda")
    assert weighted_ari(truth, labels, weights) == pytest.approx(sum(expected) / 2)
