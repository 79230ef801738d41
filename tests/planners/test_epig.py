"""EPIG (planners/epig.py) against tests/planners/independent_epig.py (numpy/scipy only).

The state is built by the project's filter and exported to plain arrays (each particle's
assignment history, the weights, the observations); the reference enumerates every particle's
joint predictive p_r(s_a) p_r(s_t | s_a) by appending the observation to each cell of a copy
of the history and recomputing the target's predictive from scratch. Exact mode: rtol 1e-9,
float64, ``prune=0``. Two states: (L, K) = (2, 3) never resampled (unequal weights) and
(3, 2) resampled every step; m0 != 0 and a correlated V0, as in test_independent_ig.py.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from independent_epig import Hyper, epig, mutual_information

from spcoae_torch.engine import ParticleFilter
from spcoae_torch.engine.concept_prior import ConceptPrior
from spcoae_torch.engine.model import SpatialConceptModel
from spcoae_torch.engine.particles import ParticleState
from spcoae_torch.experiments.methods import parse_method
from spcoae_torch.models.bag_of_words import BagOfWords
from spcoae_torch.models.base import first_rows
from spcoae_torch.models.gaussian_position import GaussianPosition
from spcoae_torch.planners import make_planner
from spcoae_torch.planners.distinct import distinct_particles
from spcoae_torch.planners.epig import ExpectedPredictiveInformationGain

VOCABULARY = ["kitchen", "bedroom", "toilet"]
OBSERVATIONS = [
    {"position": [-1.0, 0.2], "words": ["kitchen"]},
    {"position": [1.2, 0.1], "words": ["bedroom"]},
    {"position": [-0.8, 0.5], "words": ["kitchen"]},
    {"position": [1.0, -0.4], "words": ["toilet"]},
]
CANDIDATES = np.array([[-1.0, 0.1], [1.1, 0.0], [0.0, 1.0], [2.5, 2.5]])
H = dict(alpha=1.3, gamma=0.4, beta=0.2, m0=[0.5, -0.3], kappa0=0.2, V0=[[1.2, 0.3], [0.3, 0.9]])
NU0 = 4.5
STATES = {
    "L2-K3-weighted": dict(L=2, K=3, ess_threshold=1e-12),
    "L3-K2-resampled": dict(L=3, K=2, ess_threshold=None),
}


def build(L: int, K: int, pseudo_length: int | str = 1) -> SpatialConceptModel:
    return SpatialConceptModel(
        [
            GaussianPosition(m0=H["m0"], kappa0=H["kappa0"], V0=H["V0"], nu0=NU0),
            BagOfWords(H["beta"], vocabulary=VOCABULARY, pseudo_length=pseudo_length),
        ],
        ConceptPrior(alpha=H["alpha"], gamma=H["gamma"], L=L, K=K),
    )


def hyper(L: int, K: int) -> Hyper:
    return Hyper(
        alpha=H["alpha"], gamma=H["gamma"], beta=H["beta"], m0=np.array(H["m0"]),
        kappa0=H["kappa0"], V0=np.array(H["V0"]), nu0=NU0, L=L, K=K,
    )  # fmt: skip


def exported(pf: ParticleFilter, observations=OBSERVATIONS) -> dict:
    return dict(
        weights=pf.weights().numpy(),
        concepts=pf.state.concepts.numpy(),
        positions=pf.state.positions.numpy(),
        xs=np.array([o["position"] for o in observations], dtype=float),
        bags=np.array([[o["words"].count(v) for v in VOCABULARY] for o in observations], float),
    )


@pytest.fixture(scope="module", params=sorted(STATES))
def setting(request):
    spec = STATES[request.param]
    model = build(spec["L"], spec["K"])
    pf = ParticleFilter(model, 12, seed=3, dtype=torch.float64, ess_threshold=spec["ess_threshold"])
    for observation in OBSERVATIONS:
        pf.update(observation)
    return request.param, model, pf, exported(pf), hyper(spec["L"], spec["K"])


def score(planner, model, pf, **kwargs):
    return planner.score(
        model, pf.state, {"position": torch.as_tensor(CANDIDATES)}, weights=pf.weights(), **kwargs
    )


def test_the_state_is_what_it_should_test(setting):
    name, _, pf, e, _ = setting
    distinct = set(map(tuple, np.c_[e["concepts"], e["positions"]]))
    assert len(distinct) > 2
    if name == "L2-K3-weighted":
        assert e["weights"].max() / e["weights"].min() > 2


def test_exact_epig_equals_the_independent_reference(setting):
    _, model, pf, e, h = setting
    result = score(ExpectedPredictiveInformationGain("exact", targets="all", prune=0.0), model, pf)
    expected = epig(**e, candidates=CANDIDATES, targets=CANDIDATES, h=h)
    np.testing.assert_allclose(result.utilities.numpy(), expected, rtol=1e-9)
    np.testing.assert_array_equal(result.utilities.numpy(), result.information_gain.numpy())
    assert (expected > 1e-4).all()  # every value is away from 0


def test_the_reference_is_a_mutual_information():
    """The reference's own sanity: independent answers give 0, a copied answer its entropy."""
    p = np.array([0.2, 0.3, 0.5])
    assert mutual_information(np.outer(p, p)) == pytest.approx(0.0, abs=1e-15)
    assert mutual_information(np.diag(p)) == pytest.approx(-(p * np.log(p)).sum(), rel=1e-12)


