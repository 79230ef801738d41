"""Resampling schemes, chosen by name (a small registry, as in N. Chopin's ``particles``).

Each takes normalised weights ``w [R]`` and a generator and returns ancestor indices ``[M]``
(``M = R`` unless given) whose expected counts are ``M · w`` (Douc, Cappé and Moulines 2005).
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import Tensor

from spcoae_torch.rng import inverse_cdf

Resampler = Callable[[Tensor, torch.Generator, int], Tensor]


def _ancestors(weights: Tensor, uniforms: Tensor) -> Tensor:
    """The particle of each of ``uniforms [M]`` in [0, 1) under the CDF of ``weights [R]``
    (the package's one inverse CDF, :func:`spcoae_torch.rng.inverse_cdf`): ``[M]``."""
    return inverse_cdf(weights.cumsum(0), uniforms)


def multinomial(weights: Tensor, generator: torch.Generator, num: int) -> Tensor:
    """Independent draws from Cat(w): the scheme of the paper (Algorithm 1, lines 10-13)."""
    u = torch.rand(num, generator=generator, device=weights.device, dtype=weights.dtype)
    return _ancestors(weights, u.sort().values)


def stratified(weights: Tensor, generator: torch.Generator, num: int) -> Tensor:
    """One uniform in each stratum [m/M, (m+1)/M)."""
    u = torch.rand(num, generator=generator, device=weights.device, dtype=weights.dtype)
    return _ancestors(weights, (torch.arange(num, device=weights.device) + u) / num)


def systematic(weights: Tensor, generator: torch.Generator, num: int) -> Tensor:
    """One uniform shared by all strata: counts are ⌊M w⌋ or ⌈M w⌉."""
    u = torch.rand((), generator=generator, device=weights.device, dtype=weights.dtype)
    return _ancestors(weights, (torch.arange(num, device=weights.device) + u) / num)


def residual(weights: Tensor, generator: torch.Generator, num: int) -> Tensor:
    """⌊M w⌋ copies of each particle, the rest drawn multinomially from the residuals."""
    scaled = num * weights
    copies = torch.floor(scaled).long()
    deterministic = torch.repeat_interleave(copies)  # index r repeated copies[r] times
    rest = num - int(copies.sum())
    if rest == 0:
        return deterministic
    drawn = multinomial(scaled - copies, generator, rest)
    return torch.cat([deterministic, drawn]).sort().values


RESAMPLERS: dict[str, Resampler] = {
    "multinomial": multinomial,
    "stratified": stratified,
    "systematic": systematic,
    "residual": residual,
}


def get_resampler(name: str) -> Resampler:
    """The resampler called ``name`` (one of :data:`RESAMPLERS`)."""
    try:
        return RESAMPLERS[name]
    except KeyError:
        raise ValueError(
            f"unknown resampling scheme {name!r}; choose one of {sorted(RESAMPLERS)}"
        ) from None
