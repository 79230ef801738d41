"""The paper predictive's pseudo-utterances (``BagOfWords.sample``) against the multinomial
law they must follow, per (particle, slot), tested with scipy's chi-square: words of four
(particle, slot) rows drawn in one call (one inverse CDF over all of them), batch dims in
front, one word and several; and the plug-in product of many bags against the posterior mean
``W`` of every slot (its per-slot normaliser ``xlogy`` to the bit)."""

from __future__ import annotations

import pytest
import torch
from scipy import stats as st

from spcoae_torch.models.bag_of_words import BagOfWords
from spcoae_torch.models.base import Component

F64 = torch.float64


def bag(counts: torch.Tensor, length: int) -> BagOfWords:
    words = BagOfWords(beta=0.1, pseudo_length=length)
    words.encode([f"w{g}" for g in range(counts.shape[-1])], device=torch.device("cpu"), dtype=F64)
    return words


COUNTS = torch.tensor(
    [
        [[5.0, 0.0, 2.0, 0.0, 1.0, 0.0], [0.0, 9.0, 0.0, 0.0, 0.0, 0.0]],
        [[0.0, 0.0, 0.0, 3.0, 3.0, 0.0], [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]],
    ],
    dtype=F64,
)  # [R = 2, L = 2, G = 6]; beta = 0.1 keeps every word possible, the last often rare


@pytest.mark.parametrize("length", [1, 4])
def test_every_slot_s_words_follow_its_posterior_mean(length):
    words = bag(COUNTS, length)
    draws = 6000
    # rows (r, l) = (0, 1), (1, 0), (1, 1): a row's place among those drawn is not its index
    slot = torch.tensor([[1, 0], [1, 1]]).repeat(draws, 1)  # [*B = 2 · draws, R]
    generator = torch.Generator().manual_seed(0)
    sample = words.sample({"counts": COUNTS}, slot, generator)  # [3 draws, R, G]
    assert sample.shape == (2 * draws, 2, 6)
    assert torch.equal(sample.sum(-1), torch.full((2 * draws, 2), float(length), dtype=F64))
    p_values = []
    for r, l in ((0, 1), (1, 0), (1, 1)):
        rows = slot[:, r] == l
        observed = sample[rows, r].sum(0)
        mean = (COUNTS[r, l] + 0.1) / (COUNTS[r, l] + 0.1).sum()
        p_values.append(st.chisquare(observed.numpy(), mean.numpy() * observed.sum().item())[1])
    assert min(p_values) > 1e-4, p_values


