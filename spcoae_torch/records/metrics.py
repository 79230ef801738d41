"""Evaluation metrics of the paper ("Evaluation metrics"): weighted ARI, NMS, LSR.

- ARI of each particle's assignment against the ground truth, weighted by the particle
  weights (``weighted_ari``); a batched ARI over particles, equal to scikit-learn's
  ``adjusted_rand_score`` (tested), keeps it cheap at R = 1000.
- NMS: the first step whose padded ARI is >= 0.6, normalised to [0, 100] by the final step;
  LSR: the percentage of steps whose padded ARI is >= 0.6 (``nms``, ``lsr``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from torch import Tensor

THRESHOLD = 0.6


def batched_ari(truth: Tensor, labels: Tensor) -> Tensor:
    """Adjusted Rand index of every row of ``labels [R, N]`` against ``truth [N]``: ``[R]``.

    The pair-confusion form of scikit-learn (Hubert and Arabie 1985):
    ARI = 2 (tp·tn − fn·fp) / ((tp + fn)(fn + tn) + (tp + fp)(fp + tn)), and 1 when
    fn = fp = 0.
    """
    R, N = labels.shape
    truth = truth.to(labels.device)
    _, truth_ids = torch.unique(truth, return_inverse=True)
    num_true = int(truth_ids.max()) + 1 if N else 0
    num_pred = int(labels.max()) + 1 if N else 0
    cells = truth_ids.unsqueeze(0) * num_pred + labels  # [R, N]
    table = torch.zeros(R, num_true * num_pred, dtype=torch.float64, device=labels.device)
    table.scatter_add_(1, cells, torch.ones_like(cells, dtype=torch.float64))
    table = table.view(R, num_true, num_pred)
    sum_squares = (table * table).sum((1, 2))
    rows = (table.sum(2) ** 2).sum(1)
    cols = (table.sum(1) ** 2).sum(1)
    tp = sum_squares - N
    fp = cols - sum_squares
    fn = rows - sum_squares
    tn = N * N - fp - fn - sum_squares
    denominator = (tp + fn) * (fn + tn) + (tp + fp) * (fp + tn)
    ari = 2.0 * (tp * tn - fn * fp) / torch.where(denominator == 0, 1.0, denominator)
    return torch.where((fn == 0) & (fp == 0), torch.ones_like(ari), ari)


def weighted_ari(truth: Tensor, labels: Tensor, weights: Tensor) -> float:
    """Σ_r w_r ARI(truth, labels_r): ``truth [N]``, ``labels [R, N]``, ``weights [R]``."""
    if labels.shape[1] == 0:
        return float("nan")
    return float((weights.to(torch.float64) * batched_ari(truth, labels)).sum())


def nms(padded_ari: Sequence[float], threshold: float = THRESHOLD) -> float:
    """Normalised minimum step (in [0, 100]) with padded ARI >= threshold; 100 if never."""
    values = np.asarray(padded_ari, dtype=float)
    above = np.flatnonzero(values >= threshold)
    if len(values) == 0 or len(above) == 0:
        return 100.0
    return 100.0 * (above[0] + 1) / len(values)


def lsr(padded_ari: Sequence[float], threshold: float = THRESHOLD) -> float:
    """Learning stability rate: percentage of steps with padded ARI >= threshold."""
    values = np.asarray(padded_ari, dtype=float)
    return 100.0 * float((values >= threshold).mean()) if len(values) else 0.0
