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


def test_learning_scores_are_weighted_scikit_learn_aris(pf):
    given = {"position": CANDIDATES}
    w = pf.weights()
    scores = learning_scores(pf.model, pf.state, w, given, TRUTH, HISTORY)
    pad_c, pad_i = padded_assignments(pf.model, pf.state, given, HISTORY)
    expected = sum(float(w[r]) * adjusted_rand_score(TRUTH, pad_c[r].numpy()) for r in range(60))
    assert scores["ari_C_padded"] == pytest.approx(expected, abs=1e-10)
    step = sum(
        float(w[r]) * adjusted_rand_score(TRUTH[HISTORY], pf.state.positions[r].numpy())
        for r in range(60)
    )
    assert scores["ari_i"] == pytest.approx(step, abs=1e-10)
