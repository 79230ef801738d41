"""GaussianPosition at its edges (found by mutation testing, docs/testing.md): its defaults and
refusals, float32, batch dims in front of the particles, the inverse-Wishart mode where the
mean does not exist, the planar Cholesky."""

from __future__ import annotations

import numpy as np
import pyro.distributions as dist
import pytest
import torch

from spcoae_torch.models.gaussian_position import GaussianPosition
from spcoae_torch.models.quadratic_forms import cholesky
from spcoae_torch.rng import seeded_from

CPU = torch.device("cpu")


def test_the_paper_s_hyperparameters_are_the_defaults():
    c = GaussianPosition()
    assert c.kappa0 == 0.001 and c.nu0 == 4.0 and c.dim == 2
    assert c.m0.tolist() == [0.0, 0.0] and c.V0.tolist() == [[1.5, 0.0], [0.0, 1.5]]


@pytest.mark.parametrize(
    ("kw", "message"),
    [
        ({"m0": [[0.0, 0.0]]}, r"m0 must be \[D\] and V0 \[D, D\], got \(1, 2\) and \(2, 2\)"),
        ({"V0": [[1.0, 0.0, 0.0]] * 3}, r"got \(2,\) and \(3, 3\)"),
        ({"kappa0": 0.0}, "kappa0 must be > 0, got 0.0"),
        ({"nu0": 1.0}, r"nu0 must be > D - 1 = 1, got 1.0"),
        ({"nu0": 0.5}, r"nu0 must be > D - 1 = 1"),
        ({"V0": [[1.0, 0.5], [0.0, 1.0]]}, "V0 must be symmetric positive definite"),
        ({"V0": [[1.0, 1.0], [1.0, 1.0]]}, "V0 must be symmetric positive definite"),
        ({"V0": [[-1.0, 0.0], [0.0, 1.0]]}, "V0 must be symmetric positive definite"),
    ],
)
def test_bad_hyperparameters_are_refused_by_name(kw, message):
    with pytest.raises(ValueError, match=message):
        GaussianPosition(**kw)


def test_nu0_just_above_d_minus_1_is_accepted():
    GaussianPosition(nu0=1.5)  # D = 2: any nu0 > 1 (the Student-t df nu - D + 1 > 0)


def test_float32_everywhere():
    c = GaussianPosition(m0=(0.7, -0.4))
    f32 = torch.float32
    x = c.encode([1, 2], device=CPU, dtype=f32)
    assert x.dtype == f32 and x.tolist() == [1.0, 2.0]
    stats = c.init_stats(3, 2, device=CPU, dtype=torch.float64)
    assert all(t.dtype == torch.float64 for t in stats.values())
    stats = c.init_stats(3, 2, device=CPU, dtype=f32)
    assert all(t.dtype == f32 for t in stats.values())
    stats = c.update(stats, x.unsqueeze(0), torch.tensor([0, 1, 0]))
    # float64 first, then float32: the prior terms are cached per dtype
    c.log_predictive(c.init_stats(1, 1, device=CPU, dtype=torch.float64), x.double()[None])
    lp = c.log_predictive(stats, x.unsqueeze(0))
    assert lp.dtype == f32
    expected = c.log_predictive({k: v.double() for k, v in stats.items()}, x.double()[None])
    torch.testing.assert_close(lp.double(), expected, rtol=1e-5, atol=1e-5)


