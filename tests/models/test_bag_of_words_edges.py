"""BagOfWords at its edges (found by mutation testing, docs/testing.md): what it refuses and
with which message, a fixed vocabulary, a restored vocabulary, seeded sampling, the Pólya urn
with observed lengths, per-particle bags in the predictive."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy import stats as st

from spcoae_torch.models.bag_of_words import BagOfWords

CPU, F64 = torch.device("cpu"), torch.float64


def test_the_paper_s_beta_is_the_default():
    assert BagOfWords().beta == 0.01  # Experiment I


@pytest.mark.parametrize(
    ("kw", "message"),
    [
        ({"beta": 0.0}, "beta must be > 0"),
        ({"beta": -1.0}, "beta must be > 0"),
        ({"predictive": "exact"}, "predictive must be 'paper' or 'polya'"),
        ({"pseudo_length": 0}, "pseudo_length must be an int >= 1 or 'observed'"),
        ({"pseudo_length": -2}, "pseudo_length must be an int >= 1 or 'observed'"),
        ({"pseudo_length": 1.5}, "pseudo_length must be an int >= 1 or 'observed'"),
    ],
)
def test_bad_settings_are_refused_by_name(kw, message):
    with pytest.raises(ValueError, match=message):
        BagOfWords(**kw)


@pytest.mark.parametrize(
    ("value", "message"),
    [
        (
            "kitchen",
            r"expected a list of words, got the string 'kitchen' \(pass \[word\] or a "
            "sentence through a preprocessing pipeline\\)",
        ),
        (42, "expected a list of words, got 42"),
        ({"kitchen": -1}, "the count of 'kitchen' must be an int >= 0"),
        ({"kitchen": True}, "the count of 'kitchen' must be an int >= 0"),
        ({"kitchen": 1.0}, "the count of 'kitchen' must be an int >= 0"),
        (["kitchen", ""], "every word must be a non-empty str"),
        (["   "], "every word must be a non-empty str without spaces around it, got '   '"),
        ([" kitchen "], "without spaces around it, got ' kitchen '"),
        ({"kitchen\n": 1}, "without spaces around it, got 'kitchen"),
    ],
)
def test_bad_bags_are_refused_by_name(value, message):
    with pytest.raises(ValueError, match=message):
        BagOfWords().validate(value)


def test_a_count_of_zero_is_a_valid_bag():
    c = BagOfWords(vocabulary=["kitchen", "bed"])
    c.validate({"kitchen": 0, "bed": 2})
    x = c.encode({"kitchen": 0, "bed": 2}, device=CPU, dtype=F64)
    assert x.tolist() == [0.0, 2.0]


def test_a_fixed_vocabulary_refuses_other_words_and_keeps_its_size():
    c = BagOfWords(vocabulary=["kitchen", "bed"])
    c.validate(["kitchen", "bed", "kitchen"])
    with pytest.raises(ValueError, match=r"words outside the fixed vocabulary: \['sofa'\]"):
        c.validate(["kitchen", "sofa"])
    assert c.vocabulary_size == 2
    grown = BagOfWords()
    grown.validate(["sofa"])  # a growing vocabulary takes any word


def test_a_restored_vocabulary_encodes_as_before():
    c = BagOfWords()
    for bag in (["kitchen"], ["bed", "sofa"]):
        c.observed(c.encode(bag, device=CPU, dtype=F64))
    other = BagOfWords()
    other.load_state_dict(c.state_dict())
    x = other.encode(["sofa", "kitchen", "lamp"], device=CPU, dtype=F64)
    assert other.words == ["kitchen", "bed", "sofa", "lamp"]
    assert x.tolist() == [1.0, 0.0, 1.0, 1.0]


@pytest.mark.parametrize(
    ("predictive", "length"), [("paper", 1), ("paper", 3), ("polya", 3), ("polya", "observed")]
)
def test_samples_are_reproducible_from_the_generator(predictive, length):
    c = BagOfWords(0.5, vocabulary=["a", "b", "c"], predictive=predictive, pseudo_length=length)
    for bag in (["a"], ["a", "b", "c"], ["b", "b"]):
        c.observed(c.encode(bag, device=CPU, dtype=F64))
    stats = c.update(
        c.init_stats(2, 2, device=CPU, dtype=F64),
        torch.tensor([[2.0, 0.0, 1.0]], dtype=F64),
        torch.tensor([0, 1]),
    )
    slot = torch.tensor([0, 1]).expand(50, 2)
    first = c.sample(stats, slot, torch.Generator().manual_seed(3))
    torch.manual_seed(0)  # the global stream must not matter
    again = c.sample(stats, slot, torch.Generator().manual_seed(3))
    torch.manual_seed(1)
    assert torch.equal(first, again)


def test_polya_pseudo_utterances_with_observed_lengths():
    """Lengths drawn from those heard (1, 3, 3, 0), each bag a Pólya draw of that length."""
    c = BagOfWords(0.5, vocabulary=["a", "b"], predictive="polya", pseudo_length="observed")
    for bag in (["a"], ["a", "b", "b"], ["b", "a", "a"], []):
        c.observed(c.encode(bag, device=CPU, dtype=F64))
    stats = c.init_stats(1, 1, device=CPU, dtype=F64)
    draws = c.sample(
        stats, torch.zeros(20000, 1, dtype=torch.long), torch.Generator().manual_seed(4)
    )
    lengths = draws.sum(-1).numpy().ravel().astype(int)
    observed = np.bincount(lengths, minlength=4)
    assert observed[2] == 0
    assert st.chisquare(observed[[0, 1, 3]], 20000 * np.array([1, 1, 2]) / 4).pvalue > 1e-3
    threes = draws[:, 0][draws[:, 0].sum(-1) == 3][:, 0].numpy().astype(int)  # count of "a"
    p = st.betabinom(3, 0.5, 0.5).pmf(range(4))
    assert st.chisquare(np.bincount(threes, minlength=4), len(threes) * p).pvalue > 1e-3


@pytest.mark.parametrize("predictive", ["paper", "polya"])
def test_log_predictive_of_one_bag_per_particle(predictive):
    """``x [R, G]`` (a bag per particle) equals each particle's own ``x [1, G]``."""
    c = BagOfWords(0.5, vocabulary=["a", "b", "c"], predictive=predictive)
    stats = c.update(
        c.init_stats(2, 3, device=CPU, dtype=F64),
        torch.tensor([[2.0, 0.0, 1.0], [0.0, 1.0, 0.0]], dtype=F64),
        torch.tensor([0, 2]),
    )
    x = torch.tensor([[1.0, 0.0, 0.0], [0.0, 2.0, 1.0]], dtype=F64)
    both = c.log_predictive(stats, x)  # [R = 2, L = 3]
    for r in range(2):
        one = c.log_predictive({k: v[r : r + 1] for k, v in stats.items()}, x[r : r + 1])
        torch.testing.assert_close(both[r], one[0], rtol=1e-12, atol=0)


