"""The PMI table of ``spcoae_torch.language.pmi`` against numpy, from the definition.

PMI(s; k) = log p(s | i = k) − log p(s), with p(s | i = k) = Σ_l p(C = l | i = k) W_ls,
p(C = l | i = k) = π_l φ_lk / Σ_l' π_l' φ_l'k and p(s) = Σ_l π_l W_ls, written here as loops
over l, k and s. Checked by value and by sign: a word said only in the concept that owns a
position distribution has a positive PMI there, a word of another concept a negative one.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from spcoae_torch.language.pmi import pmi_table, top_words


def numpy_pmi(pi: np.ndarray, phi: np.ndarray, W: np.ndarray) -> np.ndarray:
    L, K = phi.shape
    G = W.shape[1]
    out = np.zeros((K, G))
    for k in range(K):
        norm = sum(pi[l] * phi[l, k] for l in range(L))
        for s in range(G):
            p_s_given_k = sum(pi[l] * phi[l, k] / norm * W[l, s] for l in range(L))
            p_s = sum(pi[l] * W[l, s] for l in range(L))
            out[k, s] = math.log(p_s_given_k) - math.log(p_s)
    return out


@pytest.mark.parametrize("seed", range(3))
def test_pmi_table_matches_the_definition(seed):
    rng = np.random.default_rng(seed)
    L, K, G = 3, 4, 5
    pi = rng.dirichlet(np.ones(L))
    phi = rng.dirichlet(np.ones(K), size=L)
    W = rng.dirichlet(np.ones(G), size=L)
    value = pmi_table(torch.as_tensor(pi), torch.as_tensor(phi), torch.as_tensor(W))
    assert value.shape == (K, G)
    np.testing.assert_allclose(value.numpy(), numpy_pmi(pi, phi, W), rtol=1e-12, atol=1e-14)


def sharp() -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, list[str]]:
    """Two concepts: 0 owns position 0 and says "kitchen", 1 owns position 1 and says "bed"."""
    pi = torch.tensor([0.5, 0.5], dtype=torch.float64)
    phi = torch.tensor([[0.9, 0.1], [0.1, 0.9]], dtype=torch.float64)
    W = torch.tensor([[0.8, 0.1, 0.1], [0.1, 0.8, 0.1]], dtype=torch.float64)
    return pi, phi, W, ["kitchen", "bed", "the"]


def test_pmi_sign_a_place_s_own_word_is_positive_another_s_negative():
    pi, phi, W, _ = sharp()
    table = pmi_table(pi, phi, W)
    # p(kitchen | i=0) = 0.9*0.8 + 0.1*0.1 = 0.73, p(kitchen) = 0.45
    assert float(table[0, 0]) == pytest.approx(math.log(0.73 / 0.45), rel=1e-12)
    assert table[0, 0] > 0 and table[1, 1] > 0
    assert table[0, 1] < 0 and table[1, 0] < 0
    assert float(table[0, 2]) == pytest.approx(0.0, abs=1e-12)  # said equally everywhere


def test_top_words_are_sorted_by_pmi_with_their_values():
    pi, phi, W, words = sharp()
    top = top_words(pi, phi, W, words, slots=[0, 1], top=2)
    expected = numpy_pmi(pi.numpy(), phi.numpy(), W.numpy())
    assert [w for w, _ in top[0]] == ["kitchen", "the"]
    assert [w for w, _ in top[1]] == ["bed", "the"]
    for k in (0, 1):
        for word, value in top[k]:
            assert value == pytest.approx(expected[k, words.index(word)], rel=1e-12, abs=1e-14)


def test_top_words_gives_five_by_default():
    rng = np.random.default_rng(4)
    pi, phi = rng.dirichlet(np.ones(2)), rng.dirichlet(np.ones(3), size=2)
    W = rng.dirichlet(np.ones(8), size=2)
    words = [f"w{g}" for g in range(8)]
    args = [torch.as_tensor(v) for v in (pi, phi, W)]
    top = top_words(*args, words, slots=[2])
    assert list(top) == [2] and len(top[2]) == 5
    values = [v for _, v in top[2]]
    assert values == sorted(values, reverse=True)
    assert values[0] == pytest.approx(numpy_pmi(pi, phi, W)[2].max(), rel=1e-12)
