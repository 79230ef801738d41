"""Each particle's own history (:class:`~spcoae_torch.engine.particles.History`): kept once per
distinct row, read per particle; and a rejuvenation of a state whose history has rows no
particle reads (a selection of particles) equals that of the same particles' histories."""

from __future__ import annotations

import torch
from test_rejuvenation import DATA, run

from spcoae_torch.engine import ParticleFilter
from spcoae_torch.engine.factory import paper_model
from spcoae_torch.engine.particles import History, ParticleState
from spcoae_torch.engine.rejuvenation import rejuvenate

CONCEPTS = torch.tensor([[0, 1, 1], [2, 0, 1], [0, 0, 0]])
POSITIONS = torch.tensor([[3, 3, 1], [0, 2, 2], [1, 1, 1]])


def test_rows_are_read_per_particle_selected_and_extended():
    history = History(CONCEPTS, POSITIONS, torch.tensor([2, 0, 0, 1, 2]))
    assert history.num_observations == 3
    assert torch.equal(history.concepts, CONCEPTS[[2, 0, 0, 1, 2]])
    assert torch.equal(history.positions, POSITIONS[[2, 0, 0, 1, 2]])
    concepts, positions = history.of(torch.tensor([3, 0]))
    assert torch.equal(concepts, CONCEPTS[[1, 2]]) and torch.equal(positions, POSITIONS[[1, 2]])
    chosen = history.select(torch.tensor([3, 3, 1, 4, 0]))  # resampling: only the row index
    assert chosen.concept_rows is history.concept_rows
    assert torch.equal(chosen.concepts, history.concepts[[3, 3, 1, 4, 0]])
    # a step: particles 0..4 drew these; two new lineages, from particles 3 and 1
    concept, position = torch.tensor([5, 6, 7, 8, 9]), torch.tensor([0, 1, 2, 3, 4])
    after = history.extended(concept, position, torch.tensor([3, 1]), torch.tensor([1, 0, 0]))
    assert after.concept_rows.shape == (2, 4)
    assert torch.equal(after.concepts[:, :3], history.concepts[[1, 3, 3]])
    assert torch.equal(after.concepts[:, 3], torch.tensor([6, 8, 8]))
    assert torch.equal(after.positions[:, 3], torch.tensor([1, 3, 3]))


def test_empty_and_per_particle_histories():
    empty = History.empty(4, torch.device("cpu"))
    assert empty.num_observations == 0 and empty.concepts.shape == (4, 0)
    own = History.of_particles(CONCEPTS, POSITIONS)
    assert torch.equal(own.row, torch.arange(3)) and torch.equal(own.concepts, CONCEPTS)


def test_rejuvenating_a_selection_equals_rejuvenating_its_histories():
    pf = run(ParticleFilter(paper_model(), 50, seed=1, rejuvenate=1, rejuvenate_every=100), DATA)
    history = pf.state.history
    assert history.concept_rows.shape[0] > 1
    keep = int((history.row == history.row.max()).nonzero()[0])  # the last row's first reader
    selected = pf.state.select(torch.full((50,), keep))  # every other row is read by none
    assert selected.lineages is None and selected.history.concept_rows.shape[0] > 1
    per_particle = ParticleState.from_tensors(selected.tensors())  # a row per particle
    moved = [
        rejuvenate(
            pf.model, s, pf.observation_log, torch.Generator().manual_seed(0), sweeps=1, window=4
        ).tensors()
        for s in (selected, per_particle)
    ]
    assert moved[0].keys() == moved[1].keys()
    for key in moved[0]:
        assert torch.equal(moved[0][key], moved[1][key]), key
