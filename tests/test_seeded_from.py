"""``rng.seeded_from``: a block that draws from torch's global RNG (Pyro's and
torch.distributions' gamma draws take no generator) draws the stream that
``torch.manual_seed`` of a seed drawn from the caller's generator gives, and leaves the global
RNG as it was."""

from __future__ import annotations

import pytest
import torch

from spcoae_torch.rng import seeded_from


def test_the_block_draws_the_stream_of_a_seed_from_the_generator():
    generator = torch.Generator().manual_seed(3)
    twin = torch.Generator().manual_seed(3)
    seed = int(torch.randint(0, 2**62, (1,), generator=twin))
    torch.manual_seed(seed)
    expected = torch.randn(5, dtype=torch.float64)
    with seeded_from(generator):
        got = torch.randn(5, dtype=torch.float64)
    assert torch.equal(got, expected)
    assert torch.equal(generator.get_state(), twin.get_state())  # one draw taken from it


def test_the_global_rng_is_left_as_it_was():
    torch.manual_seed(11)
    before = torch.get_rng_state()
    with seeded_from(torch.Generator().manual_seed(4)):
        torch.rand(7)
    assert torch.equal(torch.get_rng_state(), before)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_a_cuda_generator_seeds_its_device_and_restores_it():
    """A CUDA generator (its device's index given or not) seeds that device's global RNG for
    the block, the stream of ``torch.cuda.manual_seed``, and leaves it as it was."""
    for device in ("cuda", f"cuda:{torch.cuda.current_device()}"):
        generator = torch.Generator(device=device).manual_seed(5)
        twin = torch.Generator(device=device).manual_seed(5)
        seed = int(torch.randint(0, 2**62, (1,), generator=twin, device=device))
        torch.cuda.manual_seed(seed)
        expected = torch.randn(5, device="cuda")
        before = torch.cuda.get_rng_state()
        with seeded_from(generator):
            got = torch.randn(5, device="cuda")
        assert torch.equal(got, expected)
        assert torch.equal(torch.cuda.get_rng_state(), before)
