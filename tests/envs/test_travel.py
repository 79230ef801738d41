"""Travel costs: 8-connected shortest paths, one search for all candidates, A* paths."""

from __future__ import annotations

import math
import warnings

import networkx as nx
import numpy as np
import pytest

from spcoae_torch.envs import (
    FREE,
    OCCUPIED,
    Environment,
    EnvironmentWarning,
    MapError,
    OccupancyMap,
    generate_home,
    travel_graph,
)
from spcoae_torch.envs.travel import TravelGraph, nodes_at

SQRT2 = math.sqrt(2.0)


def wall_with_gap() -> OccupancyMap:
    """5 x 5 cells of 1 m; column 2 is a wall except its bottom cell (row 4)."""
    grid = np.full((5, 5), FREE, dtype=np.int8)
    grid[0:4, 2] = OCCUPIED
    return OccupancyMap(grid, resolution=1.0)


def env_on(occupancy: OccupancyMap, cells: list[tuple[int, int]], **kw) -> Environment:
    rows, cols = zip(*cells, strict=True)
    xy = occupancy.cell_to_world(np.array(rows), np.array(cols))
    return Environment(
        name="test",
        map=occupancy,
        candidates=xy,
        place_of=np.zeros(len(cells), dtype=np.int64),
        place_names=["room"],
        words=[["room"]] * len(cells),
        **kw,
    )


def test_path_length_computed_by_hand():
    occupancy = wall_with_gap()
    env = env_on(occupancy, [(0, 0), (0, 4), (2, 0), (4, 2)])
    # From (0, 0) to the gap (4, 2): one diagonal to (1, 1), three steps down to (4, 1), one
    # right; the diagonal (3, 1) -> (4, 2) would cut the corner of the wall cell (3, 2), which
    # is not allowed. So 4 + sqrt 2 to the gap, and by symmetry 8 + 2 sqrt 2 to (0, 4)
    # (4 + 4 sqrt 2 if corners could be cut; 4 as the crow flies).
    costs = env.travel_costs(env.candidates[0])
    np.testing.assert_allclose(costs, [0.0, 8 + 2 * SQRT2, 2.0, 4 + SQRT2])
    np.testing.assert_allclose(env.travel_costs_m(env.candidates[0]), costs * 1.0)
    path = env.path(env.candidates[0], 1)
    np.testing.assert_allclose(path[0], env.candidates[0])
    np.testing.assert_allclose(path[-1], env.candidates[1])
    steps = np.diff(path, axis=0)
    assert np.abs(steps).max() <= 1.0 + 1e-12  # 8-neighbour steps
    np.testing.assert_allclose(np.linalg.norm(steps, axis=1).sum(), 8 + 2 * SQRT2)
    assert occupancy.is_free(path).all()


def test_metres_scale_with_the_resolution():
    grid = np.full((3, 4), FREE, dtype=np.int8)
    occupancy = OccupancyMap(grid, resolution=0.05)
    env = env_on(occupancy, [(0, 0), (2, 3)])
    # dr = 2, dc = 3: two diagonals and one side step
    np.testing.assert_allclose(env.travel_costs(env.candidates[0]), [0.0, 1 + 2 * SQRT2])
    np.testing.assert_allclose(env.travel_costs_m(env.candidates[0]), [0.0, 0.05 + 0.1 * SQRT2])


@pytest.fixture(scope="module")
def home_env() -> Environment:
    return generate_home(3, resolution=0.1).environment()


def test_one_search_agrees_with_networkx_astar_per_candidate(home_env):
    graph = travel_graph(home_env.map)
    nodes = nodes_at(home_env.map, home_env.candidates)

    def octile(u, v):
        dr, dc = np.abs(graph.cells[u] - graph.cells[v])
        return max(dr, dc) + (SQRT2 - 1) * min(dr, dc)

    for a in (0, home_env.n_candidates // 2, home_env.n_candidates - 1):
        start = home_env.candidates[a]
        costs = home_env.travel_costs(start)
        astar = [
            nx.astar_path_length(graph.nx_graph, int(nodes[a]), int(n), octile, weight="weight")
            for n in nodes
        ]
        np.testing.assert_allclose(costs, astar, rtol=0, atol=1e-9)
        np.testing.assert_allclose(
            graph.lengths_from(int(nodes[a]), backend="networkx")[nodes], costs, atol=1e-9
        )
        path = home_env.path(start, home_env.n_candidates - 1 - a)
        length = np.linalg.norm(np.diff(path, axis=0), axis=1).sum() / home_env.map.resolution
        assert length == pytest.approx(costs[home_env.n_candidates - 1 - a])


def test_all_candidate_costs_do_not_run_astar(home_env, monkeypatch):
    def forbidden(*args, **kwargs):
        raise AssertionError("A* was called while computing all the travel costs")

    monkeypatch.setattr(nx, "astar_path", forbidden)
    monkeypatch.setattr(nx, "astar_path_length", forbidden)
    costs = home_env.travel_costs(home_env.start)
    assert costs.shape == (home_env.n_candidates,)
    assert np.isfinite(costs).all()
    assert costs.min() == 0.0


def test_the_graph_is_cached_per_map(home_env):
    assert travel_graph(home_env.map) is travel_graph(home_env.map)
    copy = OccupancyMap(home_env.map.grid, home_env.map.resolution, home_env.map.origin)
    assert travel_graph(copy) is not travel_graph(home_env.map)


def test_no_corner_cutting_through_a_diagonal_wall():
    grid = np.full((4, 4), FREE, dtype=np.int8)
    for i in range(4):
        grid[i, 3 - i] = OCCUPIED  # a one-cell diagonal wall splits the map in two
    graph = TravelGraph(grid == FREE)
    assert np.unique(graph.components).size == 2


def test_unreachable_candidates_are_left_out_with_a_warning():
    occupancy = wall_with_gap()
    grid = occupancy.grid.copy()
    grid[4, 2] = OCCUPIED  # close the gap: two separate rooms
    occupancy = OccupancyMap(grid, resolution=1.0)
    with pytest.warns(EnvironmentWarning, match="left out 2 candidate"):
        env = env_on(occupancy, [(0, 0), (3, 1), (0, 4), (3, 3)])
    np.testing.assert_allclose(env.candidates, occupancy.cell_to_world([0, 3], [0, 1]))
    assert len(env.info["unreachable_candidates"]) == 2
    # from the other room nothing left is reachable: inf, not an error
    assert np.isinf(env.travel_costs(occupancy.cell_to_world(0, 4))).all()
    with pytest.raises(MapError, match="no path"):
        env.path(occupancy.cell_to_world(0, 4), 0)


def test_the_start_must_be_on_a_free_cell():
    occupancy = wall_with_gap()
    with pytest.raises(MapError, match=r"start \(2\.500, 4\.500\) is not on a free cell"):
        env_on(occupancy, [(0, 0), (4, 4)], start=occupancy.cell_to_world(0, 2))
    with pytest.raises(MapError, match="off the map"):
        env_on(occupancy, [(0, 0)], start=(-3.0, 0.0))
    env = env_on(occupancy, [(0, 0), (4, 4)], start=occupancy.cell_to_world(4, 2))
    np.testing.assert_allclose(env.start, [2.5, 0.5])
    with pytest.raises(MapError, match="not on a free cell"):
        env.travel_costs([2.5, 4.5])


def test_default_start_is_the_first_candidate():
    occupancy = wall_with_gap()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = env_on(occupancy, [(4, 4), (0, 0)])
    np.testing.assert_allclose(env.start, env.candidates[0])
