"""Resample-move rejuvenation of the filter (issue 14, part 3).

The exact-enumeration tests of the filter run with rejuvenation too (tests/test_filter_exact.py,
tests/test_filter_exact_lk.py). Here: the move on its own leaves the exact posterior invariant
(particles drawn from the enumeration stay so), keeps the weights and the log evidence to the
bit, keeps the statistics equal to those of the moved histories (also with a growing
vocabulary and missing modalities); ``rejuvenate=0`` is the paper's filter unchanged (same
random stream, same tensors, same checkpoint); resume equals an uninterrupted run; the window;
the configuration and its flags.
"""

from __future__ import annotations

import io

import numpy as np
import pytest
import torch
from reference import enumerate_posterior
from scipy.special import logsumexp
from test_filter_exact_lk import PAIRS, VOCABULARY, WORDS, XS, H, build, exact

from spcoae_torch.engine import ParticleFilter
from spcoae_torch.engine.factory import paper_model
from spcoae_torch.engine.gibbs import build_statistics, gibbs_site
from spcoae_torch.engine.observation_log import ObservationLog, encode_observations
from spcoae_torch.engine.particles import History, ParticleState
from spcoae_torch.engine.rejuvenation import Rejuvenation, rejuvenate, window_sites
from spcoae_torch.observation import Observation

DATA = [
    ([0.1 * n, (-1) ** n * 0.5 + n % 3], [["kitchen"], ["bedroom", "bed"], ["toilet"]][n % 3])
    for n in range(12)
]
ON = {"rejuvenate": 2, "rejuvenate_window": 4, "rejuvenate_every": 3}
WITH_SPLIT_MERGE = {**ON, "rejuvenate_split_merge": 2}


def run(pf, data):
    for x, w in data:
        pf.update(Observation(position=x, words=w))
    return pf


def observations():
    return [Observation(position=x.tolist(), words=w) for x, w in zip(XS, WORDS, strict=True)]


def draw_exact(L, K, R, generator):
    """``R`` independent draws ``(concepts, positions) [R, N]`` from the enumerated posterior."""
    bags = np.array([[w.count(v) for v in VOCABULARY] for w in WORDS], dtype=float)
    assignments, log_joints = enumerate_posterior(XS, bags, L=L, K=K, **H)
    p = torch.as_tensor(np.exp(log_joints - logsumexp(log_joints)))
    index = torch.multinomial(p, R, replacement=True, generator=generator)
    concepts = torch.tensor([c for c, _ in assignments])[index]
    positions = torch.tensor([i for _, i in assignments])[index]
    return concepts, positions


def assert_state_matches_histories(model, log, state, atol=1e-9):
    n_ci, stats, _ = build_statistics(model, log, state.concepts, state.positions)
    assert torch.equal(state.n_ci, n_ci)
    for name in stats:
        for key in stats[name]:
            torch.testing.assert_close(state.stats[name][key], stats[name][key], rtol=0, atol=atol)


# -- the move ------------------------------------------------------------------------------------
@pytest.mark.parametrize(("sweeps", "split_merge"), [(1, 0), (0, 3), (1, 3)])
@pytest.mark.parametrize(("L", "K"), [(2, 3), (3, 2)])
def test_the_move_leaves_the_exact_posterior_invariant(L, K, sweeps, split_merge):
    # Particles drawn from the enumerated posterior, then moved five times (Gibbs sweeps over
    # every observation, split-merge proposals, or both): every pair's P(same C), P(same i) is
    # still the exact one. R = 20000 draws give a standard deviation below 0.0036 per
    # probability; the tolerance is 0.02.
    model = build(L, K)
    log = encode_observations(model, observations())
    _, same_c, same_i = exact(L, K)
    g = torch.Generator().manual_seed(L * 10 + K)
    concepts, positions = draw_exact(L, K, 20000, g)
    n_ci, stats, _ = build_statistics(model, log, concepts, positions)
    weights = torch.zeros(20000, dtype=torch.float64)
    state = ParticleState(
        n_ci,
        stats,
        weights,
        torch.tensor(-1.5, dtype=torch.float64),
        history=History.of_particles(concepts, positions),
    )
    for t in range(5):
        state = rejuvenate(
            model,
            state,
            log,
            g,
            sweeps=sweeps,
            window=len(XS),
            split_merge=split_merge,
            first_kind=t,
        )
    moved = (state.concepts != concepts) | (state.positions != positions)
    assert moved.double().mean() > 0.05  # the move does move
    c, i = state.concepts.numpy(), state.positions.numpy()
    np.testing.assert_allclose([(c[:, n] == c[:, m]).mean() for n, m in PAIRS], same_c, atol=0.02)
    np.testing.assert_allclose([(i[:, n] == i[:, m]).mean() for n, m in PAIRS], same_i, atol=0.02)
    assert torch.equal(state.log_weights, weights) and float(state.log_evidence) == -1.5
    assert_state_matches_histories(model, log, state)


