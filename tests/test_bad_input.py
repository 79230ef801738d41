"""Bad input raises a ValueError naming the problem and leaves the learned state unchanged."""

from __future__ import annotations

import copy

import pytest
import torch

from spcoae_torch.engine import ParticleFilter
from spcoae_torch.engine.factory import paper_model
from spcoae_torch.observation import Observation


@pytest.fixture
def pf():
    f = ParticleFilter(paper_model(), 30, seed=0)
    f.update(Observation(position=[0.0, 0.0], words=["kitchen"]))
    return f


BAD = [
    (dict(position=[float("nan"), 0.0], words=["a"]), "finite"),
    (dict(position=[float("inf"), 0.0], words=["a"]), "finite"),
    (dict(position=[0.0, 0.0, 1.0], words=["a"]), "dimension 2"),
    (dict(position="here", words=["a"]), "numeric"),
    (dict(position=[0.0, 0.0], words=["a", 3]), "str"),
    (dict(position=[0.0, 0.0], words="kitchen"), "list of words"),
    (dict(position=[0.0, 0.0], words={"a": -1}), ">= 0"),
    (dict(position=[0.0, 0.0], words=["new", ""]), "non-empty"),
    (dict(position=[0.0, 0.0], words=["   "]), "without spaces around it"),
    (dict(position=[0.0, 0.0], words=["new", " kitchen"]), "without spaces around it"),
    (dict(position=["1", "2"], words=["a"]), "numeric"),
    (dict(position=[True, False], words=["a"]), "numeric"),
    (dict(position=[1e200, 0.0], words=["new"]), "zero probability"),  # no particle explains it
    (dict(position=[0.0, 0.0], smell=["x"]), "smell"),
    ({}, r"an observation holds at least one of the modalities \['position', 'words'\]"),
]


@pytest.mark.parametrize(("observation", "message"), BAD)
def test_bad_observation_is_refused_and_state_unchanged(pf, observation, message):
    before = {k: t.clone() for k, t in pf.state.tensors().items()}
    model_before = copy.deepcopy(pf.model.state_dict())
    generator_before = pf.generator.get_state()
    with pytest.raises(ValueError, match=message):
        pf.update(Observation(observation))
    for key, tensor in pf.state.tensors().items():
        assert torch.equal(tensor, before[key]), key
    assert pf.model.state_dict() == model_before
    assert torch.equal(pf.generator.get_state(), generator_before)


def test_empty_utterance_is_a_valid_observation(pf):
    pf.update(Observation(position=[0.2, 0.1], words=[]))
    assert pf.num_observations == 2


def test_word_counts_are_accepted(pf):
    pf.update(Observation(position=[0.2, 0.1], words={"kitchen": 2, "sink": 1}))
    assert pf.model.component("words").vocabulary_size == 2


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        (dict(num_particles=0), "num_particles"),
        (dict(resampling="magic"), "magic"),
        (dict(ess_threshold=1.5), "ess_threshold"),
        (dict(seed="abc"), "seed must be an int, got 'abc'"),
        (dict(seed=True), "seed must be an int, got True"),
        (dict(device="gpu"), "device must be a torch device"),
    ],
)
def test_bad_filter_options(kwargs, message):
    with pytest.raises(ValueError, match=message):
        ParticleFilter(paper_model(), **kwargs)