def test_user_given_targets_and_unvisited_targets(setting):
    """``targets`` as a mapping scores against those points; ``"unvisited"`` against the
    candidates not visited (``visited`` passed to ``score``)."""
    _, model, pf, e, h = setting
    points = np.array([[0.5, 0.5], [-2.0, 1.0]])
    given = ExpectedPredictiveInformationGain(
        "exact", targets={"position": torch.as_tensor(points)}, prune=0.0
    )
    expected = epig(**e, candidates=CANDIDATES, targets=points, h=h)
    np.testing.assert_allclose(score(given, model, pf).utilities.numpy(), expected, rtol=1e-9)
    visited = torch.tensor([True, False, True, False])
    unvisited = ExpectedPredictiveInformationGain("exact", prune=0.0)
    expected = epig(**e, candidates=CANDIDATES, targets=CANDIDATES[[1, 3]], h=h)
    result = score(unvisited, model, pf, visited=visited).utilities.numpy()
    np.testing.assert_allclose(result, expected, rtol=1e-9)


def sampled_against_exact(model, pf, seeds: int = 16, J: int = 1000):
    """The sample mode's utilities over ``seeds`` seeds at ``J`` (every candidate a target, no
    pruning) and the z-score of their mean against the exact mode's: ``([seeds, A], [A])``."""
    exact = score(ExpectedPredictiveInformationGain("exact", targets="all", prune=0.0), model, pf)
    sampler = ExpectedPredictiveInformationGain("sample", J, targets="all", prune=0.0)
    runs = torch.stack(
        [
            score(sampler, model, pf, generator=torch.Generator().manual_seed(seed)).utilities
            for seed in range(seeds)
        ]
    )
    return runs, (runs.mean(0) - exact.utilities) / (runs.std(0) / seeds**0.5)


def test_sampled_epig_is_centred_on_the_exact_value(setting):
    """Sample mode (J draws of (S_a, t, S_t) per own unit, exact mixtures) over 16 seeds at
    J = 1000: the mean within 4 standard errors of the exact value at every candidate (|z| <=
    1.3 when written). The standard error is a few % of the value: counting the own unit
    among the target's other units reads |z| = 4.3 to 12 (the per-particle draws of before
    at J = 100 had let it pass, |z| <= 3)."""
    _, model, pf, _, _ = setting
    runs, z = sampled_against_exact(model, pf)
    assert bool((z.abs() < 4).all()), z
    assert bool((runs.std(0) > 0).all())  # it does draw


def test_pruning_leaves_something_out_and_moves_the_value_by_under_ten_percent(setting):
    _, model, pf, _, _ = setting
    full = score(ExpectedPredictiveInformationGain("exact", prune=0.0), model, pf).utilities
    pruned = score(ExpectedPredictiveInformationGain("exact", prune=1e-3), model, pf).utilities
    assert not torch.equal(full, pruned)  # something was left out
    np.testing.assert_allclose(pruned.numpy(), full.numpy(), rtol=0.1)


