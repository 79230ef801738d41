"""An independent reference for the information gain of Algorithm 2, in numpy and scipy only.

Written from the paper's equations, sharing no code with the project (nothing here imports
``spcoae_torch``): it takes plain arrays (each particle's assignment history, the observed
positions and bags of words, the particle weights, the hyperparameters) and computes

- the counts t_lk, t_l, t and t_lg of each particle from its history;
- the prior over (C_a, i_a): (t_lk + γ/K) / (t_l + γ) · (t_l + α/L) / (t + α) (Appendix A.3);
- the Student-t predictive of x_a under position distribution k (Eq. x_n), from the NIW
  posterior in its scatter form (Murphy 2012, Eq. 4.214), evaluated by
  ``scipy.stats.multivariate_t``;
- the word predictive of a one-word utterance s under concept l: (t_ls + β) / (t_l + G β);
- p(x_a, S_a = s | Z^r) = Σ_{l, k} p(C_a = l, i_a = k | Z^r) p(x_a | k, Z^r) p(s | l, Z^r)
  (Eq. p_Xa and the line after it, the same sum as Eq. weight_sum_ci);
- the IG of Eq. draw_Z_X_a, with the expectation over the pseudo-observation
  S ~ p(S | x_a, Z^r) taken exactly by enumerating the vocabulary (what the project's
  ``mode="exact"`` computes, per pseudo-observation):

      IG_a = Σ_r v_r Σ_s p(s | x_a, Z^r) log [ f_r(s) / Σ_r' ω_r' f_r'(s) ]

  in the three readings documented in planners/information_gain.py: ``paper`` (v = ω,
  f = p(x_a, s | Z^r), Eq. draw_Z_X_a literally), ``conditional`` (v = ω,
  f = p(s | x_a, Z^r)) and ``bayes`` (v_r ∝ ω_r p(x_a | Z^r), f = p(x_a, s | Z^r)).

Loops over particles, concepts and positions are plain Python: slow, and obviously right.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.special import logsumexp
from scipy.stats import multivariate_t


@dataclass(frozen=True)
class Hyper:
    alpha: float
    gamma: float
    beta: float
    m0: np.ndarray
    kappa0: float
    V0: np.ndarray
    nu0: float
    L: int
    K: int


def counts(concepts: np.ndarray, positions: np.ndarray, bags: np.ndarray, h: Hyper):
    """``t_lk [L, K]`` and ``t_lg [L, G]`` of one particle's history ``concepts/positions [N]``."""
    t_lk = np.zeros((h.L, h.K))
    t_lg = np.zeros((h.L, bags.shape[1]))
    for c, i, bag in zip(concepts, positions, bags, strict=True):
        t_lk[c, i] += 1
        t_lg[c] += bag
    return t_lk, t_lg


def log_prior_ci(t_lk: np.ndarray, h: Hyper) -> np.ndarray:
    """log p(C_a = l, i_a = k | counts): ``[L, K]``."""
    t_l = t_lk.sum(1)
    t = t_l.sum()
    out = np.empty((h.L, h.K))
    for l in range(h.L):
        for k in range(h.K):
            out[l, k] = np.log((t_lk[l, k] + h.gamma / h.K) / (t_l[l] + h.gamma)) + np.log(
                (t_l[l] + h.alpha / h.L) / (t + h.alpha)
            )
    return out


def student_t(points: np.ndarray, h: Hyper) -> multivariate_t:
    """The predictive of a new position given ``points [t, D]`` of one position distribution."""
    points = np.asarray(points, dtype=float).reshape(-1, len(h.m0))
    t, D = points.shape
    kappa, nu = h.kappa0 + t, h.nu0 + t
    if t:
        xbar = points.mean(0)
        scatter = (points - xbar).T @ (points - xbar)
        V = h.V0 + scatter + h.kappa0 * t / kappa * np.outer(xbar - h.m0, xbar - h.m0)
        m = (h.kappa0 * h.m0 + points.sum(0)) / kappa
    else:
        V, m = np.array(h.V0, dtype=float), np.array(h.m0, dtype=float)
    df = nu - D + 1
    return multivariate_t(loc=m, shape=V * (kappa + 1) / (kappa * df), df=df)


def log_joint_predictive(
    concepts: np.ndarray,
    positions: np.ndarray,
    xs: np.ndarray,
    bags: np.ndarray,
    candidate: np.ndarray,
    h: Hyper,
) -> np.ndarray:
    """log p(x_a, S_a = s | Z^r) for every one-word utterance s: ``[G]`` (one particle)."""
    t_lk, t_lg = counts(concepts, positions, bags, h)
    G = bags.shape[1]
    prior = log_prior_ci(t_lk, h)
    log_x = np.array([student_t(xs[positions == k], h).logpdf(candidate) for k in range(h.K)])
    log_w = np.log((t_lg + h.beta) / (t_lg.sum(1, keepdims=True) + G * h.beta))  # [L, G]
    out = np.empty(G)
    for s in range(G):
        terms = [prior[l, k] + log_x[k] + log_w[l, s] for l in range(h.L) for k in range(h.K)]
        out[s] = logsumexp(terms)
    return out


def information_gain(
    weights: np.ndarray,
    concepts: np.ndarray,
    positions: np.ndarray,
    xs: np.ndarray,
    bags: np.ndarray,
    candidates: np.ndarray,
    h: Hyper,
    form: str,
) -> np.ndarray:
    """The exact IG per pseudo-observation of each of ``candidates [A, D]``: ``[A]``.

    ``weights [R]`` (normalised here), ``concepts/positions [R, N]`` the particles' histories,
    ``xs [N, D]`` and ``bags [N, G]`` the observations.
    """
    w = np.asarray(weights, dtype=float)
    w = w / w.sum()
    R = len(w)
    out = np.empty(len(candidates))
    for a, candidate in enumerate(candidates):
        log_joint = np.array(
            [
                log_joint_predictive(concepts[r], positions[r], xs, bags, candidate, h)
                for r in range(R)
            ]
        )  # log p(x_a, s | Z^r) [R, G]
        log_px = logsumexp(log_joint, axis=1)  # log p(x_a | Z^r) [R]
        log_cond = log_joint - log_px[:, None]  # log p(s | x_a, Z^r)
        if form == "paper":
            v, log_f = w, log_joint
        elif form == "conditional":
            v, log_f = w, log_cond
        elif form == "bayes":
            v, log_f = np.exp(np.log(w) + log_px - logsumexp(np.log(w) + log_px)), log_joint
        else:
            raise ValueError(form)
        log_den = logsumexp(np.log(w)[:, None] + log_f, axis=0)  # log Σ_r' ω_r' f_r'(s) [G]
        total = 0.0
        for r in range(R):
            for s in range(log_f.shape[1]):
                total += v[r] * np.exp(log_cond[r, s]) * (log_f[r, s] - log_den[s])
        out[a] = total
    return out
