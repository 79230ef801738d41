"""The shifted log-space products against ``torch.logsumexp``, also where exp underflows."""

from __future__ import annotations

import torch

from spcoae_torch.planners.tables import log_einsum


def underflowing_factors():
    g = torch.Generator().manual_seed(0)
    log_a = torch.randn(7, 5, generator=g, dtype=torch.float64) * 20
    log_c = torch.randn(3, 5, generator=g, dtype=torch.float64) * 20
    log_a[2, :] = -torch.inf  # an impossible row stays -inf
    log_a[4] = torch.tensor([-2000.0, -1000.0, -3000.0, -1500.0, -2500.0], dtype=torch.float64)
    log_c[1] = torch.tensor([-900.0, 0.0, -800.0, -700.0, -1000.0], dtype=torch.float64)
    return log_a, log_c, torch.logsumexp(log_a[None] + log_c[:, None], -1)  # [3, 7]


def test_matrix_products_are_logsumexp_of_the_sums():
    log_a, log_c, expected = underflowing_factors()
    for shift_b_first in (False, True):
        got = log_einsum("bu,un->bn", log_c, log_a.T, shift_b_first=shift_b_first)  # matmul
        torch.testing.assert_close(got, expected, rtol=1e-12, atol=1e-12)
    batched = log_einsum("bnu,bux->bnx", log_a.expand(3, -1, -1), log_c.unsqueeze(-1))
    torch.testing.assert_close(batched.squeeze(-1), expected, rtol=1e-12, atol=1e-12)


def test_other_contractions_are_logsumexp_of_the_sums():
    """Through ``torch.einsum``: the contracted index anywhere, batch dims on either side."""
    log_a, log_c, expected = underflowing_factors()
    torch.testing.assert_close(
        log_einsum("bu,nu->bn", log_c, log_a), expected, rtol=1e-12, atol=1e-12
    )
    g = torch.Generator().manual_seed(1)
    x = torch.randn(4, 6, 5, generator=g, dtype=torch.float64) * 30  # [a, r, m]
    y = torch.randn(3, 6, 5, generator=g, dtype=torch.float64) * 30  # [v, r, m]
    y[1, 2] = torch.tensor([-3000.0, -800.0, -2000.0, -900.0, -1500.0], dtype=torch.float64)
    reference = torch.logsumexp(x[:, :, None] + y.permute(1, 0, 2)[None], -1)  # [a, r, v]
    torch.testing.assert_close(log_einsum("arm,vrm->arv", x, y), reference, rtol=1e-12, atol=1e-12)
    four = torch.randn(6, 2, 3, 5, generator=g, dtype=torch.float64) * 30  # [r, m, j, n]
    reference = torch.logsumexp(x[:, :, None, None, :] + four[None], -1)  # [a, r, m, j]
    torch.testing.assert_close(
        log_einsum("arn,rmjn->armj", x, four), reference, rtol=1e-12, atol=1e-12
    )