def test_batch_dims_in_front_of_the_particles():
    """``update`` with ``x [B, R, D]`` and ``slot [B, R]`` gives stats ``[B, R, K, ...]``, and
    each batch entry equals its own update; predictive, means and entropy follow."""
    c = GaussianPosition(m0=(0.7, -0.4), kappa0=0.3, V0=((1.0, 0.3), (0.3, 0.7)), nu0=4.5)
    R, K, B = 2, 3, 4
    g = torch.Generator().manual_seed(0)
    stats = c.init_stats(R, K, device=CPU, dtype=torch.float64)
    for _ in range(3):
        x = torch.randn(R, 2, generator=g, dtype=torch.float64)
        stats = c.update(stats, x, torch.randint(K, (R,), generator=g))
    xb = torch.randn(B, R, 2, generator=g, dtype=torch.float64)
    slot = torch.randint(K, (B, R), generator=g)
    batched = c.update(stats, xb, slot)
    assert batched["sum_xx"].shape == (B, R, K, 2, 2)
    probe = torch.tensor([[0.2, -0.1]], dtype=torch.float64)
    lp = c.log_predictive(batched, probe.unsqueeze(0))
    means = c.posterior_mean(batched)
    entropy = c.entropy(batched)
    for b in range(B):
        one = c.update(stats, xb[b], slot[b])
        for key in one:
            torch.testing.assert_close(batched[key][b], one[key])
        torch.testing.assert_close(lp[b], c.log_predictive(one, probe))
        torch.testing.assert_close(means["Sigma"][b], c.posterior_mean(one)["Sigma"])
        torch.testing.assert_close(entropy[b], c.entropy(one))
    for k in range(K):  # the entropy of each slot is that slot's alone
        alone = {key: v[:, k : k + 1] for key, v in stats.items()}
        torch.testing.assert_close(c.entropy(stats)[:, k], c.entropy(alone)[:, 0])


@pytest.mark.parametrize(("nu0", "t", "denominator"), [(3.0, 0, 6.0), (2.5, 1, 0.5), (2.5, 0, 5.5)])
def test_sigma_is_the_iw_mean_where_it_exists_else_the_mode(nu0, t, denominator):
    """IW(V, ν) in D = 2 has the mean V / (ν − 3) for ν > 3, else the mode V / (ν + 3)."""
    c = GaussianPosition(kappa0=0.5, V0=((1.0, 0.2), (0.2, 0.8)), nu0=nu0)
    stats = c.init_stats(1, 1, device=CPU, dtype=torch.float64)
    if t:
        stats = c.update(stats, torch.tensor([[0.4, -0.2]], dtype=torch.float64), torch.tensor([0]))
    _, _, V, nu = c.niw_posterior(stats)
    assert float(nu) == nu0 + t
    torch.testing.assert_close(c.posterior_mean(stats)["Sigma"], V / denominator)


@pytest.mark.parametrize("shape", [(), (3,), (2, 3)])
def test_planar_cholesky_is_lapack_s(shape):
    g = torch.Generator().manual_seed(1)
    a = torch.randn(*shape, 2, 2, generator=g, dtype=torch.float64)
    spd = a @ a.transpose(-1, -2) + 0.1 * torch.eye(2, dtype=torch.float64)
    torch.testing.assert_close(cholesky(spd), torch.linalg.cholesky(spd))
    three = torch.eye(3, dtype=torch.float64).expand(*shape, 3, 3) * 2.0
    torch.testing.assert_close(cholesky(three), torch.linalg.cholesky(three))
    np.testing.assert_allclose(cholesky(spd).triu(1).numpy(), 0.0)


@pytest.mark.parametrize("dim", [2, 3])
def test_a_sample_is_pyro_s_student_t_of_each_element_s_slot(dim):
    """``sample`` gathers the Student-t of slot ``slot[b, r]`` of particle ``r`` for every
    element and draws them as one Pyro ``MultivariateStudentT`` under ``seeded_from``: the
    same draws as that distribution built from each element's own slot parameters."""
    c = GaussianPosition(m0=[0.0] * dim, V0=np.eye(dim).tolist(), kappa0=0.5, nu0=dim + 2.0)
    g = torch.Generator().manual_seed(0)
    R, K = 3, 4
    stats = c.init_stats(R, K, device=CPU, dtype=torch.float64)
    for _ in range(12):
        x = torch.randn(1, dim, generator=g, dtype=torch.float64) * 3
        stats = c.update(stats, x, torch.randint(K, (R,), generator=g))
    slot = torch.randint(K, (5, R), generator=g)
    got = c.sample(stats, slot, torch.Generator().manual_seed(1))
    df, loc, tril = c.student_t(stats)
    r = torch.arange(R).expand(5, R)
    expected_draws = dist.MultivariateStudentT(df[r, slot], loc[r, slot], tril[r, slot])
    with seeded_from(torch.Generator().manual_seed(1)):
        expected = expected_draws.sample()
    assert got.shape == (5, R, dim)
    assert torch.equal(got, expected)