def test_weights_and_evidence_unchanged_and_statistics_follow_the_histories():
    pf = run(ParticleFilter(paper_model(), 300, seed=1, ess_threshold=0.5, **ON), DATA)
    before = pf.state
    assert before.history is not None and not len(before.genealogy)
    moved = rejuvenate(pf.model, before, pf.observation_log, pf.generator, sweeps=3, window=6)
    assert torch.equal(moved.log_weights, before.log_weights)  # not uniform: ESS rule
    assert not torch.equal(before.log_weights, torch.zeros_like(before.log_weights))
    assert torch.equal(moved.log_evidence, before.log_evidence)
    assert (moved.concepts != before.concepts).any()
    assert moved.concepts.shape == (300, len(DATA))
    # the vocabulary grew over the run: early bags are shorter than the counts
    assert pf.observation_log.at(0)["words"].shape[-1] < pf.model.component("words").vocabulary_size
    assert_state_matches_histories(pf.model, pf.observation_log, moved)


def per_particle(model, state, log, generator, *, sweeps, window, moved=None):
    """The move written plainly: :func:`gibbs_site` on every particle at every site (and, in
    ``moved``, whether any particle drew another cell at each site visited)."""
    sites = torch.tensor(window_sites(state.num_observations, window, generator))
    concepts, positions = state.concepts.clone(), state.positions.clone()
    n_ci, stats = state.n_ci, state.stats
    for _ in range(sweeps):
        for m in sites[torch.randperm(len(sites), generator=generator)].tolist():
            x = log.at(m)
            n_ci, stats, c, i, _ = gibbs_site(
                model, n_ci, stats, x, concepts[:, m], positions[:, m], generator
            )
            if moved is not None:
                moved.append(bool(((c != concepts[:, m]) | (i != positions[:, m])).any()))
            concepts[:, m], positions[:, m] = c, i
    return n_ci, stats, concepts, positions


@pytest.mark.parametrize("window", [3, 12])
def test_the_move_on_distinct_histories_is_the_move_on_every_particle(window):
    # Same generator state, same uniforms: the grouped computation draws what the plain one
    # draws, particle by particle.
    pf = run(ParticleFilter(paper_model(), 300, seed=4, rejuvenate=1, rejuvenate_every=100), DATA)
    g1 = torch.Generator().manual_seed(9)
    g2 = torch.Generator().manual_seed(9)
    grouped = rejuvenate(pf.model, pf.state, pf.observation_log, g1, sweeps=2, window=window)
    n_ci, stats, concepts, positions = per_particle(
        pf.model, pf.state, pf.observation_log, g2, sweeps=2, window=window
    )
    assert torch.equal(grouped.concepts, concepts) and torch.equal(grouped.positions, positions)
    assert (concepts != pf.state.concepts).any()
    assert torch.equal(grouped.n_ci, n_ci)
    for name in stats:
        for key in stats[name]:
            assert torch.equal(grouped.stats[name][key], stats[name][key]), (name, key)
    assert torch.equal(g1.get_state(), g2.get_state())


