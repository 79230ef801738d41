"""``GaussianPosition.log_predictive`` (the Student-t of Eq. x_n with the normaliser and the
Cholesky factor once per slot) against scipy's ``multivariate_t.logpdf`` built from the NIW
posterior written out here in numpy: D = 1, 2 (the closed-form forward substitution), 3 and 5
(one value per element, "shared" and "candidates": the quadratic form expanded, one matrix
product of quadratic features with the slots' coefficients; a value per particle: one LAPACK
solve with the candidates as right-hand sides; a transposed inverse, a wrong linear term, the
off-diagonal terms counted once or a wrong constant fails here), every batch layout the filter,
the planners and the padded ARI use, including stats with their own batch dims (the expand
branch); tolerance 1e-10 absolute on log densities of order 10."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy import stats
from scipy.linalg import solve_triangular

from spcoae_torch.models.gaussian_position import GaussianPosition
from spcoae_torch.models.quadratic_forms import mahalanobis

R, K = 3, 4


def niw_reference(m0, kappa0, V0, nu0, points):
    """scipy's Student-t predictive of one slot from its points ``[n, D]`` (Appendix A.3)."""
    D = len(m0)
    n = len(points)
    kappa, nu = kappa0 + n, nu0 + n
    mean = (points.sum(0) + kappa0 * m0) / kappa
    V = V0 + points.T @ points + kappa0 * np.outer(m0, m0) - kappa * np.outer(mean, mean)
    df = nu - D + 1
    return stats.multivariate_t(loc=mean, shape=V * (kappa + 1) / (kappa * df), df=df)


def learned(D, seed=0):
    """A component and its stats after a few points per slot (some slots empty), and the
    points of every (particle, slot)."""
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(D, D))
    V0 = A @ A.T + D * np.eye(D)
    c = GaussianPosition(m0=rng.normal(size=D), kappa0=0.3, V0=V0, nu0=D + 1.5)
    stats_ = c.init_stats(R, K, device=torch.device("cpu"), dtype=torch.float64)
    points = {(r, k): [] for r in range(R) for k in range(K)}
    for _ in range(12):
        x = rng.normal(size=(R, D)) * 2
        slot = rng.integers(0, K - 1, size=R)  # slot K - 1 stays empty
        stats_ = c.update(stats_, torch.as_tensor(x), torch.as_tensor(slot))
        for r in range(R):
            points[(r, int(slot[r]))].append(x[r])
    return c, stats_, points


def reference(c, points, x):
    """``[*B, R, K]`` log densities of ``x [*B, R|1, D]``."""
    m0, V0 = c.m0.numpy(), c.V0.numpy()
    D = len(m0)
    x = np.broadcast_to(x, (*x.shape[:-2], R, D))
    out = np.empty((*x.shape[:-1], K))
    for r in range(R):
        for k in range(K):
            pts = np.array(points[(r, k)]).reshape(-1, D)
            t = niw_reference(m0, c.kappa0, V0, c.nu0, pts)
            out[..., r, k] = t.logpdf(x[..., r, :].reshape(-1, D)).reshape(x.shape[:-2])
    return out


@pytest.mark.parametrize("D", [1, 2, 3, 5])
@pytest.mark.parametrize("layout", ["particles", "shared", "candidates", "candidates x particles"])
def test_log_predictive_is_scipy_s_student_t(D, layout):
    c, stats_, points = learned(D)
    rng = np.random.default_rng(D)
    shape = {
        "particles": (R, D),  # the filter: one observation per particle row
        "shared": (1, D),  # one observation broadcast over the particles
        "candidates": (6, 1, D),  # the planners and the padded ARI: [A, 1, D]
        "candidates x particles": (6, R, D),
    }[layout]
    x = rng.normal(size=shape) * 3
    got = c.log_predictive(stats_, torch.as_tensor(x)).numpy()
    want = reference(c, points, x)
    assert got.shape == want.shape
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-10)