def test_the_main_effect_two_candidates_of_one_unvisited_room():
    """Every particle alike (one observed room): the IG's between-particle mutual information
    (``conditional``) is 0 everywhere, while EPIG of a candidate of an unvisited room about
    the other candidate of that room is positive: within the particle both answers come from
    the one new concept, so one tells the other. The reference agrees."""
    model = build(3, 3)
    pf = ParticleFilter(model, 1, seed=0, dtype=torch.float64)
    seen = [{"position": [-1.0, 0.0], "words": ["kitchen"]}] * 2
    for observation in seen:
        pf.update(observation)
    room = np.array([[3.0, 3.0], [3.3, 3.1]])
    ig = make_planner("ig", form="conditional", mode="exact", normalise=True)
    between = ig.score(model, pf.state, {"position": torch.as_tensor(room)}).utilities
    np.testing.assert_allclose(between.numpy(), 0.0, atol=1e-12)
    planner = ExpectedPredictiveInformationGain("exact", targets="all", prune=0.0)
    within = planner.score(model, pf.state, {"position": torch.as_tensor(room)}).utilities
    expected = epig(**exported(pf, seen), candidates=room, targets=room, h=hyper(3, 3))
    np.testing.assert_allclose(within.numpy(), expected, rtol=1e-9)
    assert bool((within > 0.05).all()), within


def test_refusals_name_the_problem():
    with pytest.raises(ValueError, match="mode must be one of"):
        ExpectedPredictiveInformationGain("exactly")
    with pytest.raises(ValueError, match="num_pseudo"):
        ExpectedPredictiveInformationGain("sample", 0)
    with pytest.raises(ValueError, match="targets must be one of"):
        ExpectedPredictiveInformationGain(targets="visited")
    with pytest.raises(ValueError, match="max_targets"):
        ExpectedPredictiveInformationGain(max_targets=0)
    with pytest.raises(ValueError, match="prune"):
        ExpectedPredictiveInformationGain(prune=float("nan"))
    with pytest.raises(ValueError, match="does not take"):
        make_planner("epig", form="paper")
    model = build(2, 2)
    pf = ParticleFilter(model, 4, seed=0, dtype=torch.float64)
    pf.update(OBSERVATIONS[0])
    xy = {"position": torch.as_tensor(CANDIDATES)}
    bad = ExpectedPredictiveInformationGain(targets={"position": torch.zeros(2, 3)})
    with pytest.raises(ValueError, match=r"targets\['position'\] must be \[T, 2\]"):
        bad.score(model, pf.state, xy)
    nan = ExpectedPredictiveInformationGain(targets={"position": torch.full((2, 2), torch.nan)})
    with pytest.raises(ValueError, match="non-finite"):
        nan.score(model, pf.state, xy)
    with pytest.raises(ValueError, match="visited must be a bool tensor"):
        ExpectedPredictiveInformationGain().score(model, pf.state, xy, visited=torch.zeros(4))
    with pytest.raises(ValueError, match="draws random numbers"):
        ExpectedPredictiveInformationGain("sample").score(model, pf.state, xy)
    multiword = build(2, 2, pseudo_length=2)
    pf = ParticleFilter(multiword, 4, seed=0, dtype=torch.float64)
    pf.update(OBSERVATIONS[0])
    with pytest.raises(ValueError, match="exact mode needs a finite support"):
        ExpectedPredictiveInformationGain("exact").score(multiword, pf.state, xy)


def test_multiword_sentences_take_the_sample_mode():
    """Two-word pseudo-utterances (no finite support): ``auto`` samples, the utilities are
    finite and the same for the same seed."""
    model = build(2, 2, pseudo_length=2)
    pf = ParticleFilter(model, 8, seed=0, dtype=torch.float64)
    for observation in OBSERVATIONS:
        pf.update(observation)
    planner = ExpectedPredictiveInformationGain(num_pseudo=20)
    xy = {"position": torch.as_tensor(CANDIDATES)}
    first = planner.score(model, pf.state, xy, generator=torch.Generator().manual_seed(1))
    again = planner.score(model, pf.state, xy, generator=torch.Generator().manual_seed(1))
    assert bool(torch.isfinite(first.utilities).all())
    assert torch.equal(first.utilities, again.utilities)


def relabelled(model, state, concepts, positions):
    """``state`` with its concepts and position distributions renamed by the permutations
    ``concepts [L]``, ``positions [K]`` (every statistic's slot dim permuted)."""
    n_ci = state.n_ci[:, concepts][:, :, positions]
    stats = {
        c.name: {
            key: t[:, concepts if c.attach == "C" else positions]
            for key, t in state.stats[c.name].items()
        }
        for c in model.components
    }
    return dataclasses.replace(state, n_ci=n_ci, stats=stats)


