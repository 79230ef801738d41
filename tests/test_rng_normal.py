"""``rng.standard_normal``: torch's ``normal_`` values to a few ulp, from the same stream.

The reference is torch's own ``normal_`` from the same seed of the global RNG: the values
(absolute 1e-15; 4.4e-16 measured, about 2 ulp at the largest draws, most values equal to the
bit: only Box-Muller's ``log``, ``cos`` and ``sin`` round otherwise, and near 0 an absolute
bound is the meaningful one) and the generator's state afterwards (exactly: the same uniforms
were consumed, including the 16 extra of a size that 16 does not divide).
"""

from __future__ import annotations

import pytest
import torch
from torch import Tensor

from spcoae_torch.rng import standard_normal

F64 = torch.float64
CPU = torch.device("cpu")


def torch_normal(shape: tuple[int, ...], dtype: torch.dtype = F64) -> tuple[Tensor, Tensor]:
    torch.manual_seed(11)
    values = torch.empty(shape, dtype=dtype).normal_()
    return values, torch.random.get_rng_state()


def ours(shape: tuple[int, ...], dtype: torch.dtype = F64) -> tuple[Tensor, Tensor]:
    torch.manual_seed(11)
    values = standard_normal(shape, dtype=dtype, device=CPU)
    return values, torch.random.get_rng_state()


@pytest.mark.parametrize("shape", [(16,), (17,), (31,), (32,), (5, 7), (1000,), (125, 8)])
def test_the_values_and_the_stream_are_torch_s(shape):
    with torch.random.fork_rng(devices=[]):
        expected, state_after = torch_normal(shape)
        got, our_state_after = ours(shape)
    assert got.shape == expected.shape and got.dtype == F64
    torch.testing.assert_close(got, expected, rtol=0, atol=1e-15)
    assert torch.equal(our_state_after, state_after)
    if expected.numel() >= 1000:
        assert 0.9 < got.std() < 1.1 and abs(got.mean()) < 0.1


@pytest.mark.parametrize(("shape", "dtype"), [((15,), F64), ((40,), torch.float32)])
def test_elsewhere_it_is_normal_itself(shape, dtype):
    with torch.random.fork_rng(devices=[]):
        expected, state_after = torch_normal(shape, dtype)
        got, our_state_after = ours(shape, dtype)
    assert got.dtype == dtype
    assert torch.equal(got, expected) and torch.equal(our_state_after, state_after)


def test_the_tail_of_a_size_not_a_multiple_of_16_is_redrawn():
    """The last 16 values of 17 come from 16 new uniforms, not from the first 32: the first
    value is shared with a draw of 16, the last is not."""
    with torch.random.fork_rng(devices=[]):
        sixteen, _ = ours((16,))
        seventeen, _ = ours((17,))
    assert seventeen[0] == sixteen[0]
    assert seventeen[16] != sixteen[15]
