"""The Pyro program of the generative process against the engine's prior predictive."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy import stats

from spcoae_torch.engine import ParticleFilter
from spcoae_torch.engine.factory import paper_model
from spcoae_torch.engine.generative import simulate
from spcoae_torch.engine.hyperparams import Hyperparameters
from spcoae_torch.observation import Observation

H = Hyperparameters(kappa0=0.5, m0=(1.0, -2.0), V0=((2.0, 0.5), (0.5, 1.0)), nu0=5.0, L=4, K=4)


def test_first_position_follows_the_student_t_prior_predictive():
    draws = np.stack([simulate(1, 3, H, seed=s)["x"][0].numpy() for s in range(1500)])
    df = H.nu0 - 2 + 1
    scale = np.array(H.V0) * (H.kappa0 + 1) / (H.kappa0 * df)
    for d in range(2):
        result = stats.kstest(draws[:, d], stats.t(df, loc=H.m0[d], scale=np.sqrt(scale[d, d])).cdf)
        assert result.pvalue > 0.001
    # The engine's prior predictive is the same Student-t.
    pf = ParticleFilter(paper_model(H), 1, seed=0)
    x = torch.tensor([[0.3, -1.0]], dtype=torch.float64)
    lp = pf.model.component("position").log_predictive(pf.state.stats["position"], x)
    expected = stats.multivariate_t(loc=H.m0, shape=scale, df=df).logpdf([0.3, -1.0])
    assert float(lp[0, 0]) == pytest.approx(expected, rel=1e-10)


def test_first_word_is_uniform_and_assignments_are_in_range():
    draws = [simulate(3, 5, H, seed=s) for s in range(600)]
    words = np.array([int(d["S"][0].argmax()) for d in draws])
    _, p = stats.chisquare(np.bincount(words, minlength=5))
    assert p > 0.001
    assert all(int(d["C"].max()) < H.L and int(d["i"].max()) < H.K for d in draws)
    assert all(d["S"].sum(-1).eq(1).all() for d in draws)


def test_filter_learns_simulated_data():
    data = simulate(40, 6, Hyperparameters(L=4, K=4, kappa0=0.01), seed=2, words_per_utterance=2)
    pf = ParticleFilter(paper_model(Hyperparameters(L=4, K=4, kappa0=0.01)), 200, seed=0)
    vocab = [f"w{g}" for g in range(6)]
    for x, s in zip(data["x"], data["S"], strict=True):
        pf.update(
            Observation(position=x.tolist(), words={vocab[g]: int(c) for g, c in enumerate(s) if c})
        )
    from sklearn.metrics import adjusted_rand_score

    best = pf.best_particle()
    assert adjusted_rand_score(data["i"].numpy(), pf.state.positions[best].numpy()) > 0.5
