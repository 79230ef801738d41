"""Independent closed forms and exact enumeration for the tests (numpy/scipy, no torch maths).

Everything here is written from the textbook formulas (Murphy 2012, ch. 4-5; Minka 2000 for the
Dirichlet-multinomial), not from the package's code, so a test comparing the two can fail.
"""

from __future__ import annotations

import itertools

import numpy as np
from scipy.special import gammaln, logsumexp, multigammaln


def niw_log_marginal(x: np.ndarray, m0, kappa0, V0, nu0) -> float:
    """log p(x_1..x_n) under x ~ N(μ, Σ), (μ, Σ) ~ NIW(m0, κ0, V0, ν0); ``x [n, D]``."""
    x = np.atleast_2d(np.asarray(x, dtype=float))
    n, D = x.shape
    m0, V0 = np.asarray(m0, float), np.asarray(V0, float)
    if n == 0:
        return 0.0
    xbar = x.mean(0)
    scatter = (x - xbar).T @ (x - xbar)
    kappa_n, nu_n = kappa0 + n, nu0 + n
    diff = (xbar - m0)[:, None]
    V_n = V0 + scatter + (kappa0 * n / kappa_n) * (diff @ diff.T)
    return float(
        -0.5 * n * D * np.log(np.pi)
        + multigammaln(nu_n / 2, D)
        - multigammaln(nu0 / 2, D)
        + 0.5 * nu0 * np.linalg.slogdet(V0)[1]
        - 0.5 * nu_n * np.linalg.slogdet(V_n)[1]
        + 0.5 * D * (np.log(kappa0) - np.log(kappa_n))
    )


def polya_log_evidence(counts: np.ndarray, beta: float) -> float:
    """log p(word sequence) with word probabilities ~ Dir(β, ..., β); ``counts [G]`` totals."""
    counts = np.asarray(counts, float)
    G = counts.shape[-1]
    return float(
        gammaln(G * beta)
        - gammaln(G * beta + counts.sum())
        + (gammaln(beta + counts) - gammaln(beta)).sum()
    )


def dirichlet_sequence_log_prob(labels: np.ndarray, size: int, concentration: float) -> float:
    """log p(label sequence) with label probabilities ~ Dir(concentration / size each)."""
    counts = np.bincount(np.asarray(labels, int), minlength=size).astype(float)
    a = concentration / size
    return float(
        gammaln(concentration)
        - gammaln(concentration + counts.sum())
        + (gammaln(a + counts) - gammaln(a)).sum()
    )


def enumerate_posterior(xs, bags, *, L, K, alpha, gamma, beta, m0, kappa0, V0, nu0):
    """Every (C_1:N, i_1:N) with its exact log joint p(C, i, x, S).

    ``xs [N, D]`` positions, ``bags [N, G]`` word counts (a row may be all zero). Returns the
    list of (C tuple, i tuple) and the array of log joints.
    """
    xs, bags = np.asarray(xs, float), np.asarray(bags, float)
    N = len(xs)
    assignments, log_joints = [], []
    for c in itertools.product(range(L), repeat=N):
        c_arr = np.array(c)
        log_c = dirichlet_sequence_log_prob(c_arr, L, alpha)
        log_words = sum(polya_log_evidence(bags[c_arr == l].sum(0), beta) for l in set(c))
        for i in itertools.product(range(K), repeat=N):
            i_arr = np.array(i)
            log_i = sum(dirichlet_sequence_log_prob(i_arr[c_arr == l], K, gamma) for l in set(c))
            log_x = sum(niw_log_marginal(xs[i_arr == k], m0, kappa0, V0, nu0) for k in set(i))
            assignments.append((c, i))
            log_joints.append(log_c + log_i + log_words + log_x)
    return assignments, np.array(log_joints)


def log_evidence(log_joints: np.ndarray) -> float:
    return float(logsumexp(log_joints))


def dirichlet_multinomial_log_evidence(counts: np.ndarray, alpha) -> float:
    """log p(a class sequence with totals ``counts [E]``) with class probabilities ~ Dir(α).

    ``alpha`` is a float (symmetric) or ``[E]``; ``counts`` may be non-integer (the likelihood
    Π θ_e^(c_e) stays conjugate): log Γ(Σα) − log Γ(Σα + Σc) + Σ_e [log Γ(α_e + c_e) − log Γ(α_e)].
    """
    counts = np.asarray(counts, float)
    alpha = np.broadcast_to(np.asarray(alpha, float), counts.shape)
    return float(
        gammaln(alpha.sum())
        - gammaln(alpha.sum() + counts.sum())
        + (gammaln(alpha + counts) - gammaln(alpha)).sum()
    )


def restricted_growth_strings(n: int):
    """Every partition of ``n`` items as its canonical label sequence (first use order)."""
    if n == 0:
        yield ()
        return
    for head in restricted_growth_strings(n - 1):
        for label in range((max(head) + 2) if head else 1):
            yield (*head, label)


def _falling(n: int, k: int) -> float:
    """log n! / (n - k)!: the labellings of ``k`` blocks with ``n`` labels."""
    return float(gammaln(n + 1) - gammaln(n - k + 1)) if k <= n else -np.inf


def partition_log_evidence(
    xs, words, *, L, K, alpha, gamma, beta, m0, kappa0, V0, nu0, vocabulary_growing=True
) -> float:
    """Exact log p(X) of one-word observations by enumerating partitions, not labels.

    The joint of a labelled assignment (C_1:N, i_1:N) depends only on the partition of the
    observations by C and the one by i (the priors are symmetric), so log p(X) is the
    logsumexp over pairs of partitions of the representative's log joint plus the log number
    of its labellings, L!/(L - |C|)! K!/(K - |i|)!: Bell(N)² terms instead of (L K)^N, so the
    README's example (N = 6, L = K = 10) is exact. ``words [N]`` are word ids; with
    ``vocabulary_growing`` the word predictive of observation n is (t_lg + β)/(t_l + G_n β)
    with G_n the number of word types heard up to and including n (the package's online
    vocabulary), else G is the number of word types overall.
    """
    xs = np.asarray(xs, float)
    words = list(words)
    N = len(xs)
    G_final = len(set(words))
    sizes = [len(set(words[: n + 1])) if vocabulary_growing else G_final for n in range(N)]
    niw = {}
    terms = []
    for c in restricted_growth_strings(N):
        c_arr = np.array(c)
        n_c = max(c) + 1
        log_c = dirichlet_sequence_log_prob(c_arr, L, alpha)
        log_w, t_lg, t_l = 0.0, {}, {}
        for n in range(N):
            l, g = c[n], words[n]
            log_w += np.log((t_lg.get((l, g), 0) + beta) / (t_l.get(l, 0) + sizes[n] * beta))
            t_lg[(l, g)] = t_lg.get((l, g), 0) + 1
            t_l[l] = t_l.get(l, 0) + 1
        for i in restricted_growth_strings(N):
            i_arr = np.array(i)
            n_i = max(i) + 1
            log_i = sum(dirichlet_sequence_log_prob(i_arr[c_arr == l], K, gamma) for l in set(c))
            log_x = 0.0
            for k in range(n_i):
                members = tuple(np.flatnonzero(i_arr == k))
                if members not in niw:
                    niw[members] = niw_log_marginal(xs[list(members)], m0, kappa0, V0, nu0)
                log_x += niw[members]
            count = _falling(L, n_c) + _falling(K, n_i)
            terms.append(log_c + log_i + log_w + log_x + count)
    return float(logsumexp(terms))
