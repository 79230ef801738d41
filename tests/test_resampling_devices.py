"""The resamplers draw their uniforms and stratum offsets on the weights' device.

This machine may have no accelerator, but the meta device stands in for one: a tensor made on
the CPU cannot meet meta weights (``Tensor on device meta is not on the expected device
cpu``), so a resampler whose ``torch.rand`` or ``torch.arange`` loses ``device=weights.device``
fails here. The residual resampler reads its counts back (``int(copies.sum())``), which a meta
tensor cannot do: it has no device argument of its own (the one-argument ``repeat_interleave``
keeps the counts' device) and draws its rest through ``multinomial``, checked here; its values
are checked against its definition in ``test_resampling_definition.py``.
"""

from __future__ import annotations

import pytest
import torch

from spcoae_torch.engine.resampling import get_resampler


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
@pytest.mark.parametrize("name", ["multinomial", "stratified", "systematic"])
def test_ancestors_are_drawn_on_the_weights_device(name, dtype):
    weights = torch.full((4,), 0.25, dtype=dtype, device="meta")
    ancestors = get_resampler(name)(weights, torch.Generator().manual_seed(0), 6)
    assert ancestors.device.type == "meta"
    assert ancestors.dtype == torch.long and ancestors.shape == (6,)