def test_sites_where_no_particle_moves_and_sites_where_some_do():
    # Four far-apart places, each heard with its own word: at most sites every particle
    # keeps its cell (the grouped move skips those), at some a few change; both kinds
    # must give what the plain move gives, to the bit. Positions with all 53 bits, so that
    # (s - x) + x is not s (the keep rule is needed), and every third observation without
    # words (a component unobserved at a site).
    g = torch.Generator().manual_seed(0)
    centres = torch.tensor([[0.0, 0.0], [6.0, 0.0], [0.0, 6.0], [6.0, 6.0]], dtype=torch.float64)
    pf = ParticleFilter(paper_model(), 300, seed=1, rejuvenate=1, rejuvenate_every=100)
    for n in range(40):
        x = (centres[n % 4] + 1.2 * torch.randn(2, generator=g, dtype=torch.float64)).tolist()
        words = [["kitchen"], ["bed"], ["toilet"], ["sofa"]][n % 4]
        pf.update(Observation(position=x) if n % 3 == 2 else Observation(position=x, words=words))
    g1, g2 = torch.Generator().manual_seed(5), torch.Generator().manual_seed(5)
    grouped = rejuvenate(pf.model, pf.state, pf.observation_log, g1, sweeps=2, window=20)
    moved: list[bool] = []
    n_ci, stats, concepts, positions = per_particle(
        pf.model, pf.state, pf.observation_log, g2, sweeps=2, window=20, moved=moved
    )
    assert any(moved) and not all(moved), moved
    assert torch.equal(grouped.concepts, concepts) and torch.equal(grouped.positions, positions)
    assert torch.equal(grouped.n_ci, n_ci)
    for name in stats:
        for key in stats[name]:
            assert torch.equal(grouped.stats[name][key], stats[name][key]), (name, key)
    assert torch.equal(g1.get_state(), g2.get_state())


def test_copies_of_a_particle_get_their_own_histories():
    pf = run(ParticleFilter(paper_model(), 200, seed=3, **ON), DATA[:6])
    histories = torch.cat([pf.state.concepts, pf.state.positions], 1)
    distinct = torch.unique(histories, dim=0).shape[0]
    plain = run(ParticleFilter(paper_model(), 200, seed=3), DATA[:6])
    plain_distinct = torch.unique(
        torch.cat([plain.state.concepts, plain.state.positions], 1), dim=0
    )
    assert distinct > plain_distinct.shape[0]
    ancestors = torch.tensor([5] * 200)
    selected = pf.state.select(ancestors)
    assert torch.equal(selected.concepts, pf.state.concepts[ancestors])


def test_missing_modalities_and_empty_bags_are_moved_too():
    model = build(2, 3)
    pf = ParticleFilter(model, 100, seed=2, rejuvenate=2, rejuvenate_window=3, rejuvenate_every=1)
    steps = [
        Observation(position=[0.0, 0.1], words=["a"]),
        Observation(position=[0.2, 0.0]),
        Observation(position=[3.0, 2.0], words=[]),
        Observation(position=[2.8, 2.2], words=["b", "b"]),
    ]
    for obs in steps:
        assert pf.update(obs).rejuvenated
    assert "words" not in pf.observation_log.at(1)
    assert_state_matches_histories(model, pf.observation_log, pf.state)


# -- the paper's filter unchanged ----------------------------------------------------------------
def test_rejuvenate_zero_is_the_papers_filter():
    a = run(ParticleFilter(paper_model(), 100, seed=5), DATA)
    b = run(ParticleFilter(paper_model(), 100, seed=5, rejuvenate=0, rejuvenate_window=3), DATA)
    for key, t in a.state.tensors().items():
        assert torch.equal(t, b.state.tensors()[key]), key
    assert torch.equal(a.generator.get_state(), b.generator.get_state())
    assert b.state.history is None and b.observation_log is None
    assert b.state_dict().keys() == a.state_dict().keys()
    assert "rejuvenate" not in b.state_dict()["config"]
    assert not b.update(Observation(position=[0.0, 0.0], words=["kitchen"])).rejuvenated


def test_rejuvenation_changes_the_stream_only_when_it_runs():
    plain = run(ParticleFilter(paper_model(), 100, seed=5), DATA[:2])
    late = run(
        ParticleFilter(paper_model(), 100, seed=5, rejuvenate=1, rejuvenate_every=3), DATA[:2]
    )
    assert torch.equal(plain.state.concepts, late.state.concepts)  # nothing moved before step 3
    assert torch.equal(plain.generator.get_state(), late.generator.get_state())
    result = late.update(Observation(position=[0.3, 0.5], words=["toilet"]))
    assert result.rejuvenated


