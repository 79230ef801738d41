"""Resume: stop at step n, reload a checkpoint into a fresh filter, continue: identical."""

from __future__ import annotations

import io

import pytest
import torch

from spcoae_torch.engine import ParticleFilter
from spcoae_torch.engine.factory import paper_model
from spcoae_torch.observation import Observation

DATA = [
    ([0.1 * n, (-1) ** n * 0.5 + n % 3], [["kitchen"], ["bedroom", "bed"], ["toilet"]][n % 3])
    for n in range(12)
]


def run(pf, data):
    for x, w in data:
        pf.update(Observation(position=x, words=w))
    return pf


@pytest.mark.parametrize("ess_threshold", [None, 0.5])
def test_resumed_run_equals_uninterrupted_run(ess_threshold):
    whole = run(ParticleFilter(paper_model(), 200, seed=7, ess_threshold=ess_threshold), DATA)
    first = run(ParticleFilter(paper_model(), 200, seed=7, ess_threshold=ess_threshold), DATA[:5])
    buffer = io.BytesIO()
    torch.save(first.state_dict(), buffer)
    buffer.seek(0)
    resumed = ParticleFilter(paper_model(), 200, seed=999, ess_threshold=ess_threshold)
    resumed.load_state_dict(torch.load(buffer, weights_only=True))
    run(resumed, DATA[5:])
    for key, tensor in whole.state.tensors().items():
        assert torch.equal(tensor, resumed.state.tensors()[key]), key
    assert whole.model.state_dict() == resumed.model.state_dict()


def test_checkpoint_of_another_model_is_refused():
    pf = run(ParticleFilter(paper_model(), 20, seed=0), DATA[:2])
    from dataclasses import replace

    from spcoae_torch.engine.hyperparams import Hyperparameters

    other = ParticleFilter(paper_model(replace(Hyperparameters(), L=5)), 20)
    with pytest.raises(ValueError, match="L"):
        other.load_state_dict(pf.state_dict())
    with pytest.raises(ValueError, match="checkpoint"):
        other.load_state_dict({"tensors": {}})
