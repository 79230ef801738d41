"""Predictive padding and the learning scores, against a per-candidate, per-particle loop."""

import numpy as np
import pytest
import torch
from sklearn.metrics import adjusted_rand_score

from spcoae_torch.engine import ParticleFilter
from spcoae_torch.engine.factory import paper_model
from spcoae_torch.observation import Observation
from spcoae_torch.records.evaluation import learning_scores, padded_assignments

CANDIDATES = torch.tensor(
    [[0.0, 0.0], [0.2, 0.1], [4.0, 4.0], [4.1, 3.8], [-3.0, 2.0]], dtype=torch.float64
)
TRUTH = np.array([0, 0, 1, 1, 2])
HISTORY = [0, 2, 0]  # candidate 0 heard twice: its latest observation counts
WORDS = {0: "kitchen", 2: "bedroom"}


@pytest.fixture(scope="module")
def pf():
    f = ParticleFilter(paper_model(), 60, seed=3)
    for a in HISTORY:
        f.update(Observation(position=CANDIDATES[a].tolist(), words=[WORDS[a]]))
    return f


def test_padding_keeps_latest_observation_and_maps_the_rest(pf):
    given = {"position": CANDIDATES}
    pad_c, pad_i = padded_assignments(pf.model, pf.state, given, HISTORY)
    assert pad_c.shape == (60, 5)
    for r in range(60):
        assert pad_c[r, 0] == pf.state.concepts[r, 2] and pad_i[r, 0] == pf.state.positions[r, 2]
        assert pad_c[r, 2] == pf.state.concepts[r, 1]
        for a in (1, 3, 4):  # unobserved: MAP of prior x position predictive, one at a time
            x = {"position": CANDIDATES[a].view(1, 2)}
            terms = pf.model.log_joint(pf.state.n_ci, pf.state.stats, x)[r]  # [L, K]
            best = int(terms.flatten().argmax())
            assert (int(pad_c[r, a]), int(pad_i[r, a])) == divmod(best, pf.model.K)


#: Candidate 4 (another room) said "kitchen" too: the particles disagree on every score.
MIXED = [0, 2, 0, 4]


def test_learning_scores_are_weighted_scikit_learn_aris():
    pf = ParticleFilter(paper_model(), 60, seed=3)
    for a in MIXED:
        pf.update(Observation(position=CANDIDATES[a].tolist(), words=[WORDS.get(a, "kitchen")]))
    given = {"position": CANDIDATES}
    # unequal weights (the filter's are 1/R after its resampling at every step)
    noise = torch.randn(60, generator=torch.Generator().manual_seed(1), dtype=torch.float64)
    w = torch.softmax(2.0 * noise, 0)
    assert float(w.max() / w.min()) > 10
    scores = learning_scores(pf.model, pf.state, w, given, TRUTH, MIXED)
    pad_c, pad_i = padded_assignments(pf.model, pf.state, given, MIXED)
    state = pf.state
    expected = {
        "ari_C": (TRUTH[MIXED], state.concepts),
        "ari_i": (TRUTH[MIXED], state.positions),
        "ari_C_padded": (TRUTH, pad_c),
        "ari_i_padded": (TRUTH, pad_i),
    }
    for key, (truth, labels) in expected.items():
        aris = np.array([adjusted_rand_score(truth, labels[r].numpy()) for r in range(60)])
        assert scores[key] == pytest.approx(float(w.numpy() @ aris), abs=1e-10), key
        assert np.ptp(aris) > 0.4, key  # the particles disagree: the weighting matters


def _words(model, word):
    encoded = model.encode({"words": [word]}, device=torch.device("cpu"), dtype=torch.float64)
    return encoded["words"]


def _flat_argmax(model, n_ci, stats, given):
    best = model.log_joint(n_ci, stats, given).flatten(-2).argmax(-1)
    return best // model.K, best % model.K


def test_map_assignment_is_the_flat_argmax_of_the_log_joint(pf):
    """Position alone takes the [R, K] path, position + words the [R, L, K] one; both equal
    argmax over the flattened log joint on every particle and candidate."""
    for given in (
        {"position": CANDIDATES.unsqueeze(1)},
        {
            "position": CANDIDATES[:2].unsqueeze(1),
            "words": torch.stack([_words(pf.model, w) for w in ("kitchen", "bedroom")]).unsqueeze(
                1
            ),
        },
    ):
        got = pf.model.map_assignment(pf.state.n_ci, pf.state.stats, given)
        want = _flat_argmax(pf.model, pf.state.n_ci, pf.state.stats, given)
        assert torch.equal(got[0], want[0]) and torch.equal(got[1], want[1])


def test_map_assignment_breaks_ties_as_the_flat_argmax():
    """Equal maxima at (l, k) = (0, 1) and (1, 0), and at every empty slot of an empty
    particle: the first in (l, k) order wins, (0, 1) and (0, 0), not the first k's best l."""
    f = ParticleFilter(paper_model(), 2, seed=0)
    n_ci = torch.zeros_like(f.state.n_ci)
    n_ci[0, 0, 1] = n_ci[0, 1, 0] = 1.0  # particle 0: two tied cells; particle 1: empty
    given = {"position": CANDIDATES[:1].unsqueeze(1)}  # the position predictive of no data
    concept, position = f.model.map_assignment(n_ci, f.state.stats, given)
    assert concept.tolist() == [[0, 0]] and position.tolist() == [[1, 0]]
    want_concept, want_position = _flat_argmax(f.model, n_ci, f.state.stats, given)
    assert torch.equal(concept, want_concept) and torch.equal(position, want_position)