def test_relabelled_particles_are_merged_and_score_alike(setting):
    """Particles that are others with their labels permuted merge into them
    (``distinct_particles``), and EPIG is the same to rounding."""
    _, model, pf, _, _ = setting
    L, K = model.L, model.K
    shuffled = relabelled(model, pf.state, torch.arange(L).flip(0), torch.roll(torch.arange(K), 1))
    w = pf.weights()
    one = distinct_particles(model, pf.state, w).state
    both = ParticleState(
        n_ci=torch.cat([pf.state.n_ci, shuffled.n_ci]),
        stats={
            name: {key: torch.cat([t, shuffled.stats[name][key]]) for key, t in s.items()}
            for name, s in pf.state.stats.items()
        },
        log_weights=torch.cat([pf.state.log_weights, pf.state.log_weights]),
        log_evidence=pf.state.log_evidence,
    )
    merged = distinct_particles(model, both, torch.cat([w, w]) / 2)
    assert merged.state.num_particles == one.num_particles
    assert int(merged.copies.sum()) == 2 * pf.state.num_particles
    np.testing.assert_allclose(merged.weights.sum().item(), 1.0, rtol=1e-12)
    planner = ExpectedPredictiveInformationGain("exact", targets="all", prune=0.0)
    xy = {"position": torch.as_tensor(CANDIDATES)}
    alone = planner.score(model, pf.state, xy, weights=w).utilities
    mixed = planner.score(model, shuffled, xy, weights=w).utilities
    np.testing.assert_allclose(mixed.numpy(), alone.numpy(), rtol=1e-10)


def test_the_method_specs_and_the_planner_configuration():
    """``epig-cost@eta=…@max_targets=…`` in ``spcoae exp1 --methods``, ``farthest`` with no
    options; the run configuration builds the planners they name."""
    method = parse_method("epig-cost@eta=0.001@max_targets=8@mode=sample")
    values = method.run_config(pseudo=5).planner.values()
    assert values["epig_eta"] == 0.001 and values["max_targets"] == 8
    assert values["epig_mode"] == "sample" and values["num_pseudo"] == 5
    planner = make_planner("epig-cost", **values)
    assert planner.eta == 0.001 and planner.planner.mode == "sample"
    assert planner.planner.max_targets == 8 and planner.planner.num_pseudo == 5
    assert parse_method("farthest").run_config().planner.values() == {}
    with pytest.raises(ValueError, match="eta must be a finite number"):
        make_planner("epig-cost", epig_eta=-1.0)


@pytest.mark.parametrize("max_elements", [1, 500])
def test_any_memory_bound_gives_the_same_value(setting, max_elements):
    """Chunks of one candidate (``max_elements=1``) or a few give the unchunked value."""
    _, model, pf, _, _ = setting
    full = score(ExpectedPredictiveInformationGain("exact", prune=0.0), model, pf).utilities
    small = ExpectedPredictiveInformationGain("exact", prune=0.0, max_elements=max_elements)
    np.testing.assert_allclose(score(small, model, pf).utilities.numpy(), full.numpy(), rtol=1e-12)


def test_nothing_to_hear_scores_zero():
    """No word known yet (an empty vocabulary, the first step of a run): EPIG is 0."""
    model = SpatialConceptModel(
        [GaussianPosition(m0=H["m0"], kappa0=H["kappa0"], V0=H["V0"], nu0=NU0), BagOfWords(0.1)],
        ConceptPrior(alpha=H["alpha"], gamma=H["gamma"], L=2, K=2),
    )
    pf = ParticleFilter(model, 4, seed=0, dtype=torch.float64)
    result = ExpectedPredictiveInformationGain().score(
        model, pf.state, {"position": torch.as_tensor(CANDIDATES)}
    )
    assert torch.equal(result.utilities, torch.zeros(len(CANDIDATES), dtype=torch.float64))


@pytest.mark.parametrize("eta", [True, "0.1", -1.0, float("nan"), float("inf")])
def test_epig_cost_refuses_an_eta_the_other_cost_planners_refuse(eta):
    for name, key in (("epig-cost", "epig_eta"), ("ig-cost", "eta")):
        with pytest.raises(ValueError, match=f"{key} must be a finite number >= 0"):
            make_planner(name, **{key: eta})


