"""The IG planner's exact mode against tests/planners/independent_ig.py (numpy/scipy only).

The state is built by the project's filter, then exported to plain arrays (each particle's
assignment history, the weights, the observed positions and bags) and handed to the
independent reference, which recomputes the Student-t and word predictives and the IG of each
candidate from the paper's equations. tests/planners/planner_reference.py checks the planner's
tables against the project's own model terms; this checks the IG formulas themselves, and the
prior and predictives under them, against code that shares nothing with the project.

Two states: (L, K) = (2, 3) never resampled (unequal weights, so every ω, q and u is tested)
and (3, 2) resampled every step; m0 != 0 and a correlated V0. float64, rtol 1e-9.

The sampling modes too: every sampler (``component``, Algorithm 2's draws through
``Component.sample``; ``support``, the same law drawn from the finite support, which ``auto``
uses here; ``pooled``, J per distinct unit, shared) estimates an IG whose expectation given the
particles is the reference's exact value: over 16 seeds at J = 100 the mean must lie within 5
standard errors of it (t with 15 degrees of freedom, 90 values: a 5 is seen about once in 70
such tests; a sampler that drops particles or counts a block twice is off by many more).
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from independent_ig import Hyper, information_gain, log_joint_predictive

from spcoae_torch.engine import ParticleFilter
from spcoae_torch.engine.concept_prior import ConceptPrior
from spcoae_torch.engine.model import SpatialConceptModel
from spcoae_torch.models.bag_of_words import BagOfWords
from spcoae_torch.models.gaussian_position import GaussianPosition
from spcoae_torch.planners import make_planner
from spcoae_torch.planners.information_gain import SAMPLERS, InformationGain

FORMS = ["paper", "conditional", "bayes"]
VOCABULARY = ["kitchen", "bedroom", "toilet", "sofa"]
OBSERVATIONS = [
    {"position": [-1.0, 0.2], "words": ["kitchen"]},
    {"position": [1.2, 0.1], "words": ["bedroom", "sofa"]},
    {"position": [-0.8, 0.5], "words": ["kitchen"]},
    {"position": [1.0, -0.4], "words": ["toilet"]},
    {"position": [0.2, 1.3], "words": ["bedroom"]},
]
CANDIDATES = np.array([[-1.0, 0.1], [1.1, 0.0], [0.0, 1.0], [0.3, -1.2], [3.0, 3.0]])
H = dict(alpha=1.3, gamma=0.4, beta=0.2, m0=[0.5, -0.3], kappa0=0.2, V0=[[1.2, 0.3], [0.3, 0.9]])
NU0 = 4.5


def utilities_of(result) -> torch.Tensor:
    """The utilities ``[A]`` of ``Planner.score``: a tensor, or a result object holding them
    as ``.utilities`` (the planners' result type is being refactored)."""
    return getattr(result, "utilities", result)


def build(L: int, K: int) -> SpatialConceptModel:
    return SpatialConceptModel(
        [
            GaussianPosition(m0=H["m0"], kappa0=H["kappa0"], V0=H["V0"], nu0=NU0),
            BagOfWords(H["beta"], vocabulary=VOCABULARY, pseudo_length=1),
        ],
        ConceptPrior(alpha=H["alpha"], gamma=H["gamma"], L=L, K=K),
    )


STATES = {
    "L2-K3-weighted": dict(L=2, K=3, ess_threshold=1e-12),
    "L3-K2-resampled": dict(L=3, K=2, ess_threshold=None),
}


@pytest.fixture(scope="module", params=sorted(STATES))
def setting(request):
    spec = STATES[request.param]
    model = build(spec["L"], spec["K"])
    pf = ParticleFilter(
        model, 40, seed=11, dtype=torch.float64, ess_threshold=spec["ess_threshold"]
    )
    for observation in OBSERVATIONS:
        pf.update(observation)
    exported = dict(
        weights=pf.weights().numpy(),
        concepts=pf.state.concepts.numpy(),
        positions=pf.state.positions.numpy(),
        xs=np.array([o["position"] for o in OBSERVATIONS], dtype=float),
        bags=np.array([[o["words"].count(v) for v in VOCABULARY] for o in OBSERVATIONS], float),
    )
    hyper = Hyper(
        alpha=H["alpha"],
        gamma=H["gamma"],
        beta=H["beta"],
        m0=np.array(H["m0"]),
        kappa0=H["kappa0"],
        V0=np.array(H["V0"]),
        nu0=NU0,
        L=spec["L"],
        K=spec["K"],
    )
    return request.param, model, pf, exported, hyper


def test_the_state_is_what_it_should_test(setting):
    name, _, pf, exported, _ = setting
    distinct = set(map(tuple, np.c_[exported["concepts"], exported["positions"]]))
    assert len(distinct) > 3  # several different particles
    w = exported["weights"]
    if name == "L2-K3-weighted":
        assert w.max() / w.min() > 2  # the weights are far from uniform
    else:
        np.testing.assert_allclose(w, 1 / len(w))


@pytest.mark.parametrize("form", FORMS)
def test_exact_ig_equals_the_independent_reference(setting, form):
    _, model, pf, e, hyper = setting
    planner = make_planner("ig", form=form, mode="exact", normalise=True)
    result = planner.score(
        model, pf.state, {"position": torch.as_tensor(CANDIDATES)}, weights=pf.weights()
    )
    expected = information_gain(
        e["weights"], e["concepts"], e["positions"], e["xs"], e["bags"], CANDIDATES, hyper, form
    )
    np.testing.assert_allclose(utilities_of(result).numpy(), expected, rtol=1e-9, atol=1e-12)


def test_the_paper_s_scale_is_the_sum_over_j(setting):
    """``normalise=False`` (the paper's Σ_j) is J times the per-pseudo-observation value."""
    _, model, pf, e, hyper = setting
    planner = make_planner("ig", form="paper", mode="exact", num_pseudo=7)
    result = planner.score(
        model, pf.state, {"position": torch.as_tensor(CANDIDATES)}, weights=pf.weights()
    )
    expected = information_gain(
        e["weights"], e["concepts"], e["positions"], e["xs"], e["bags"], CANDIDATES, hyper, "paper"
    )
    np.testing.assert_allclose(utilities_of(result).numpy(), 7 * expected, rtol=1e-9, atol=1e-12)


def test_reference_joint_predictive_is_the_model_s_sum_over_c_and_i(setting):
    """Localises a failure above: the reference's p(x_a, s | Z^r) against the model's terms of
    Eq. qn summed over (C, i) (the planners' input)."""
    _, model, pf, e, hyper = setting
    x = torch.as_tensor(CANDIDATES[2])
    eye = torch.eye(len(VOCABULARY), dtype=torch.float64)
    for s in range(len(VOCABULARY)):
        terms = model.log_joint(
            pf.state.n_ci, pf.state.stats, {"position": x.unsqueeze(0), "words": eye[s : s + 1]}
        )
        ours = torch.logsumexp(terms.flatten(-2), -1).numpy()
        for r in range(0, pf.num_particles, 7):
            expected = log_joint_predictive(
                e["concepts"][r], e["positions"][r], e["xs"], e["bags"], CANDIDATES[2], hyper
            )[s]
            assert ours[r] == pytest.approx(expected, rel=1e-10)


def test_reference_matches_its_kl_identities(setting):
    """A check of the reference itself: ``conditional`` is Σ_r ω_r KL(p_r || p̄_ω) and
    ``bayes`` is Σ_r q_r KL(p_r || p̄_q) + KL(q || ω) (planners/information_gain.py)."""
    _, _, _, e, hyper = setting
    w = e["weights"] / e["weights"].sum()
    args = (e["weights"], e["concepts"], e["positions"], e["xs"], e["bags"])
    for a, candidate in enumerate(CANDIDATES):
        log_joint = np.array(
            [
                log_joint_predictive(
                    e["concepts"][r], e["positions"][r], e["xs"], e["bags"], candidate, hyper
                )
                for r in range(len(w))
            ]
        )
        px = np.exp(log_joint).sum(1)
        p = np.exp(log_joint) / px[:, None]  # p_r(s) = p(s | x_a, Z^r)
        q = w * px / (w * px).sum()

        def kl(a_, b_):
            return float((a_ * np.log(a_ / b_)).sum())

        mixed_w, mixed_q = w @ p, q @ p
        conditional = sum(w[r] * kl(p[r], mixed_w) for r in range(len(w)))
        bayes = sum(q[r] * kl(p[r], mixed_q) for r in range(len(w))) + kl(q, w)
        ig = {f: information_gain(*args, CANDIDATES[a : a + 1], hyper, f)[0] for f in FORMS}
        assert ig["conditional"] == pytest.approx(conditional, rel=1e-9, abs=1e-12)
        assert ig["bayes"] == pytest.approx(bayes, rel=1e-9, abs=1e-12)


SEEDS = range(16)
J = 100


@pytest.mark.parametrize("sampler", ["component", "support", "pooled"])
@pytest.mark.parametrize("form", ["paper", "conditional", "bayes"])
def test_sampling_estimates_centre_on_the_independent_exact_value(setting, sampler, form):
    _, model, pf, e, hyper = setting
    expected = information_gain(
        e["weights"], e["concepts"], e["positions"], e["xs"], e["bags"], CANDIDATES, hyper, form
    )
    planner = make_planner("ig", form=form, num_pseudo=J, sampler=sampler, normalise=True)
    estimates = []
    for seed in SEEDS:
        result = planner.score(
            model,
            pf.state,
            {"position": torch.as_tensor(CANDIDATES)},
            weights=pf.weights(),
            generator=torch.Generator().manual_seed(seed),
        )
        estimates.append(utilities_of(result).numpy())
    estimates = np.array(estimates)
    mean = estimates.mean(0)
    se = estimates.std(0, ddof=1) / np.sqrt(len(SEEDS)) + 1e-6
    z = (mean - expected) / se
    assert (np.abs(z) < 5).all(), f"{sampler} {form}: {mean} vs {expected}, z {z}"
    assert (np.abs(mean - expected) < 0.05 + 0.05 * np.abs(expected)).all()


def test_options_refuse_a_bad_number_of_pseudo_observations():
    assert make_planner("ig", num_pseudo=1).num_pseudo == 1
    for bad in (0, -1, True, 2.0, "3"):
        with pytest.raises(ValueError, match=r"num_pseudo \(J\) must be an int >= 1"):
            make_planner("ig", num_pseudo=bad)
        with pytest.raises(ValueError, match=r"num_pseudo \(J\) must be an int >= 1"):
            InformationGain(num_pseudo=bad)


def test_the_support_sampler_names_the_sample_mode_without_a_support(setting):
    _, model, pf, _, _ = setting
    words = model.component("words")
    length = words.pseudo_length
    words.pseudo_length = "observed"  # no finite support now
    try:
        planner = make_planner("ig", sampler="support")
        with pytest.raises(ValueError, match="sample mode needs a finite support"):
            planner.score(
                model,
                pf.state,
                {"position": torch.as_tensor(CANDIDATES)},
                generator=torch.Generator().manual_seed(0),
            )
    finally:
        words.pseudo_length = length


def test_samplers_are_named_by_their_class():
    for sampler in SAMPLERS.values():
        assert repr(sampler()) == f"{sampler.__name__}()"


def score_exact(setting, **options):
    _, model, pf, _, _ = setting
    planner = InformationGain("paper", mode="exact", normalise=True, **options)
    return planner.score(
        model, pf.state, {"position": torch.as_tensor(CANDIDATES)}, weights=pf.weights()
    )


def test_the_information_gain_is_reported_with_the_utilities(setting):
    result = score_exact(setting)
    if hasattr(result, "information_gain"):
        torch.testing.assert_close(result.information_gain, utilities_of(result))


@pytest.mark.parametrize("max_elements", [1, 3, 40, 500])
def test_any_memory_bound_gives_the_same_exact_value(setting, max_elements):
    expected = utilities_of(score_exact(setting))
    got = utilities_of(score_exact(setting, max_elements=max_elements))
    torch.testing.assert_close(got, expected, rtol=1e-12, atol=1e-14)


def test_defaults_and_refusals_of_the_planner():
    planner = InformationGain()
    assert planner.num_pseudo == 10 and planner.max_support == 4096  # the paper's J
    assert InformationGain(max_support=1, max_elements=1).max_elements == 1
    for key in ("max_support", "max_elements"):
        for bad in (0, -2, 1.5, "8"):
            with pytest.raises(ValueError, match=f"^{key} must be an int >= 1, got"):
                InformationGain(**{key: bad})
    with pytest.raises(
        ValueError,
        match=r"^sampler must be one of \('auto', 'component', 'support', 'pooled'\), got 'x'",
    ):
        InformationGain(sampler="x")


def test_missing_supports_and_generators_are_named(setting):
    _, model, pf, _, _ = setting
    candidates = {"position": torch.as_tensor(CANDIDATES)}
    with pytest.raises(ValueError, match="^sampling IG draws random numbers"):
        InformationGain().score(model, pf.state, candidates)
    words = model.component("words")
    length = words.pseudo_length
    words.pseudo_length = "observed"
    try:
        with pytest.raises(
            ValueError,
            match=r"^exact mode needs a finite support of at most 4096 values for the sampled "
            r"modalities \['words'\] \(see each component's enumerate_support; a bag of words "
            r"has one for one-word pseudo-utterances\)$",
        ):
            InformationGain(mode="exact").score(model, pf.state, candidates)
    finally:
        words.pseudo_length = length


@pytest.fixture(scope="module")
def given_word(setting):
    """One word per candidate, and the reference's ``log p(x_a, s_a | Z^r)`` ``[A, R]``."""
    _, _, _, e, hyper = setting
    said = np.arange(len(CANDIDATES)) % len(VOCABULARY)
    log_f = [
        [
            log_joint_predictive(c, i, e["xs"], e["bags"], candidate, hyper)[s]
            for c, i in zip(e["concepts"], e["positions"], strict=True)
        ]
        for candidate, s in zip(CANDIDATES, said, strict=True)
    ]
    return said, np.array(log_f)


@pytest.mark.parametrize("form", FORMS)
def test_with_every_modality_given_nothing_is_drawn(setting, given_word, form):
    """Candidates that give the word too leave nothing to sample: ``f_r = p(x_a, s_a | Z^r)``
    (1 in ``conditional``), so every sampler and the exact mode give ``Σ_r v_r log [f_r /
    Σ_r' ω_r' f_r']`` (0 in ``conditional``), whatever the seed."""
    _, model, pf, e, _ = setting
    said, log_f = given_word
    log_w = np.log(e["weights"] / e["weights"].sum())
    log_den = np.logaddexp.reduce(log_w + log_f, axis=1, keepdims=True)  # [A, 1]
    v = np.exp(log_w) if form == "paper" else np.exp(log_w + log_f - log_den)
    expected = 0 * log_den[:, 0] if form == "conditional" else (v * (log_f - log_den)).sum(1)
    given = {
        "position": torch.as_tensor(CANDIDATES),
        "words": torch.eye(len(VOCABULARY), dtype=torch.float64)[said],
    }
    for sampler, mode in [*((name, "sample") for name in SAMPLERS), ("auto", "exact")]:
        planner = InformationGain(form, 3, mode=mode, sampler=sampler, normalise=True)
        result = planner.score(
            model, pf.state, given, weights=pf.weights(), generator=torch.Generator()
        )
        np.testing.assert_allclose(utilities_of(result).numpy(), expected, rtol=1e-9, atol=1e-12)
