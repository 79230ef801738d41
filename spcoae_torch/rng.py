"""Reproducible randomness from one ``torch.Generator``.

Most draws take the generator directly. Samplers that do not accept one (the gamma draws of
torch.distributions and Pyro) run inside :func:`seeded_from`, which forks torch's global RNG and
seeds it from the generator, so the run stays reproducible and the global RNG is untouched.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import torch
from torch import Tensor


@contextlib.contextmanager
def seeded_from(generator: torch.Generator) -> Iterator[None]:
    """Run a block with torch's global RNG seeded from ``generator`` (restored after)."""
    seed = int(torch.randint(0, 2**62, (1,), generator=generator, device=generator.device))
    devices = [generator.device] if generator.device.type == "cuda" else []
    with torch.random.fork_rng(devices=devices):
        torch.manual_seed(seed)
        yield


def categorical(logits: Tensor, generator: torch.Generator) -> Tensor:
    """One draw per row from ``softmax(logits)``: ``[*B, V]`` -> ``[*B]`` (inverse CDF)."""
    probs = torch.softmax(logits, dim=-1)
    cdf = probs.cumsum(-1)
    u = torch.rand(cdf.shape[:-1] + (1,), generator=generator, device=cdf.device, dtype=cdf.dtype)
    u = u * cdf[..., -1:]
    index = torch.searchsorted(cdf.contiguous(), u.contiguous()).squeeze(-1)
    return index.clamp_(max=logits.shape[-1] - 1)
