"""The three IG forms against exact references by enumeration (N = 5, L = K = 3, 3 words).

The reference state holds every assignment ``(C_1:5, i_1:5)`` (9⁵ of them) with its exact
posterior weight, so a brute-force sum over the vocabulary on it is the ``R -> ∞`` limit of
each form. Then:

- the exact mode on that state equals the brute force to rounding (its tables, deduplication
  and matrix products are right);
- the filter's estimate at R = 20000 (16 fixed seeds) agrees within 3 standard errors, in the
  sampling mode (particles and pseudo-observations) and in the exact mode (particles only).
"""

from __future__ import annotations

import pytest
import torch
from planner_reference import (
    CANDIDATES,
    DTYPE,
    OBSERVATIONS,
    brute_force_ig,
    enumerated_state,
    tiny_model,
)

from spcoae_torch.engine import ParticleFilter
from spcoae_torch.planners import InformationGain

FORMS = ["paper", "conditional", "bayes"]
SEEDS = range(16)
R = 20000


@pytest.fixture(scope="module")
def model():
    return tiny_model()


@pytest.fixture(scope="module")
def exact(model):
    """The enumerated posterior and each form's limit per candidate (nats per observation)."""
    state = enumerated_state(model, OBSERVATIONS)
    limits = {
        form: torch.tensor(
            [brute_force_ig(model, state, {"position": x}, form) for x in CANDIDATES],
            dtype=DTYPE,
        )
        for form in FORMS
    }
    return state, limits


@pytest.fixture(scope="module")
def replicates(model):
    """Per seed: the filter at R = 20000 (systematic resampling below half the particles, so
    the weights are used), its sampling (J = 10) and exact estimates of each form."""
    out = {form: {"sample": [], "exact": []} for form in FORMS}
    for seed in SEEDS:
        pf = ParticleFilter(
            model, R, seed=seed, dtype=DTYPE, resampling="systematic", ess_threshold=0.5
        )
        for observation in OBSERVATIONS:
            pf.update(observation)
        generator = torch.Generator().manual_seed(1000 + seed)
        for form in FORMS:
            for mode in ("sample", "exact"):
                planner = InformationGain(form, 10, mode=mode, normalise=True)
                out[form][mode].append(
                    planner.score(
                        model,
                        pf.state,
                        {"position": CANDIDATES},
                        weights=pf.weights(),
                        generator=generator,
                    ).utilities
                )
    return {form: {mode: torch.stack(v) for mode, v in d.items()} for form, d in out.items()}


@pytest.mark.parametrize("form", FORMS)
def test_exact_mode_on_the_enumerated_posterior_is_the_limit(model, exact, form):
    state, limits = exact
    for max_elements in (2**22, 500):  # one chunk, and many chunks over candidates/particles
        planner = InformationGain(form, mode="exact", normalise=True, max_elements=max_elements)
        value = planner.score(model, state, {"position": CANDIDATES}).utilities
        torch.testing.assert_close(value, limits[form], rtol=1e-9, atol=1e-12)


def test_the_limits_separate_the_forms(exact):
    """The data are chosen so that the forms differ and ``paper`` is negative somewhere."""
    _, limits = exact
    assert limits["paper"].min() < -0.01  # the far candidate: particles disagree on p(x_a)
    assert (limits["conditional"] > 0).all() and (limits["bayes"] > 0).all()
    assert (limits["bayes"] - limits["conditional"]).abs().max() > 0.03
    assert (limits["conditional"] - limits["paper"]).abs().max() > 0.02


@pytest.mark.parametrize("form", FORMS)
@pytest.mark.parametrize("mode", ["sample", "exact"])
def test_many_particles_agree_with_the_limit_within_three_standard_errors(
    exact, replicates, form, mode
):
    _, limits = exact
    values = replicates[form][mode]  # [seeds, A]
    mean = values.mean(0)
    se = values.std(0) / values.shape[0] ** 0.5
    z = (mean - limits[form]) / se
    assert (z.abs() < 3).all(), f"{form} {mode}: estimate {mean}, exact {limits[form]}, z {z}"


@pytest.mark.parametrize("form", FORMS)
def test_sampling_and_exact_modes_agree_on_the_same_particles(replicates, form):
    """Paired by seed, the difference has only the pseudo-observations' Monte Carlo error."""
    difference = replicates[form]["sample"] - replicates[form]["exact"]
    z = difference.mean(0) / (difference.std(0) / difference.shape[0] ** 0.5)
    assert (z.abs() < 3).all(), f"{form}: z {z}"