@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
def test_the_words_of_many_rows_follow_their_law_in_either_precision(dtype):
    """2·10⁴ rows drawn in one call (the planners draw from that many): the rank-shifted CDF
    of the last rows must resolve bins of 1/250, which a float32 search cannot (its grid is
    2·10⁴ · 2⁻²³ ≈ 2.4e-3 there), so the search runs in float64."""
    G, R, L = 250, 2000, 10
    counts = torch.zeros(R, L, G, dtype=dtype)  # every row uniform over the G words
    words = bag(counts, 4)
    slot = torch.arange(L).unsqueeze(-1).expand(L, R)  # [*B = L, R]: all R L rows used once
    sample = words.sample({"counts": counts}, slot, torch.Generator().manual_seed(3))
    assert sample.dtype == dtype and sample.shape == (L, R, G)
    late = sample[:, R // 2 :].sum((0, 1)).double()  # the rows of high rank
    assert st.chisquare(late.numpy())[1] > 1e-4


def test_many_bags_score_the_plug_in_product_with_a_per_slot_normaliser():
    """The planners' path (many bags against every slot): ``Σ_g S_g log W_lg`` with the
    posterior mean ``W`` (Appendix A.4, ``posterior_mean``), over 10⁵ slots and bags of up to
    15 words; the normaliser per slot is ``xlogy(1, t_l + G β)`` to the bit (the filter's
    one-bag path, ``xlogy(|S|, ·)``, takes the same log)."""
    words = bag(COUNTS, 4)
    generator = torch.Generator().manual_seed(2)
    x = torch.randint(0, 4, (8, 1, 6), generator=generator).to(F64)  # [N, 1, G] bags
    counts = torch.rand(1000, 100, 6, generator=generator, dtype=F64) * 30
    got = words.log_predictive({"counts": counts}, x)  # [N, R, L]
    W = words.posterior_mean({"counts": counts})["W"]  # [R, L, G]
    want = torch.xlogy(x.unsqueeze(-2), W).sum(-1)  # Σ_g S_g log W_lg: [N, R, L]
    torch.testing.assert_close(got, want, rtol=1e-13, atol=1e-12)
    total = counts.sum(-1) + 6 * 0.1
    assert torch.equal(words._log_normaliser(counts.sum(-1)), torch.xlogy(1.0, total))


@pytest.mark.parametrize("length", [1, 5, "observed"])
def test_the_words_drawn_and_scored_are_those_of_sample(length):
    """``sample_log_predictive`` (the planners' draws, scored from the words drawn without
    their ``[N, G]`` counts) draws the words that ``sample`` draws from the same generator,
    consumes it alike, and scores each bag as ``Σ_g S_g log W_ug`` against every slot ``u``
    (``W`` from ``posterior_mean``); ``"observed"`` lengths include empty bags."""
    words = bag(COUNTS, length)
    words.lengths = [0, 3, 7]
    generator = torch.Generator().manual_seed(4)
    unique = {"counts": torch.rand(9, 1, 6, generator=generator, dtype=F64) * 20}  # [U, 1, G]
    slot = torch.randint(0, 9, (5000,), generator=generator)
    drawn, sampled = torch.Generator().manual_seed(5), torch.Generator().manual_seed(5)
    got = words.sample_log_predictive(unique, slot, drawn)  # [N, U]
    x = words.sample({"counts": unique["counts"].transpose(0, 1)}, slot[:, None], sampled)
    assert torch.equal(drawn.get_state(), sampled.get_state())
    W = words.posterior_mean(unique)["W"][:, 0]  # [U, G]
    want = torch.xlogy(x, W).sum(-1)  # x [N, 1, G] against every slot: [N, U]
    torch.testing.assert_close(got, want, rtol=1e-13, atol=1e-12)
    if length == "observed":
        assert (x.sum(-1) == 0).any() and (got[x[:, 0].sum(-1) == 0] == 0).all()


def test_the_words_are_scored_in_blocks_like_all_at_once(monkeypatch):
    """More bags than one block of the sum of rows (``BLOCK``): the same values as one block."""
    words = bag(COUNTS, 4)
    unique = {"counts": COUNTS.reshape(4, 1, 6)}
    slot = torch.arange(4).repeat(300)
    whole = words.sample_log_predictive(unique, slot, torch.Generator().manual_seed(6))
    monkeypatch.setattr("spcoae_torch.models.bag_of_words.BLOCK", 7)
    blocks = words.sample_log_predictive(unique, slot, torch.Generator().manual_seed(6))
    assert torch.equal(whole, blocks)


def test_the_polya_predictive_draws_and_scores_through_sample():
    """The Pólya urn's draws are sequential: its ``sample_log_predictive`` is the default,
    ``sample`` then ``log_predictive``, to the bit."""
    words = BagOfWords(beta=0.1, pseudo_length=3, predictive="polya")
    words.encode([f"w{g}" for g in range(6)], device=torch.device("cpu"), dtype=F64)
    unique = {"counts": COUNTS.reshape(4, 1, 6)}
    slot = torch.arange(4).repeat(50)
    got = words.sample_log_predictive(unique, slot, torch.Generator().manual_seed(7))
    x = words.sample(
        {"counts": COUNTS.reshape(1, 4, 6)}, slot[:, None], torch.Generator().manual_seed(7)
    )
    assert torch.equal(got, words.log_predictive(unique, x)[..., 0])


def test_before_any_word_the_scores_are_the_default_path_s():
    """With no word known yet (``G = 0``) the paper predictive's scorer is the default path:
    every bag empty, scored 0 under every slot and column, the generator consumed as
    ``sample`` consumes it (the fast path would draw the words of an empty table)."""
    words = BagOfWords(beta=0.1, pseudo_length=3)
    unique = {"counts": torch.zeros(3, 1, 0, dtype=F64)}
    slot = torch.arange(3).repeat(4)
    columns = torch.tensor([2, 0, 0])
    ours, default = torch.Generator().manual_seed(8), torch.Generator().manual_seed(8)
    got = words.sample_scorer(unique, columns)(slot, ours)
    want = Component.sample_log_predictive(words, unique, slot, default)[:, columns]
    assert torch.equal(got, want) and torch.equal(got, torch.zeros(12, 3, dtype=F64))
    assert torch.equal(ours.get_state(), default.get_state())
