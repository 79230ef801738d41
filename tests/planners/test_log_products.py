"""The shifted log-space matrix products against ``torch.logsumexp``, also where exp underflows."""

from __future__ import annotations

import torch

from spcoae_torch.planners.tables import log_matmat, log_matvec


def test_log_matmat_is_logsumexp_of_the_sums():
    g = torch.Generator().manual_seed(0)
    log_a = torch.randn(7, 5, generator=g, dtype=torch.float64) * 20
    log_c = torch.randn(3, 5, generator=g, dtype=torch.float64) * 20
    log_a[2, :] = -torch.inf  # an impossible row stays -inf
    log_a[4] = torch.tensor([-2000.0, -1000.0, -3000.0, -1500.0, -2500.0], dtype=torch.float64)
    log_c[1] = torch.tensor([-900.0, 0.0, -800.0, -700.0, -1000.0], dtype=torch.float64)
    expected = torch.logsumexp(log_a[None] + log_c[:, None], -1)
    got = log_matmat(log_a, log_c)
    torch.testing.assert_close(got, expected, rtol=1e-12, atol=1e-12)
    torch.testing.assert_close(
        log_matvec(log_a.expand(3, -1, -1), log_c), expected, rtol=1e-12, atol=1e-12
    )
