"""The planners never name a modality: a toy component defined only in the tests is sampled
(on C beside the words, or on i, which makes the units the pairs (l, k)) with no planner edit,
and ``Component.unique_slots`` deduplicates exactly."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from planner_reference import DTYPE, WORDS, Flag, brute_force_ig, filtered_state, tiny_model

from spcoae_torch.planners import EntropyPlanner, InformationGain
from spcoae_torch.planners.tables import PseudoObservationTables


def state_with_flag(attach: str, seed: int = 0):
    rng = np.random.default_rng(seed)
    model = tiny_model(extra=[Flag("door", attach)])
    observations = []
    for _ in range(7):
        room = int(rng.integers(3))
        observations.append(
            {
                "position": (np.array([[-2, 0], [2, 0], [0, 2]])[room] + rng.normal(0, 0.5, 2))
                .astype(float)
                .tolist(),
                "words": [WORDS[room]],
                "door": int(rng.random() < (0.9 if room == 1 else 0.2)),
            }
        )
    state = filtered_state(model, observations, 400, seed)
    candidates = torch.tensor(rng.uniform(-3, 3, size=(6, 2)), dtype=DTYPE)
    return model, state, candidates


@pytest.mark.parametrize("attach, units", [("C", "C"), ("i", "Ci")])
def test_units_follow_the_attachments(attach, units):
    model, state, _ = state_with_flag(attach)
    tables = PseudoObservationTables(model, state, ["position"])
    assert tables.units.name == units
    assert tables.U <= state.num_particles * tables.M


@pytest.mark.parametrize("flags", [["C"], ["i"], ["C", "i"]])
def test_the_units_are_the_distinct_slot_tuples_in_lexicographic_order(flags):
    """A unit is the tuple of every sampled component's distinct slot: the words', then each
    flag's (one and two more components, on ``C`` and on ``i``), numbered in lexicographic
    order (the order of ``torch.unique(dim=0)``), against the tuples listed in Python."""
    rng = np.random.default_rng(3)
    model = tiny_model(extra=[Flag(f"flag{n}", attach) for n, attach in enumerate(flags)])
    observations = [
        {
            "position": rng.normal(0, 1.5, 2).tolist(),
            "words": [WORDS[int(rng.integers(3))]],
            **{f"flag{n}": int(rng.random() < 0.5) for n in range(len(flags))},
        }
        for _ in range(8)
    ]
    state = filtered_state(model, observations, 300, seed=2)
    tables = PseudoObservationTables(model, state, ["position"])
    names = [c.name for c in tables.sampled]
    keys = [
        tables.units.keys(tables.slots[name].inverse, model.component(name).attach)
        for name in names
    ]
    tuples = [tuple(int(k[r, m]) for k in keys) for r in range(tables.R) for m in range(tables.M)]
    distinct = sorted(set(tuples))
    assert tables.U == len(distinct)
    number = {t: u for u, t in enumerate(distinct)}
    assert tables.unit_inverse.reshape(-1).tolist() == [number[t] for t in tuples]
    for i, name in enumerate(names):
        assert tables.unit_slot[name].tolist() == [t[i] for t in distinct]


@pytest.mark.parametrize("attach", ["C", "i"])
@pytest.mark.parametrize("form", ["paper", "conditional", "bayes"])
def test_exact_mode_with_a_third_modality_matches_brute_force(attach, form):
    model, state, candidates = state_with_flag(attach)
    value = (
        InformationGain(form, mode="exact", normalise=True)
        .score(model, state, {"position": candidates})
        .utilities
    )
    reference = [brute_force_ig(model, state, {"position": x}, form) for x in candidates]
    torch.testing.assert_close(value, torch.tensor(reference, dtype=DTYPE), rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("sampler", ["component", "pooled"])
@pytest.mark.parametrize("attach", ["C", "i"])
def test_component_sampling_with_a_third_modality_agrees_with_exact(attach, sampler):
    """Drawn through ``Component.sample`` per particle, or pooled per distinct unit (l or
    (l, k)): the mean of 10 seeds within 3 standard errors of the exact sum."""
    model, state, candidates = state_with_flag(attach, seed=1)
    cand = {"position": candidates}
    exact = (
        InformationGain("paper", mode="exact", normalise=True).score(model, state, cand).utilities
    )
    planner = InformationGain("paper", 40, sampler=sampler, normalise=True)
    draws = torch.stack(
        [
            planner.score(model, state, cand, generator=torch.Generator().manual_seed(s)).utilities
            for s in range(10)
        ]
    )
    z = (draws.mean(0) - exact) / (draws.std(0) / 10**0.5)
    assert (z.abs() < 3).all(), z


def test_the_entropy_planner_takes_the_third_modality():
    model, state, candidates = state_with_flag("i")
    utilities = (
        EntropyPlanner(2)
        .score(model, state, {"position": candidates}, generator=torch.Generator().manual_seed(0))
        .utilities
    )
    assert utilities.shape == (6,) and torch.isfinite(utilities).all()


def test_unique_slots_is_exact_and_merges_copies():
    model, state, _ = state_with_flag("C")
    for component in model.components:
        stats = state.stats[component.name]
        unique, inverse = component.unique_slots(stats)
        R, S = inverse.shape
        # every slot's statistics are those of its representative
        for key, t in stats.items():
            torch.testing.assert_close(
                unique[key][inverse.flatten(), 0], t.reshape(R * S, *t.shape[2:])
            )
        # distinct representatives
        flat = torch.cat([t.reshape(t.shape[0], -1) for t in unique.values()], -1)
        assert torch.unique(flat, dim=0).shape[0] == flat.shape[0]
        assert flat.shape[0] < R * S  # resampled copies and empty slots merge


@pytest.mark.parametrize(
    "attach, given, units",
    [("C", ["position", "door"], "C"), ("i", ["position", "words"], "i")],
)
def test_given_modalities_on_either_index(attach, given, units):
    """A given modality on C (the door flag given, the words sampled), and sampled units on i
    (the words given, the flag on i sampled): exact mode against brute force."""
    model, state, candidates = state_with_flag(attach, seed=2)
    batch = {"position": candidates}
    if "door" in given:
        batch["door"] = torch.tensor([1.0, 0.0, 1.0, 0.0, 1.0, 0.0], dtype=DTYPE)
    else:
        batch["words"] = torch.eye(3, dtype=DTYPE)[[0, 1, 2, 0, 1, 2]]
    assert PseudoObservationTables(model, state, given).units.name == units
    for form in ("paper", "conditional", "bayes"):
        value = (
            InformationGain(form, mode="exact", normalise=True).score(model, state, batch).utilities
        )
        reference = [
            brute_force_ig(model, state, {name: x[a] for name, x in batch.items()}, form)
            for a in range(6)
        ]
        torch.testing.assert_close(
            value, torch.tensor(reference, dtype=DTYPE), rtol=1e-9, atol=1e-12
        )


def test_unique_rows_survives_a_projection_collision():
    """Rows that differ below the rounding of their projection are still told apart."""
    from spcoae_torch.models.base import unique_rows

    keys = torch.tensor([[1e17, 1.0], [1e17, 2.0], [1e17, 1.0], [0.0, 0.0]], dtype=DTYPE)
    inverse, first = unique_rows(keys)
    assert first.shape[0] == 3
    assert inverse[0] == inverse[2] != inverse[1]
    torch.testing.assert_close(keys[first[inverse]], keys, rtol=0, atol=0)


@pytest.mark.parametrize("width", [3, 15, 200])
def test_unique_rows_puts_equal_rows_together_wherever_they_lie(width):
    """Equal rows anywhere in the batch form one group: as many groups as
    ``torch.unique(dim=0)`` finds. A matrix-vector projection broke this on this project's
    machine (MKL rounded two equal rows of 15 values 1 ulp apart: checked, it fails here at
    widths 15 and 200), so particles equal up to relabelling stayed apart."""
    from spcoae_torch.models.base import unique_rows

    generator = torch.Generator().manual_seed(width)
    distinct = torch.randint(0, 6, (5, width), generator=generator).to(DTYPE)
    distinct[:, : width // 3] = torch.rand(5, width // 3, generator=generator, dtype=DTYPE)
    keys = distinct[torch.randint(0, 5, (301,), generator=generator)]
    inverse, first = unique_rows(keys)
    expected = torch.unique(keys, dim=0, return_inverse=True)[1]
    assert first.shape[0] == int(expected.max()) + 1
    assert torch.equal(inverse[:, None] == inverse, expected[:, None] == expected)