@pytest.mark.parametrize("attach", ["C", "i"])
def test_the_own_unit_sums_equal_the_softmax_and_fall_back_where_digits_go(attach):
    """``EPIGProblem._own_unit_sums`` sums the units once per (candidate, particle, column)
    key, from the columns' linear tables (``ColumnSums``), sums the triples per group, and
    the own unit is taken out per group: ``S_Q − S_star p(v | u*)`` and ``S_own`` equal the
    group sums of ``μ Σ_{m ≠ m*} π'[m] p(v | m)`` and ``μ π'[m*]`` from the softmax of each
    triple's ``G`` (nothing subtracted, the log tables), with the words on ``C`` or on ``i``,
    for groups of one triple each and for groups of several; and where
    the own unit held nearly all the weight before the update and little after (its column's
    tables raised by 40 nats at the own unit: taking it out of the sum would lose every digit)
    it falls back to that softmax, as where the own unit's weight after the update is beyond
    ``exp`` against the others (its pair's tables raised by 800 nats), each at every target
    and at one target only (a triple falls back when any target needs it). The triples of a
    key share its sums; one key holds triples of several own units."""
    from spcoae_torch.planners.base import ScoringInputs
    from spcoae_torch.planners.epig import ColumnSums, EPIGProblem

    words = BagOfWords(H["beta"], vocabulary=VOCABULARY, attach=attach)
    position = GaussianPosition(m0=H["m0"], kappa0=H["kappa0"], V0=H["V0"], nu0=NU0)
    model = SpatialConceptModel([position, words], ConceptPrior(alpha=1.3, gamma=0.4, L=3, K=4))
    pf = ParticleFilter(model, 30, seed=1, dtype=torch.float64)
    for observation in OBSERVATIONS:
        pf.update(observation)
    candidates = {"position": torch.as_tensor(CANDIDATES)}
    planner = ExpectedPredictiveInformationGain("exact", targets="all", prune=0.0)
    inputs = ScoringInputs(model, pf.state, candidates, pf.weights(), None, None)
    problem = EPIGProblem(inputs, planner.target_values(inputs), planner)
    values, V = problem.tables.support(planner.max_support)
    lik = problem.tables.unit_log_likelihood(values, V).exp().T  # p(v | u): [U, V]
    (chunk,) = problem.chunks()
    t = problem.triples(*chunk)
    N, T = t.key.shape[0], t.delta.shape[1]
    mass = torch.rand(N, generator=torch.Generator().manual_seed(0), dtype=torch.float64)

    def reference(t):
        pi = torch.softmax(t.logits(torch.arange(N)), -1)
        own = pi.gather(-1, t.m[:, None, None].expand(-1, T, 1))[..., 0]
        others = pi.scatter(-1, t.m[:, None, None].expand(-1, T, 1), 0.0)
        return torch.bmm(others, lik[t.units]) * mass[:, None, None], own * mass[:, None]

    u_star = t.units.gather(1, t.m[:, None])[:, 0]
    assert t.key.max() + 1 < N  # triples share keys: the sums per key are shared
    first = first_rows(t.key)  # one triple per key: its own unit 40 nats above the others
    column, unit = t.column[t.key[first]], t.m[first]
    cases = [t]
    for targets in (slice(None), slice(0, 1)):  # every target, the first only
        rest, col = t.rest.clone(), t.col.clone()
        rest[column, targets, unit] += 40.0
        col[column, targets, unit] += 40.0
        cases.append(dataclasses.replace(t, rest=rest, col=col))
        raised = torch.zeros_like(t.pair_row)
        raised[t.pair[first], targets] = 800.0
        cases.append(
            dataclasses.replace(t, pair_row=t.pair_row + raised, pair_star=t.pair_star + raised)
        )
    by_unit = t.a * problem.tables.U + u_star  # the exact mode's groups, several triples each
    assert torch.unique(by_unit).numel() < N
    for case in cases:
        sums = ColumnSums.of(case.rest, case.col, problem.column_units, lik)
        q_ref, own_ref = reference(case)
        pair_exps = EPIGProblem._pair_exps(sums, case.pair_row, case.pair_star, problem.pair_column)
        for group, groups in ((torch.arange(N), N), (by_unit, int(by_unit.max()) + 1)):
            S_Q, S_star, S_own = EPIGProblem._own_unit_sums(
                case, sums, pair_exps, lik, u_star, mass, group, groups
            )
            own_unit = torch.zeros(groups, dtype=torch.long).index_copy_(0, group, u_star)
            q = S_Q - S_star[:, :, None] * lik[own_unit][:, None, :]
            expected = torch.zeros_like(S_Q).index_add_(0, group, q_ref)
            # rounding of about ε per unit of mass summed: 1e-14 times a group's mass
            atol = 1e-14 * float(mass.new_zeros(groups).index_add_(0, group, mass).max())
            torch.testing.assert_close(q, expected, rtol=0, atol=atol)
            expected = torch.zeros_like(S_own).index_add_(0, group, own_ref)
            torch.testing.assert_close(S_own, expected, rtol=0, atol=atol)


