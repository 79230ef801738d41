"""The six-area flat of Experiment II: about 74 m², six areas, about 50 candidates, every area
reachable with a candidate, open-plan areas without walls between them."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from spcoae_torch.envs import EnvError, generate_flat6, generate_home, load_environment
from spcoae_torch.envs.generator import FLAT6_CANDIDATES
from spcoae_torch.envs.occupancy import OCCUPIED
from spcoae_torch.envs.travel import TravelGraph

SEEDS = range(8)
AREAS = ["bathroom", "toilet", "bedroom", "kitchen", "dining_room", "living_room"]


@pytest.fixture(scope="module", params=SEEDS, ids=[f"seed{s}" for s in SEEDS])
def flat(request):
    return generate_flat6(request.param)


def test_sizes_like_the_papers_room(flat):
    assert flat.name == f"flat6:{flat.seed}"
    assert flat.room_names == AREAS and flat.room_kinds == AREAS
    assert 70.0 <= flat.footprint_m2 <= 78.0
    free_m2 = flat.map.free.sum() * flat.map.resolution**2
    assert 0.75 * flat.footprint_m2 < free_m2 < flat.footprint_m2
    assert (flat.room_areas_m2() >= 3.0).all()


def test_about_fifty_candidates_every_area_reachable_with_one(flat):
    assert np.unique(TravelGraph(flat.map.free).components).size == 1
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # nothing left out
        env = flat.environment()
    assert FLAT6_CANDIDATES[0] <= env.n_candidates <= FLAT6_CANDIDATES[1]
    assert np.isfinite(env.travel_costs(env.start)).all()
    counts = np.bincount(env.place_of, minlength=6)
    assert (counts >= 1).all(), dict(zip(AREAS, counts, strict=True))
    rows, cols = env.map.world_to_cell(env.candidates)
    np.testing.assert_array_equal(flat.labels[rows, cols], env.place_of)


def test_mean_candidates_near_the_papers_53():
    counts = [generate_flat6(s).environment().n_candidates for s in range(12)]
    assert 48 <= np.mean(counts) <= 56


def _touching(labels: np.ndarray, a: int, b: int) -> int:
    """Free cells of area ``a`` next to a free cell of area ``b`` (4-neighbours)."""
    pairs = 0
    for one, two in ((labels[:, :-1], labels[:, 1:]), (labels[:-1, :], labels[1:, :])):
        pairs += int(((one == a) & (two == b)).sum() + ((one == b) & (two == a)).sum())
    return pairs


def test_open_plan_areas_have_no_wall_and_rooms_have_doors(flat):
    ids = {name: i for i, name in enumerate(flat.room_names)}
    labels = flat.labels
    res = flat.map.resolution
    # kitchen, dining room and living room meet along open edges metres long
    for a, b in (("kitchen", "dining_room"), ("kitchen", "living_room")):
        assert _touching(labels, ids[a], ids[b]) * res > 1.5, (a, b)
    # the walled rooms touch the open space only through a door (under 1 m of free edge)
    for room in ("bathroom", "toilet", "bedroom"):
        edge = sum(_touching(labels, ids[room], ids[o]) for o in ("kitchen", "dining_room"))
        assert 0 < edge * res < 1.0, room
        assert _touching(labels, ids[room], ids["living_room"]) == 0


def test_seeded_and_loadable():
    a, b = generate_flat6(3), generate_flat6(3)
    np.testing.assert_array_equal(a.map.grid, b.map.grid)
    assert (generate_flat6(4).map.grid.shape != a.map.grid.shape) or (
        generate_flat6(4).map.grid != a.map.grid
    ).any()
    env = load_environment("flat6")
    assert env.name == "flat6:0" and env.place_names == AREAS
    np.testing.assert_array_equal(env.map.grid, generate_flat6(0).map.grid)
    spoken = load_environment("flat6:3", mode="spoken", resolution=0.1)
    assert spoken.name == "flat6:3" and spoken.map.resolution == pytest.approx(0.1)
    assert FLAT6_CANDIDATES[0] <= spoken.n_candidates <= FLAT6_CANDIDATES[1]


def test_without_furniture_more_candidates():
    bare = generate_flat6(1, furniture=False)
    assert bare.environment().n_candidates > generate_flat6(1).environment().n_candidates


def test_the_other_homes_are_unchanged_by_open_plans():
    """No generated home has open pairs, so its walls are drawn as before the six-area flat
    came (the numbers of seed 0 then)."""
    home = generate_home(0, furniture=False)
    assert home.room_names[0] == "entrance"
    grid = home.map.grid
    assert grid.shape == (274, 213) and int((grid == OCCUPIED).sum()) == 3281


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: generate_flat6(-1), "seed"),
        (lambda: generate_flat6(0, resolution=0.2), "at most 0.15"),
        (lambda: load_environment("flat6", n_rooms=6), "unknown option"),
        (lambda: load_environment("flat6:x"), "seed"),
        (lambda: load_environment("flat6", mode="teaching"), "modes"),
    ],
)
def test_bad_arguments(call, message):
    with pytest.raises(EnvError, match=message):
        call()