# -- resume --------------------------------------------------------------------------------------
@pytest.mark.parametrize("settings", [ON, WITH_SPLIT_MERGE], ids=["gibbs", "split-merge"])
@pytest.mark.parametrize("ess_threshold", [None, 0.5])
def test_resumed_run_equals_uninterrupted_run(ess_threshold, settings):
    kw = dict(seed=7, ess_threshold=ess_threshold, **settings)
    whole = run(ParticleFilter(paper_model(), 200, **kw), DATA)
    first = run(ParticleFilter(paper_model(), 200, **kw), DATA[:5])  # mid-cycle (every 3)
    buffer = io.BytesIO()
    torch.save(first.state_dict(), buffer)
    buffer.seek(0)
    resumed = ParticleFilter(paper_model(), 200, seed=999)  # settings come from the checkpoint
    resumed.load_state_dict(torch.load(buffer, weights_only=True))
    assert resumed.rejuvenation == Rejuvenation(2, 4, 3, settings.get("rejuvenate_split_merge", 0))
    run(resumed, DATA[5:])
    for key, tensor in whole.state.tensors().items():
        assert torch.equal(tensor, resumed.state.tensors()[key]), key
    assert whole.model.state_dict() == resumed.model.state_dict()
    assert torch.equal(whole.generator.get_state(), resumed.generator.get_state())


def test_a_checkpoint_without_the_observations_is_refused():
    pf = run(ParticleFilter(paper_model(), 20, seed=0, **ON), DATA[:3])
    state = pf.state_dict()
    del state["observations"]
    with pytest.raises(ValueError, match="checkpoint"):
        ParticleFilter(paper_model(), 20).load_state_dict(state)


# -- the window and the settings -----------------------------------------------------------------
def test_the_window_is_the_latest_half_and_a_draw_of_older_ones():
    g = torch.Generator().manual_seed(0)
    assert window_sites(3, 10, g) == [0, 1, 2]
    seen = set()
    for _ in range(200):
        sites = window_sites(30, 7, g)
        assert len(sites) == len(set(sites)) == 7
        assert sites[-4:] == [26, 27, 28, 29]  # ⌈7/2⌉ latest
        assert all(0 <= s < 26 for s in sites[:3])
        seen.update(sites[:3])
    assert seen == set(range(26))  # every older observation gets drawn


def test_bad_settings_and_a_component_without_remove():
    for bad in (
        {"rejuvenate": -1},
        {"rejuvenate_window": 0},
        {"rejuvenate_every": 0},
        {"rejuvenate_split_merge": -1},
    ):
        with pytest.raises(ValueError, match="rejuvenation"):
            ParticleFilter(paper_model(), 10, **bad)
    from test_third_modality import DoorOpen

    from spcoae_torch.engine.model import SpatialConceptModel

    model = paper_model()
    with_door = SpatialConceptModel([*model.components, DoorOpen()], model.prior)
    ParticleFilter(with_door, 10)  # the paper's filter needs no downdate
    with pytest.raises(ValueError, match="door_open.*remove"):
        ParticleFilter(with_door, 10, rejuvenate=1)
    with pytest.raises(ValueError, match="History"):
        state = paper_model().init_state(2, device=torch.device("cpu"), dtype=torch.float64)
        rejuvenate(paper_model(), state, ObservationLog(), torch.Generator(), sweeps=1, window=2)


def test_run_configuration_and_flags():
    from spcoae_torch.cli.main import build_parser
    from spcoae_torch.exploration.config import FilterConfig, RunConfig
    from spcoae_torch.exploration.session import build_explorer

    assert FilterConfig().rejuvenate == 0
    for bad in (
        {"rejuvenate": -1},
        {"rejuvenate": True},
        {"rejuvenate_window": 0},
        {"rejuvenate_split_merge": -2},
    ):
        with pytest.raises(ValueError, match="rejuvenate"):
            FilterConfig(**bad)
    help_text = _help(build_parser(), "explore")
    for flag in (
        "--rejuvenate ",
        "--rejuvenate-window",
        "--rejuvenate-every",
        "--rejuvenate-split-merge",
    ):
        assert flag in help_text
    config = RunConfig.from_dict(
        {
            "filter": {
                "particles": 20,
                "rejuvenate": 2,
                "rejuvenate_window": 6,
                "rejuvenate_every": 4,
                "rejuvenate_split_merge": 1,
            }
        }
    )
    assert RunConfig.from_dict(config.to_dict()) == config
    explorer = build_explorer(config)
    assert explorer.filter.rejuvenation == Rejuvenation(2, 6, 4, 1)


def _help(parser, command):
    import contextlib

    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.suppress(SystemExit):
        parser.parse_args([command, "--help"])
    return out.getvalue()
