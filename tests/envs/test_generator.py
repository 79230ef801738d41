"""Generated homes: connected, every candidate reachable, every room with a candidate."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from spcoae_torch.envs import EnvError, generate_home, generate_office, load_environment
from spcoae_torch.envs.travel import TravelGraph

SEEDS = range(8)


@pytest.fixture(scope="module", params=SEEDS, ids=[f"seed{s}" for s in SEEDS])
def home(request):
    return generate_home(request.param)


def test_sizes_like_a_real_home(home):
    assert 6 <= home.n_rooms <= 10
    assert 60.0 <= home.footprint_m2 <= 150.0
    assert home.map.resolution == pytest.approx(0.05)
    free_m2 = home.map.free.sum() * home.map.resolution**2
    assert 0.75 * home.footprint_m2 < free_m2 < home.footprint_m2
    for kind in ("entrance", "corridor", "living_room", "kitchen", "bedroom", "toilet"):
        assert kind in home.room_kinds
    assert len(set(home.room_names)) == home.n_rooms
    assert (home.room_areas_m2() >= 2.0).all()


def test_connected_every_candidate_reachable_every_room_has_one(home):
    graph = TravelGraph(home.map.free)
    assert np.unique(graph.components).size == 1  # all free space is one piece
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # nothing may be left out
        env = home.environment()
    assert env.place_names == home.room_names
    assert np.isfinite(env.travel_costs(env.start)).all()
    counts = np.bincount(env.place_of, minlength=home.n_rooms)
    assert (counts >= 1).all(), dict(zip(home.room_names, counts, strict=True))
    # the ground truth is the room under each candidate, said by its name
    rows, cols = env.map.world_to_cell(env.candidates)
    np.testing.assert_array_equal(home.labels[rows, cols], env.place_of)
    assert all(env.words[a] == [env.place_names[env.place_of[a]]] for a in range(len(env.words)))


def test_the_same_seed_gives_the_same_home():
    a, b, c = generate_home(5), generate_home(5), generate_home(6)
    np.testing.assert_array_equal(a.map.grid, b.map.grid)
    assert a.room_names == b.room_names
    assert a.map.grid.shape != c.map.grid.shape or (a.map.grid != c.map.grid).any()


def test_default_environment_is_seed_zero():
    env = load_environment("default")
    assert env.name == "default:0"
    np.testing.assert_array_equal(env.map.grid, generate_home(0).map.grid)
    assert load_environment("default:4").name == "default:4"


def test_other_resolutions_and_room_counts():
    home = generate_home(1, n_rooms=10, resolution=0.1, furniture=False)
    assert home.n_rooms == 10 and home.map.resolution == pytest.approx(0.1)
    env = home.environment()
    assert np.unique(env.place_of).size == 10


def test_office_floor_with_50_rooms():
    office = generate_office(0)
    assert office.n_rooms == 50
    env = office.environment()
    assert np.unique(env.place_of).size == 50
    assert np.unique(TravelGraph(office.map.free).components).size == 1
    assert np.isfinite(env.travel_costs(env.start)).all()


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: generate_home(-1), "seed"),
        (lambda: generate_home(0, n_rooms=3), "6 to 12 rooms"),
        (lambda: generate_home(0, resolution=0.0), "resolution"),
        (lambda: generate_office(0, n_rooms=4), "at least 8"),
    ],
)
def test_bad_arguments(call, message):
    with pytest.raises(EnvError, match=message):
        call()
