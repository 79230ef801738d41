"""Words that name a position distribution, by pointwise mutual information.

PMI(S = s; i = k) = log p(s | i = k, Θ) − log p(s | Θ), with (Θ = one particle's posterior
means) p(s | i = k) = Σ_l p(C = l | i = k) W_ls, p(C = l | i = k) ∝ π_l φ_lk and
p(s) = Σ_l π_l W_ls.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor


def pmi_table(pi: Tensor, phi: Tensor, W: Tensor) -> Tensor:
    """``pi [L]``, ``phi [L, K]``, ``W [L, G]`` -> PMI ``[K, G]`` (nats)."""
    joint = pi[:, None] * phi  # p(C = l, i = k)  [L, K]
    c_given_i = joint / joint.sum(0)  # p(C = l | i = k): each column over its total  [L, K]
    s_given_i = c_given_i.T @ W  # [K, G]
    s = pi @ W  # [G]
    return torch.log(s_given_i) - torch.log(s)


def top_words(
    pi: Tensor, phi: Tensor, W: Tensor, words: Sequence[str], slots: Sequence[int], top: int = 5
) -> dict[int, list[tuple[str, float]]]:
    """The ``top`` words by PMI of each position distribution in ``slots``."""
    table = pmi_table(pi, phi, W)
    result = {}
    for k in slots:
        row = table[k]  # [G]
        order = torch.argsort(row, descending=True)[:top]
        result[int(k)] = [(words[g], float(row[g])) for g in order]
    return result