def test_float32_scores_the_float64_state_alike(setting):
    """EPIG in float32 (the default on CUDA) takes the same state as float64 and agrees to
    1e-4 relative; its structure checks once refused every float32 state (a float64
    tolerance on float32 log-probabilities)."""
    _, model, pf, _, _ = setting
    state = pf.state

    def single(t):
        return t.float() if t.is_floating_point() else t

    narrow = dataclasses.replace(
        state,
        n_ci=single(state.n_ci),
        stats={name: {k: single(v) for k, v in s.items()} for name, s in state.stats.items()},
        log_weights=single(state.log_weights),
    )
    planner = ExpectedPredictiveInformationGain("exact")
    candidates = torch.as_tensor(CANDIDATES)
    wide = planner.score(model, state, {"position": candidates}, weights=pf.weights())
    got = planner.score(
        model, narrow, {"position": candidates.float()}, weights=pf.weights().float()
    )
    assert got.utilities.dtype == torch.float32
    np.testing.assert_allclose(got.utilities.double(), wide.utilities, rtol=1e-4)


def test_sampled_epig_with_two_sampled_modalities_is_centred_on_the_exact_value():
    """Two bags of words on C (the distinct units are then pairs of the two components' slots,
    ``tables.unit_slot``): the sample mode's mean over 16 seeds at J = 1000 within 4 standard
    errors of the exact mode (which sums over the 3 x 2 joint support). Drawing a unit's
    answers from the unit's own index instead of each component's slot fails it (here by an
    IndexError; on a state with fewer units than slots the review saw |z| = 3 to 11)."""
    model = SpatialConceptModel(
        [
            GaussianPosition(m0=H["m0"], kappa0=H["kappa0"], V0=H["V0"], nu0=NU0),
            BagOfWords(H["beta"], vocabulary=VOCABULARY),
            BagOfWords(0.5, vocabulary=["x", "y"], name="tone"),
        ],
        ConceptPrior(alpha=H["alpha"], gamma=H["gamma"], L=2, K=3),
    )
    pf = ParticleFilter(model, 12, seed=3, dtype=torch.float64, ess_threshold=1e-12)
    for observation, tone in zip(OBSERVATIONS, ["x", "y", "y", "x"], strict=True):
        pf.update({**observation, "tone": [tone]})
    _, z = sampled_against_exact(model, pf)
    assert bool((z.abs() < 4).all()), z


def test_the_leave_one_out_log_sums_equal_logsumexp_where_terms_underflow():
    """``EPIGProblem._leave_one_out`` (in linear space, one product with ``1 − I``) equals
    ``logsumexp`` over every other entry of the row: rows with ``-inf`` entries, a row with one
    finite entry (``-inf`` left at it), a row of ``-inf``, a row whose maximum is 900 nats
    above the rest (every other term underflows against it) and one whose other terms are
    740 nats below it (subnormal: digits lost), both redone by ``logsumexp``; in float64 and
    float32."""
    from spcoae_torch.planners.epig import EPIGProblem

    generator = torch.Generator().manual_seed(0)
    lam = 30 * torch.randn(7, 3, 6, dtype=torch.float64, generator=generator)
    lam[0, 0, :4] = -torch.inf
    lam[1, 1] = -torch.inf
    lam[2, 2] = -torch.inf
    lam[2, 2, 3] = 4.0
    lam[3, 0, 2] = 900.0
    inf = torch.inf
    lam[4, 0] = torch.tensor([0.0, -740.0, -740.3, -741.0, -inf, -742.0])
    off = torch.zeros(6, 6, dtype=torch.float64).fill_diagonal_(-inf)
    expected = torch.logsumexp(lam.unsqueeze(-2) + off, -1)
    got = EPIGProblem._leave_one_out(lam)
    assert torch.isfinite(got[3, 0]).all() and got[3, 0, 2] < 200  # the underflowed entry
    torch.testing.assert_close(got, expected, rtol=1e-13, atol=0)
    narrow = lam.float()
    narrow[4, 0] = torch.tensor([0.0, -95.0, -95.3, -96.0, -inf, -97.0])  # float32's subnormals
    expected = torch.logsumexp(narrow.double().unsqueeze(-2) + off, -1)
    got = EPIGProblem._leave_one_out(narrow)
    torch.testing.assert_close(got.double(), expected, rtol=1e-6, atol=0)


