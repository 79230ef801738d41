"""What ``ParticleFilter`` reports besides the posterior (found by mutation testing,
docs/testing.md): each step's ``StepResult``, the ESS and resampling decision, ``occupied``,
``best_particle``, the settings it refuses, and what a checkpoint restores."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
import torch

from spcoae_torch.engine import ParticleFilter
from spcoae_torch.engine import filter as filter_module
from spcoae_torch.engine.concept_prior import ConceptPrior
from spcoae_torch.engine.model import SpatialConceptModel
from spcoae_torch.models.bag_of_words import BagOfWords
from spcoae_torch.models.gaussian_position import GaussianPosition

OBSERVATIONS = [
    {"position": [0.1, 0.2], "words": ["kitchen"]},
    {"position": [3.0, 2.5], "words": ["bed", "bed"]},
    {"position": [0.3, -0.1]},  # no words heard
    {"position": [3.3, 2.2], "words": ["bed"]},
]


def model(L: int = 3, K: int = 4) -> SpatialConceptModel:
    return SpatialConceptModel(
        [GaussianPosition(m0=(0.5, 0.5), kappa0=0.2), BagOfWords(0.3)],
        ConceptPrior(alpha=1.0, gamma=0.5, L=L, K=K),
    )


def numpy_ess(log_weights: np.ndarray) -> float:
    w = np.exp(log_weights - log_weights.max())
    w /= w.sum()
    return float(1.0 / (w**2).sum())


@pytest.mark.parametrize("ess_threshold", [None, 0.6])
def test_step_results_report_the_evidence_increment_ess_and_resampling(ess_threshold):
    pf = ParticleFilter(model(), 64, seed=2, ess_threshold=ess_threshold)
    for observation in OBSERVATIONS:
        before = pf.log_evidence
        result = pf.update(observation)
        assert result.log_increment == pytest.approx(pf.log_evidence - before, abs=1e-12)
        assert result.log_increment < 0  # a density of a 2-D point and words, here below 1
        # the ESS is taken before resampling: from the weights the step produced
        if ess_threshold is None:
            assert result.resampled is True
            np.testing.assert_allclose(pf.weights().numpy(), 1 / 64)
        else:
            assert result.resampled is (result.ess < ess_threshold * 64)
            if not result.resampled:
                assert result.ess == pytest.approx(numpy_ess(pf.state.log_weights.numpy()))
        assert 1.0 <= result.ess <= 64.0 + 1e-9
        assert isinstance(result.ess, float) and isinstance(result.log_increment, float)


def test_the_ess_threshold_is_a_strict_bound():
    """On the first step every particle has the same weight: ESS = R exactly, which is not
    below 1 · R, so ``ess_threshold=1`` does not resample there (``<``, not ``<=``)."""
    pf = ParticleFilter(model(), 32, seed=0, ess_threshold=1.0)
    result = pf.update(OBSERVATIONS[0])
    assert result.ess == 32.0
    assert result.resampled is False
    assert pf.effective_sample_size() == pytest.approx(32.0)
    # the second step is symmetric too (every particle is a relabelling of the others); by the
    # third the particles differ, so do their weights: ESS < R, resampled
    results = [pf.update(observation) for observation in OBSERVATIONS[1:]]
    assert any(r.ess < 32 for r in results)
    assert all(r.resampled is (r.ess < 32) for r in results)


def test_occupied_best_particle_and_ess_against_numpy():
    pf = ParticleFilter(model(), 40, seed=5, ess_threshold=1e-9)  # never resampled
    for observation in OBSERVATIONS:
        pf.update(observation)
    n_ci = pf.state.n_ci.numpy()
    occupied = pf.occupied()
    np.testing.assert_array_equal(occupied["concepts"].numpy(), (n_ci.sum(2) > 0).sum(1))
    np.testing.assert_array_equal(occupied["positions"].numpy(), (n_ci.sum(1) > 0).sum(1))
    concepts, positions = pf.state.concepts.numpy(), pf.state.positions.numpy()
    for r in range(40):
        assert occupied["concepts"][r] == len(set(concepts[r]))
        assert occupied["positions"][r] == len(set(positions[r]))
    log_w = pf.state.log_weights.numpy()
    assert pf.best_particle() == int(np.argmax(log_w))
    assert pf.effective_sample_size() == pytest.approx(numpy_ess(log_w), rel=1e-12)
    assert pf.effective_sample_size() < 40  # the weights differ


def test_only_the_heard_modalities_are_reported_to_their_components():
    pf = ParticleFilter(model(), 8, seed=0)
    words = pf.model.component("words")
    pf.update(OBSERVATIONS[0])
    pf.update(OBSERVATIONS[2])  # no words
    pf.update(OBSERVATIONS[1])
    assert words.lengths == [1, 2]


def test_the_update_keeps_no_autograd_record_and_its_state_is_read_only():
    # The update runs under torch.inference_mode: its tensors carry no autograd bookkeeping
    # (fewer dispatches per op) and refuse in-place changes (the state is immutable); the
    # checkpoint's copies are ordinary tensors, which a user may change.
    pf = ParticleFilter(model(), 30, seed=2)
    for observation in OBSERVATIONS:
        pf.update(observation)
    made = [pf.state.n_ci, pf.state.log_weights, *pf.state.stats["position"].values()]
    assert all(t.is_inference() for t in made)
    with pytest.raises(RuntimeError, match="[Ii]nference tensor"):
        pf.state.n_ci.add_(1.0)
    copies = pf.state_dict()["tensors"]
    assert not any(t.is_inference() for t in copies.values())
    copies["n_ci"].add_(1.0)
    assert not torch.equal(copies["n_ci"], pf.state.n_ci)


@pytest.mark.parametrize("rejuvenate", [0, 1])
def test_inference_mode_changes_no_float(rejuvenate):
    # The same updates with and without the decorator: equal tensors and generator state.
    options = {"rejuvenate": rejuvenate, "rejuvenate_window": 3, "rejuvenate_every": 2}
    plain = ParticleFilter(model(), 50, seed=5, **options)
    fast = ParticleFilter(model(), 50, seed=5, **options)
    for observation in OBSERVATIONS * 3:
        ParticleFilter.update.__wrapped__(plain, observation)
        fast.update(observation)
    a, b = plain.state.tensors(), fast.state.tensors()
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    assert torch.equal(plain.generator.get_state(), fast.generator.get_state())
    assert fast.state.n_ci.is_inference() and not plain.state.n_ci.is_inference()


def test_defaults_and_refusals():
    pf = ParticleFilter(model())
    assert pf.num_particles == 1000  # the paper's R
    a, b = ParticleFilter(model(), 16), ParticleFilter(model(), 16, seed=0)
    for observation in OBSERVATIONS:
        a.update(observation)
        b.update(observation)
    assert torch.equal(a.state.concepts, b.state.concepts)  # the default seed is 0
    assert ParticleFilter(model(), 1).num_particles == 1
    assert ParticleFilter(model(), 4, ess_threshold=1.0).ess_threshold == 1.0
    assert ParticleFilter(model(), 4, ess_threshold=0.25).ess_threshold == 0.25
    for bad in (0, -3, 2.5, "10"):
        with pytest.raises(ValueError, match="num_particles must be a positive int"):
            ParticleFilter(model(), bad)
    for bad in (0.0, -0.5, 1.0001, 2.0):
        with pytest.raises(ValueError, match=r"ess_threshold must be in \(0, 1\] or None"):
            ParticleFilter(model(), 4, ess_threshold=bad)


def test_the_device_is_the_one_asked_for():
    pf = ParticleFilter(model(), 4, device="cpu")
    assert pf.device == torch.device("cpu")
    assert pf.generator.device == torch.device("cpu")
    assert pf.state.n_ci.device == torch.device("cpu")
    assert ParticleFilter(model(), 4).device == torch.device("cpu")


@pytest.mark.parametrize("rejuvenate", [0, 1])
def test_every_particle_at_zero_weight_is_an_error_that_changes_nothing(rejuvenate):
    """A point so far away that its density underflows under every slot (float32 at 1e30,
    float64 at 1e200), heard with a new word: the error names the observation, and the
    particles, the vocabulary, the observation log and the generator are as before."""
    for dtype, far in ((torch.float32, 1e30), (torch.float64, 1e200)):
        pf = ParticleFilter(model(), 4, dtype=dtype, seed=2, rejuvenate=rejuvenate)
        pf.update(OBSERVATIONS[0])
        before = pf.state_dict()
        with pytest.raises(ValueError, match=r"zero probability.*position=\[1e\+?\d+, -1e"):
            pf.update({"position": [far, -far], "words": ["brand_new"]})
        with pytest.raises(FloatingPointError):
            pf.update({"position": [far, -far], "words": ["brand_new"]})
        after = pf.state_dict()
        assert "brand_new" not in pf.model.component("words").words
        assert after["model"] == before["model"]
        assert torch.equal(after["generator"], before["generator"])
        for key, t in before["tensors"].items():
            assert torch.equal(after["tensors"][key], t), key
        if rejuvenate:
            assert len(pf.observation_log) == 1
        pf.update(OBSERVATIONS[1])  # and it learns on


def test_a_checkpoint_restores_the_config_and_the_dtype():
    pf = ParticleFilter(model(), 16, seed=1, ess_threshold=1.0)
    assert not pf.update(OBSERVATIONS[0]).resampled  # see above: the weights are kept
    state = pf.state_dict()
    assert state["config"]["num_particles"] == 16
    assert state["config"]["ess_threshold"] == 1.0
    other = ParticleFilter(model(), 16, seed=9, dtype=torch.float32)
    other.load_state_dict(state)
    np.testing.assert_allclose(other.weights().numpy(), pf.weights().numpy(), rtol=1e-6)
    assert other.state.log_weights.dtype == torch.float32
    assert other.state.n_ci.dtype == torch.float32
    assert other.state.concepts.dtype == torch.long  # integer tensors keep their dtype
    again = ParticleFilter(model(), 16, seed=9)
    again.load_state_dict(ParticleFilter(model(), 16).state_dict())
    np.testing.assert_allclose(again.weights().numpy(), 1 / 16)
    assert math.isclose(other.log_evidence, pf.log_evidence, rel_tol=1e-6)


# ---------------------------------------------------------------------- rejuvenation's checks
def test_the_paper_s_filter_never_rejuvenates():
    pf = ParticleFilter(model(), 8)
    assert all(pf.update(o).rejuvenated is False for o in OBSERVATIONS)


def test_rejuvenation_refuses_a_component_without_a_downdate():
    from spcoae_torch.models.base import Component

    class Frozen(BagOfWords):
        remove = Component.remove

    frozen = SpatialConceptModel(
        [GaussianPosition(), Frozen(0.3)], ConceptPrior(alpha=1.0, gamma=0.5, L=2, K=2)
    )
    with pytest.raises(ValueError, match=r"'words' \(Frozen\) has no remove\(\)"):
        ParticleFilter(frozen, 4, rejuvenate=1)


def test_a_rejuvenating_checkpoint_must_hold_its_observations():
    a = ParticleFilter(model(), 8, rejuvenate=1, rejuvenate_every=1)
    b = ParticleFilter(model(), 8, rejuvenate=1, rejuvenate_every=1)
    for observation in OBSERVATIONS:
        a.update(observation)
    for observation in OBSERVATIONS[:2]:
        b.update(observation)
    mixed = dict(a.state_dict())
    mixed["observations"] = b.state_dict()["observations"]  # two observations for four
    with pytest.raises(ValueError, match="^a rejuvenating filter's checkpoint needs its hist"):
        ParticleFilter(model(), 8, rejuvenate=1).load_state_dict(mixed)


def test_a_rejuvenating_checkpoint_restores_in_the_filter_s_dtype():
    a = ParticleFilter(model(), 8, rejuvenate=1, rejuvenate_every=1)
    for observation in OBSERVATIONS:
        a.update(observation)
    other = ParticleFilter(model(), 8, rejuvenate=1, dtype=torch.float32)
    other.load_state_dict(a.state_dict())
    floats = [t for t in other.observation_log.tensors().values() if torch.is_tensor(t)]
    floats = [t for t in floats if t.is_floating_point()]
    assert floats and all(t.dtype == torch.float32 for t in floats)


def interrupt(*args, **kwargs):
    raise KeyboardInterrupt


@pytest.mark.parametrize(
    "where",
    [
        "rejuvenate",  # inside the moves, the observation already logged for them
        "observed",  # the components' hooks, after the new particles were made
        "encode",  # the encoding, once the words have grown the vocabulary
    ],
)
def test_an_interrupted_update_changes_nothing(monkeypatch, where):
    """Ctrl-C anywhere inside an update: the filter is as it was (particles, vocabulary,
    lengths, observation log, generator), so its checkpoint loads and the run goes on."""
    pf = ParticleFilter(model(), 4, seed=2, rejuvenate=1, rejuvenate_every=1)
    pf.update(OBSERVATIONS[0])
    before = pf.state_dict()
    if where == "rejuvenate":
        monkeypatch.setattr(filter_module, "rejuvenate", interrupt)
    elif where == "observed":
        monkeypatch.setattr(pf.model.component("words"), "observed", interrupt)
    else:
        words = pf.model.component("words")
        grow = words.encode

        def grown_then_interrupted(*args, **kwargs):
            grow(*args, **kwargs)
            raise KeyboardInterrupt

        monkeypatch.setattr(words, "encode", grown_then_interrupted)
    with pytest.raises(KeyboardInterrupt):
        pf.update({"words": ["hall"], "position": [0.4, 0.1]})
    after = pf.state_dict()
    assert len(pf.observation_log) == pf.state.num_observations == 1
    assert after["model"] == before["model"] and "hall" not in pf.model.component("words").words
    assert torch.equal(after["generator"], before["generator"])
    assert after["tensors"].keys() == before["tensors"].keys()
    for key, t in before["tensors"].items():
        assert torch.equal(after["tensors"][key], t), key
    ParticleFilter(model(), 4, rejuvenate=1).load_state_dict(after)


def _damaged(state, key, value):
    state = copy.deepcopy(state)
    if value is None:
        del state["tensors"][key]
    else:
        state["tensors"][key] = value
    return state


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("n_ci", torch.zeros(8, 3, 3), r"n_ci is \(8, 3, 3\), expected \(8, 3, 4\)"),
        ("n_ci", torch.full((8, 3, 4), 0.5), "not whole numbers >= 0"),
        ("log_weights", torch.full((8,), float("nan")), r"log_weights must be \[8\], not NaN"),
        ("log_weights", torch.full((8,), -math.inf), "not all -inf"),
        ("stats.words.counts", torch.zeros(8, 3, 5), r"words.counts is \(8, 3, 5\), expected"),
        ("log_evidence", torch.tensor(float("inf")), "log_evidence is not finite"),
        ("stats.position.sum_x", None, r"statistics of 'position' are \['n', 'sum_xx'\]"),
        ("stats.position.sum_x", torch.zeros(8, 2), r"position.sum_x is \(8, 2\), expected"),
    ],
)
def test_a_checkpoint_whose_tensors_do_not_fit_is_refused_by_name(key, value, message):
    pf = ParticleFilter(model(), 8, seed=1)
    pf.update(OBSERVATIONS[0])
    state = pf.state_dict()
    other = ParticleFilter(model(), 8, seed=2)
    before = other.state_dict()
    with pytest.raises(ValueError, match=message):
        other.load_state_dict(_damaged(state, key, value))
    for name, t in other.state_dict()["tensors"].items():  # nothing was loaded
        assert torch.equal(t, before["tensors"][name]), name
