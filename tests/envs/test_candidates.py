"""The candidate rule: a 0.8 m lattice over free space, no obstacle within 0.5 m."""

from __future__ import annotations

import numpy as np
import pytest

from spcoae_torch.envs import (
    FREE,
    OCCUPIED,
    UNKNOWN,
    EnvError,
    OccupancyMap,
    clearance_map,
    lattice_candidates,
    lattice_cells,
)


def walled_room(height: int = 30, width: int = 40) -> np.ndarray:
    """A free room inside a one-cell wall, 0.1 m cells, origin (0, 0)."""
    grid = np.full((height, width), FREE, dtype=np.int8)
    grid[0, :] = grid[-1, :] = grid[:, 0] = grid[:, -1] = OCCUPIED
    return grid


def cells(grid: np.ndarray, **kw) -> set[tuple[int, int]]:
    rows, cols = lattice_cells(OccupancyMap(grid, resolution=0.1), **kw)
    return set(zip(rows.tolist(), cols.tolist(), strict=True))


# On a 30 x 40 map of 0.1 m cells with origin (0, 0), the 0.8 m lattice through (0, 0) hits
# columns 0, 8, 16, 24, 32 (x = 0, 0.8, ... 3.2) and the rows of y = 0, 0.8, 1.6, 2.4, which
# are rows 29, 21, 13, 5 (row 29 is the bottom). Row 29 and column 0 are wall. Row 5 is 5 cells
# = 0.5 m from the wall in row 0: "within 0.5 m", dropped. Rows 21 and 13 are at least 8 cells
# from every wall, and so are columns 8..32 (column 32 is 7 cells from column 39).
HAND_COUNTED = {(r, c) for r in (21, 13) for c in (8, 16, 24, 32)}


def test_lattice_in_an_empty_room_counted_by_hand():
    assert cells(walled_room()) == HAND_COUNTED


def test_an_obstacle_and_an_unknown_cell_remove_their_neighbours():
    grid = walled_room()
    grid[13, 20] = OCCUPIED  # 4 cells from (13, 16) and (13, 24); 8.9 from row 21's points
    grid[17, 8] = UNKNOWN  # 4 cells from (21, 8) and (13, 8)
    expected = HAND_COUNTED - {(13, 16), (13, 24), (21, 8), (13, 8)}
    assert cells(grid) == expected
    assert len(expected) == 4


def test_spacing_and_clearance_are_configurable():
    # clearance 0.3 m keeps row 5 (5 cells from the wall > 3)
    assert cells(walled_room(), clearance=0.3) == HAND_COUNTED | {(5, c) for c in (8, 16, 24, 32)}
    # spacing 1.6 m: columns 0, 16, 32 and rows 29, 13 -> (13, 16) and (13, 32)
    assert cells(walled_room(), spacing=1.6) == {(13, 16), (13, 32)}
    # the lattice can be moved: through (0.4, 0.4) it hits columns 4, 12, ... rows 25, 17, 9
    shifted = cells(walled_room(), anchor=(0.4, 0.4))
    assert shifted == {(r, c) for r in (17, 9) for c in (12, 20, 28)}


def test_the_map_edge_counts_as_unknown():
    grid = np.full((10, 10), FREE, dtype=np.int8)  # no walls at all
    # lattice cells (1, 0), (1, 8), (9, 0), (9, 8); (1, 8) is 2 cells from the edge beyond
    # row 0 and beyond column 9 -> kept with clearance 0.15 m, dropped with 0.25 m; the others
    # touch the edge (distance 1 cell) and go either way
    assert cells(grid, clearance=0.15) == {(1, 8)}
    assert cells(grid, clearance=0.25) == set()
    np.testing.assert_allclose(clearance_map(OccupancyMap(grid, 0.1))[1, 8], 0.2)


def test_candidates_are_cell_centres_in_a_fixed_order():
    xy = lattice_candidates(OccupancyMap(walled_room(), resolution=0.1))
    assert xy.dtype == np.float64
    assert xy.shape == (8, 2)
    # by increasing y, then increasing x; row 21 is y = 0.85, row 13 is y = 1.65
    expected = [[x, y] for y in (0.85, 1.65) for x in (0.85, 1.65, 2.45, 3.25)]
    np.testing.assert_allclose(xy, expected)


@pytest.mark.parametrize(
    ("kw", "message"),
    [({"spacing": 0}, "spacing"), ({"spacing": -1}, "spacing"), ({"clearance": -0.1}, "clearance")],
)
def test_bad_rule_parameters(kw, message):
    with pytest.raises(EnvError, match=message):
        lattice_cells(OccupancyMap(walled_room(), resolution=0.1), **kw)