def test_observed_lengths_before_any_utterance_are_one_word():
    c = BagOfWords(vocabulary=["a", "b"], pseudo_length="observed")
    stats = c.init_stats(1, 1, device=CPU, dtype=F64)
    draws = c.sample(stats, torch.zeros(100, 1, dtype=torch.long), torch.Generator())
    assert (draws.sum(-1) == 1).all()


@pytest.mark.parametrize("predictive", ["paper", "polya"])
def test_an_empty_batch_of_pseudo_utterances(predictive):
    c = BagOfWords(vocabulary=["a", "b"], predictive=predictive, pseudo_length=2)
    stats = c.init_stats(3, 2, device=CPU, dtype=F64)
    draws = c.sample(stats, torch.zeros(0, 3, dtype=torch.long), torch.Generator())
    assert draws.shape == (0, 3, 2)


@pytest.mark.parametrize("predictive", ["paper", "polya"])
def test_only_empty_utterances_heard_give_empty_pseudo_utterances(predictive):
    """With ``pseudo_length="observed"`` and only empty bags heard (an empty first answer is
    valid), every pseudo-utterance is the empty bag (it was a RuntimeError of
    ``torch.multinomial`` for ``"paper"``: a bug found by a surviving mutant)."""
    c = BagOfWords(vocabulary=["a", "b"], predictive=predictive, pseudo_length="observed")
    c.observed(c.encode([], device=CPU, dtype=F64))
    stats = c.init_stats(2, 3, device=CPU, dtype=F64)
    draws = c.sample(stats, torch.zeros(5, 2, dtype=torch.long), torch.Generator())
    assert draws.shape == (5, 2, 2) and (draws == 0).all()


@pytest.mark.parametrize("predictive", ["paper", "polya"])
def test_log_predictive_after_on_the_words_of_each_bag(predictive):
    """The bag of words' own ``log_predictive_after`` (only the words of each bag) equals the
    generic update-then-predictive of :class:`Component` with bags of several words, repeated
    words, an empty bag, and counts made before the vocabulary grew (narrower than the bags)."""
    from spcoae_torch.models.base import Component

    c = BagOfWords(0.3, predictive=predictive)
    early = [c.encode(bag, device=CPU, dtype=F64) for bag in (["a", "b", "a"], ["c"])]
    stats = c.init_stats(2, 3, device=CPU, dtype=F64)  # 2 particles, 3 slots, G = 3
    stats = c.update(stats, c._pad(early[0]).expand(2, 3), torch.tensor([0, 1]))
    stats = c.update(stats, early[1].expand(2, 3), torch.tensor([1, 1]))
    bags = [["d", "a"], [], ["b", "b", "e", "a"], ["c"]]  # the vocabulary grows to 5
    encoded = [c.encode(bag, device=CPU, dtype=F64) for bag in bags]
    x = torch.stack([c._pad(bag) for bag in encoded])
    added = x.roll(1, 0)
    one_slot = {"counts": stats["counts"].reshape(6, 1, 3)}  # G = 3 < 5
    rows = torch.tensor([[0, 1, 5], [2, 2, 3], [4, 0, 1], [5, 5, 0]])
    result = c.log_predictive_after(one_slot, rows, added, x)
    generic = Component.log_predictive_after(c, one_slot, rows, added, x)
    torch.testing.assert_close(result, generic, rtol=1e-12, atol=1e-12)
    assert bool((result[1] == 0).all())  # the empty bag: probability 1 whatever was added
