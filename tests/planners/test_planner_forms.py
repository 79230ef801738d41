"""Properties that tie the three IG forms together, on random small states."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from planner_reference import DTYPE, WORDS, brute_force_ig, filtered_state, kl, tiny_model

from spcoae_torch.planners import InformationGain


def random_state(seed: int, *, R: int = 300, N: int = 8):
    """A filter state after N random observations in three rooms, and 30 random candidates."""
    rng = np.random.default_rng(seed)
    model = tiny_model()
    rooms = rng.uniform(-3, 3, size=(3, 2))
    observations = []
    for _ in range(N):
        room = int(rng.integers(3))
        word = WORDS[room] if rng.random() < 0.8 else WORDS[int(rng.integers(3))]
        position = rooms[room] + rng.normal(0, 0.6, 2)
        observations.append({"position": position.tolist(), "words": [word]})
    state = filtered_state(model, observations, R, seed)
    candidates = torch.tensor(rng.uniform(-5, 5, size=(30, 2)), dtype=DTYPE)
    return model, state, candidates


def log_px(model, state, x):
    """log p(x_a | Z^r) for every particle, directly from the terms of Eq. qn: [R]."""
    terms = model.log_joint(state.n_ci, state.stats, {"position": x.unsqueeze(0)})
    return torch.logsumexp(terms.flatten(-2), -1)


@pytest.mark.parametrize("seed", range(4))
def test_conditional_and_bayes_are_never_negative(seed):
    model, state, candidates = random_state(seed)
    for form in ("conditional", "bayes"):
        value = (
            InformationGain(form, mode="exact")
            .score(model, state, {"position": candidates})
            .utilities
        )
        assert (value >= -1e-12).all(), (form, value.min())


@pytest.mark.parametrize("seed", range(3))
def test_bayes_is_conditional_under_q_plus_kl(seed):
    """bayes = conditional with ω replaced by q_r ∝ ω_r p(x_a | Z^r), plus KL(q || ω)."""
    model, state, candidates = random_state(seed)
    w = state.normalized_weights()
    bayes = InformationGain("bayes", mode="exact", normalise=True)
    conditional = InformationGain("conditional", mode="exact", normalise=True)
    all_bayes = bayes.score(model, state, {"position": candidates}).utilities
    for a in range(0, 30, 6):
        x = candidates[a : a + 1]
        q = torch.softmax(w.log() + log_px(model, state, x[0]), 0)
        under_q = conditional.score(model, state, {"position": x}, weights=q).utilities
        expected = float(under_q) + kl(q, w)
        assert float(all_bayes[a]) == pytest.approx(expected, rel=1e-9, abs=1e-12)


def test_paper_is_negative_where_particles_disagree_on_the_position():
    """At a far candidate the words are the prior's for everyone, the density of x_a is not."""
    model, state, _ = random_state(0)
    far = torch.tensor([[40.0, -40.0]], dtype=DTYPE)
    values = {
        form: float(
            InformationGain(form, mode="exact").score(model, state, {"position": far}).utilities
        )
        for form in ("paper", "conditional", "bayes")
    }
    assert values["paper"] < 0 < values["bayes"]
    assert values["conditional"] >= 0


def test_nothing_sampled_gives_the_closed_forms():
    """With every modality given (an empty pseudo-observation), per observation:
    paper = −KL(ω || q), conditional = 0, bayes = KL(q || ω)."""
    model, state, candidates = random_state(1)
    w = state.normalized_weights()
    word = torch.tensor([[0.0, 1.0, 0.0]], dtype=DTYPE)
    x = candidates[:1]
    given = {"position": x, "words": word}
    terms = model.log_joint(state.n_ci, state.stats, {"position": x, "words": word})
    q = torch.softmax(w.log() + torch.logsumexp(terms.flatten(-2), -1), 0)
    expected = {"paper": -kl(w, q), "conditional": 0.0, "bayes": kl(q, w)}
    for form, value in expected.items():
        for mode in ("exact", "sample"):
            got = (
                InformationGain(form, 3, mode=mode, normalise=True)
                .score(model, state, given, generator=torch.Generator().manual_seed(0))
                .utilities
            )
            assert float(got) == pytest.approx(value, rel=1e-9, abs=1e-12), (form, mode)