@pytest.mark.parametrize("D", [3, 8])
def test_far_from_the_origin_the_expanded_form_keeps_its_digits(D):
    """Slots and values 10⁴ from the origin, slot scales about 1: :func:`mahalanobis`'s
    quadratic form expanded about a centre near them equals scipy's triangular solve of ``x −
    μ`` to 1e-9 relative; expanded about the origin it carries about ε ‖L⁻¹ x‖² ≈ 1e-8 absolute
    on distances of about 10 (checked: it then fails here)."""
    rng = np.random.default_rng(D)
    S, B = 5, 7
    A = rng.normal(size=(S, D, D))
    tril = np.linalg.cholesky(A @ A.transpose(0, 2, 1) / D + 0.5 * np.eye(D))
    loc = rng.normal(size=(S, D)) + 1e4
    x = loc[rng.integers(S, size=B)] + rng.normal(size=(B, D))
    want = np.stack(
        [[(solve_triangular(tril[s], x[b] - loc[s], lower=True) ** 2).sum() for s in range(S)]
         for b in range(B)]
    )  # fmt: skip
    tril, loc, x = (torch.as_tensor(a) for a in (tril, loc, x))
    got = mahalanobis(tril, loc, x[:, None], torch.full((D,), 1e4, dtype=torch.float64))
    np.testing.assert_allclose(got.numpy(), want, rtol=1e-9)
    origin = mahalanobis(tril, loc, x[:, None])
    assert np.abs(origin.numpy() - want).max() > 1e-9  # what the centre is for


def test_in_float32_a_narrow_slot_keeps_its_digits():
    """float32 (the default on CUDA), D = 8, slots of variances 1 to 10⁻⁵ in random directions,
    values drawn from them (distances about 8): :func:`mahalanobis` equals the float64
    triangular solve to 1e-4 relative. The expanded quadratic form in float32 carries about
    ε λ_max(Λ) ‖x‖² (checked: it is 2e-2 off here), so float32 takes the transformed values."""
    rng = np.random.default_rng(5)
    D, S, B = 8, 4, 50
    q = np.linalg.qr(rng.normal(size=(S, D, D)))[0]
    variances = np.geomspace(1.0, 1e-5, D)
    tril = np.linalg.cholesky(q * variances @ q.transpose(0, 2, 1))
    loc = rng.normal(size=(S, D))
    slot = rng.integers(S, size=B)
    x = loc[slot] + np.einsum("bij,bj->bi", tril[slot], rng.normal(size=(B, D)))
    want = np.stack(
        [[(solve_triangular(tril[s], x[b] - loc[s], lower=True) ** 2).sum() for s in range(S)]
         for b in range(B)]
    )  # fmt: skip
    tril, loc, x = (torch.as_tensor(a, dtype=torch.float32) for a in (tril, loc, x))
    got = mahalanobis(tril, loc, x[:, None])
    assert got.dtype == torch.float32
    np.testing.assert_allclose(got.double().numpy(), want, rtol=1e-4)


@pytest.mark.parametrize("D", [2, 3])
def test_stats_with_their_own_batch_dims(D):
    """Stats ``[B, R, K, ...]`` (a planner's pseudo-updated statistics) with ``x [B, R, D]``:
    each batch element's densities are those of its own stats, unbatched."""
    c, stats_, _ = learned(D)
    rng = np.random.default_rng(1)
    B = 2
    bump = torch.as_tensor(rng.normal(size=(B, R, D)))
    batched = c.update(stats_, bump, torch.zeros(B, R, dtype=torch.long))  # [B, R, K, ...]
    x = torch.as_tensor(rng.normal(size=(B, R, D)))
    got = c.log_predictive(batched, x)
    for b in range(B):
        one = {key: value[b] for key, value in batched.items()}
        want = c.log_predictive(one, x[b])
        torch.testing.assert_close(got[b], want, rtol=0, atol=1e-12)
    assert got.shape == (B, R, K)  # the unbatched path is scipy's (the test above)
    # stats with a batch dim of 1 broadcast against B observations per particle
    first = {key: value[:1] for key, value in batched.items()}
    spread = c.log_predictive(first, x)
    for b in range(B):
        one = {key: value[0] for key, value in batched.items()}
        torch.testing.assert_close(spread[b], c.log_predictive(one, x[b]), rtol=0, atol=1e-12)


def test_values_of_another_dimension_are_refused():
    c, stats_, _ = learned(2)
    with pytest.raises(ValueError, match="expected values of dimension 2, got shape"):
        c.log_predictive(stats_, torch.zeros(4, 1, 3, dtype=torch.float64))