@pytest.mark.parametrize("words_on,position_on", [("C", "i"), ("i", "i"), ("C", "C"), ("i", "C")])
def test_exact_epig_equals_the_literal_look_ahead_for_every_attachment(words_on, position_on):
    """Exact EPIG against the literal look-ahead through the model's own terms, for the words
    and the position on either index (a given modality on the units' index takes EPIG's
    ``ΔU`` path, on the other index its ``ΔO``; the independent reference covers the paper's
    words on C, position on i). For every particle, cell ``(l, k)`` and answer ``s_a``: the
    observation ``(x_a, s_a)`` is added by ``model.assign`` and the target's predictive
    ``p(s_t | x_t)`` is enumerated from the updated state with ``model.log_joint``,

        P(s_a, s_t) = Σ_r w_r Σ_{l,k} p_r(l, k, s_a | x_a) p(s_t | x_t, Z^r + (x_a, s_a) at l, k),

    then the reference's mutual information averaged over the targets (every candidate);
    rtol 1e-9."""
    model = SpatialConceptModel(
        [
            GaussianPosition(
                m0=H["m0"], kappa0=H["kappa0"], V0=H["V0"], nu0=NU0, attach=position_on
            ),
            BagOfWords(H["beta"], vocabulary=VOCABULARY, attach=words_on),
        ],
        ConceptPrior(alpha=H["alpha"], gamma=H["gamma"], L=2, K=3),
    )
    pf = ParticleFilter(model, 6, seed=3, dtype=torch.float64, ess_threshold=1e-12)
    for observation in OBSERVATIONS:
        pf.update(observation)
    state, w = pf.state, pf.weights()
    R, G = w.shape[0], len(VOCABULARY)

    def encoded(x, word=None):
        said = {} if word is None else {"words": [VOCABULARY[word]]}
        values = model.encode({"position": x, **said}, device=w.device, dtype=w.dtype)
        return {name: value.unsqueeze(0) for name, value in values.items()}  # [1, *event]

    def log_terms(n_ci, stats, x, word=None):  # log q̃(l, k) [R, L K]
        return model.log_joint(n_ci, stats, encoded(x, word)).flatten(1)

    expected = []
    for xa in CANDIDATES.tolist():
        P = torch.zeros(len(CANDIDATES), G, G, dtype=torch.float64)
        evidence = torch.logsumexp(log_terms(state.n_ci, state.stats, xa), 1)  # log p_r(x_a)
        for sa in range(G):
            cells = (log_terms(state.n_ci, state.stats, xa, sa) - evidence[:, None]).exp()
            for cell in range(model.L * model.K):
                l, k = torch.full((R,), cell // model.K), torch.full((R,), cell % model.K)
                n_ci, stats = model.assign(state.n_ci, state.stats, encoded(xa, sa), l, k)
                for t, xt in enumerate(CANDIDATES.tolist()):
                    den = torch.logsumexp(log_terms(n_ci, stats, xt), 1)
                    for st in range(G):
                        p_t = (torch.logsumexp(log_terms(n_ci, stats, xt, st), 1) - den).exp()
                        P[t, sa, st] += (w * cells[:, cell] * p_t).sum()
        expected.append(float(np.mean([mutual_information(p) for p in P.numpy()])))
    planner = ExpectedPredictiveInformationGain("exact", targets="all", prune=0.0)
    np.testing.assert_allclose(score(planner, model, pf).utilities.numpy(), expected, rtol=1e-9)
