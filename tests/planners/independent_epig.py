"""An independent reference for EPIG (planners/epig.py), in numpy and scipy only.

Written from the definition, sharing no code with the project (nothing here imports
``spcoae_torch``; the prior over (C, i), the Student-t and the word predictives are those of
tests/planners/independent_ig.py, itself written from the paper). For one-word utterances:

    P(s_a, s_t) = Σ_r w_r p_r(s_a | x_a) Σ_{l,k} p_r(l, k | x_a, s_a) p(s_t | x_t, Z'_{r,l,k,s_a}),

where ``Z'`` is particle ``r``'s history with the observation ``(x_a, s_a)`` appended in cell
``(l, k)``, and ``p(s_t | x_t, Z')`` is enumerated afresh from that longer history (all
``(l', k')``, counts and predictives recomputed from scratch: no incremental update). Then

    EPIG(a) = (1/|T|) Σ_t Σ_{s_a, s_t} P log [P(s_a, s_t) / (P(s_a) P(s_t))].

Plain loops over particles, cells and words: slow, and obviously right.
"""

from __future__ import annotations

import numpy as np
from independent_ig import Hyper, counts, log_joint_predictive, log_prior_ci, student_t
from scipy.special import logsumexp

__all__ = ["Hyper", "joint_predictive", "epig", "mutual_information"]


def _posterior_cells(concepts, positions, xs, bags, x, s, h: Hyper) -> np.ndarray:
    """p(C = l, i = k | x, s, Z^r) ``[L, K]`` of one particle: each cell's term
    p(l, k | Z) p(x | k, Z) p(s | l, Z), normalised."""
    t_lk, t_lg = counts(concepts, positions, bags, h)
    G = bags.shape[1]
    prior = log_prior_ci(t_lk, h)
    out = np.empty((h.L, h.K))
    for l in range(h.L):
        for k in range(h.K):
            log_x = student_t(xs[positions == k], h).logpdf(x)
            log_w = np.log((t_lg[l, s] + h.beta) / (t_lg[l].sum() + G * h.beta))
            out[l, k] = prior[l, k] + log_x + log_w
    return np.exp(out - logsumexp(out))


def joint_predictive(weights, concepts, positions, xs, bags, x_a, x_t, h: Hyper) -> np.ndarray:
    """``P(s_a, s_t) [G, G]`` at candidate ``x_a`` and target ``x_t``."""
    w = np.asarray(weights, dtype=float)
    w = w / w.sum()
    G = bags.shape[1]
    P = np.zeros((G, G))
    for r in range(len(w)):
        if w[r] == 0:
            continue
        log_first = log_joint_predictive(concepts[r], positions[r], xs, bags, x_a, h)
        first = np.exp(log_first - logsumexp(log_first))  # p_r(s_a | x_a) [G]
        for s_a in range(G):
            post = _posterior_cells(concepts[r], positions[r], xs, bags, x_a, s_a, h)
            bag = np.zeros(G)
            bag[s_a] = 1
            longer_x, longer_bags = np.vstack([xs, x_a]), np.vstack([bags, bag])
            for l in range(h.L):
                for k in range(h.K):
                    c = np.append(concepts[r], l)
                    i = np.append(positions[r], k)
                    log_second = log_joint_predictive(c, i, longer_x, longer_bags, x_t, h)
                    second = np.exp(log_second - logsumexp(log_second))  # p(s_t | x_t, Z')
                    P[s_a] += w[r] * first[s_a] * post[l, k] * second
    return P


def mutual_information(P: np.ndarray) -> float:
    """``Σ P log [P / (P_a P_t)]`` of a joint ``[G, G]`` (normalised here)."""
    P = P / P.sum()
    pa, pt = P.sum(1), P.sum(0)
    total = 0.0
    for i in range(P.shape[0]):
        for j in range(P.shape[1]):
            if P[i, j] > 0:
                total += P[i, j] * np.log(P[i, j] / (pa[i] * pt[j]))
    return total


def epig(weights, concepts, positions, xs, bags, candidates, targets, h: Hyper) -> np.ndarray:
    """EPIG of each of ``candidates [A, 2]`` against ``targets [T, 2]``: ``[A]``."""
    return np.array(
        [
            np.mean(
                [
                    mutual_information(
                        joint_predictive(weights, concepts, positions, xs, bags, x_a, x_t, h)
                    )
                    for x_t in targets
                ]
            )
            for x_a in candidates
        ]
    )