@pytest.mark.parametrize("form", ["paper", "conditional", "bayes"])
def test_exact_mode_matches_brute_force_on_a_filter_state(form):
    """Any particle set: the exact mode is the brute-force sum over the vocabulary."""
    model, state, candidates = random_state(2)
    w = torch.rand(state.num_particles, generator=torch.Generator().manual_seed(5), dtype=DTYPE)
    value = (
        InformationGain(form, mode="exact", normalise=True)
        .score(model, state, {"position": candidates[:6]}, weights=w)
        .utilities
    )
    reference = [brute_force_ig(model, state, {"position": x}, form, w) for x in candidates[:6]]
    torch.testing.assert_close(value, torch.tensor(reference, dtype=DTYPE), rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("sampler", ["support", "component", "pooled"])
def test_sampling_agrees_with_exact_within_monte_carlo_error(sampler):
    """The same particles, independent pseudo-observations: |mean − exact| < 3 SE."""
    model, state, candidates = random_state(3)
    cand = {"position": candidates[:8]}
    for form in ("paper", "conditional", "bayes"):
        exact = (
            InformationGain(form, mode="exact", normalise=True).score(model, state, cand).utilities
        )
        planner = InformationGain(form, 50, sampler=sampler, normalise=True)
        draws = torch.stack(
            [
                planner.score(
                    model, state, cand, generator=torch.Generator().manual_seed(s)
                ).utilities
                for s in range(12)
            ]
        )
        z = (draws.mean(0) - exact) / (draws.std(0) / 12**0.5)
        assert (z.abs() < 3).all(), (form, z)


def test_scale_is_the_sum_over_pseudo_observations():
    """Without normalise the IG is J times the per-observation value (the paper's scale)."""
    model, state, candidates = random_state(0)
    cand = {"position": candidates[:5]}
    per_observation = (
        InformationGain("paper", 7, mode="exact", normalise=True)
        .score(model, state, cand)
        .utilities
    )
    summed = InformationGain("paper", 7, mode="exact").score(model, state, cand).utilities
    torch.testing.assert_close(summed, 7 * per_observation)


def test_chunking_does_not_change_the_exact_value():
    model, state, candidates = random_state(1)
    cand = {"position": candidates}
    big = InformationGain("bayes", mode="exact").score(model, state, cand).utilities
    for max_elements in (1, 97, 5000):
        small = (
            InformationGain("bayes", mode="exact", max_elements=max_elements)
            .score(model, state, cand)
            .utilities
        )
        torch.testing.assert_close(small, big, rtol=1e-10, atol=1e-12)


def test_sample_mode_is_reproducible_from_the_generator():
    model, state, candidates = random_state(2)
    cand = {"position": candidates[:4]}
    planner = InformationGain("paper", sampler="component")
    first = planner.score(model, state, cand, generator=torch.Generator().manual_seed(9)).utilities
    again = planner.score(model, state, cand, generator=torch.Generator().manual_seed(9)).utilities
    torch.testing.assert_close(first, again, rtol=0, atol=0)


def test_forms_are_sums_of_kl_divergences():
    """With p_r = p(S | x_a, Z^r) and p̄_w = Σ_r w_r p_r (the module docstring):
    conditional = Σ ω_r KL(p_r || p̄_ω), bayes = Σ q_r KL(p_r || p̄_q) + KL(q || ω),
    paper = Σ ω_r KL(p_r || p̄_q) − KL(ω || q)."""
    model, state, candidates = random_state(0)
    w = state.normalized_weights()
    words = torch.eye(3, dtype=DTYPE)
    for x in candidates[:4]:
        lpx = log_px(model, state, x)
        q = torch.softmax(w.log() + lpx, 0)
        terms = model.log_joint(
            state.n_ci, state.stats, {"position": x.expand(3, 1, 2), "words": words[:, None]}
        )  # [V, R, L, K]
        p = (torch.logsumexp(terms.flatten(-2), -1) - lpx).exp().T  # p_r(v): [R, V]
        p_w, p_q = w @ p, q @ p
        kl_w = (p * (p.log() - p_w.log())).sum(-1)  # KL(p_r || p̄_ω) [R]
        kl_q = (p * (p.log() - p_q.log())).sum(-1)  # KL(p_r || p̄_q) [R]
        expected = {
            "conditional": float(w @ kl_w),
            "bayes": float(q @ kl_q) + kl(q, w),
            "paper": float(w @ kl_q) - kl(w, q),
        }
        for form, value in expected.items():
            got = (
                InformationGain(form, mode="exact", normalise=True)
                .score(model, state, {"position": x[None]})
                .utilities
            )
            assert float(got) == pytest.approx(value, rel=1e-9, abs=1e-12), form
