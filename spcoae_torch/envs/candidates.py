"""Candidate points: where the robot may go to observe (the paper's Experiment I rule).

Points of a square lattice every ``spacing`` metres (0.8 m) are kept where they fall on a free
cell that has no occupied or unknown cell within ``clearance`` metres (0.5 m, room for the
HSR's 0.43 m body). Each point is moved to the centre of its cell, and the distance to an
obstacle is measured between cell centres, with everything off the map counted as unknown.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from scipy import ndimage

from spcoae_torch.envs.errors import EnvError
from spcoae_torch.envs.occupancy import OccupancyMap

DEFAULT_SPACING = 0.8
DEFAULT_CLEARANCE = 0.5


def clearance_map(occupancy: OccupancyMap) -> np.ndarray:
    """``[H, W]`` float64: metres from each cell centre to the nearest cell centre that is not
    free (0 on such cells); cells beyond the map's edge count as not free."""
    padded = np.pad(occupancy.free, 1)
    distance = ndimage.distance_transform_edt(padded)[1:-1, 1:-1]
    return distance * occupancy.resolution


def lattice_cells(
    occupancy: OccupancyMap,
    spacing: float = DEFAULT_SPACING,
    clearance: float = DEFAULT_CLEARANCE,
    anchor: Sequence[float] = (0.0, 0.0),
) -> tuple[np.ndarray, np.ndarray]:
    """The cells of the candidate points.

    Args:
        occupancy: the map.
        spacing: the lattice step in metres (> 0).
        clearance: a point is dropped when a non-free cell lies within this many metres (>= 0).
        anchor: ``[2]`` a world point of the lattice (the lattice is ``anchor + k * spacing``
            along the map's axes).

    Returns:
        ``(rows, cols)``: int64 ``[A]`` each, ordered by increasing y, then increasing x.
    """
    if not (isinstance(spacing, (int, float)) and math.isfinite(spacing) and spacing > 0):
        raise EnvError(f"the candidate spacing must be a number > 0 metres, got {spacing!r}")
    if not (isinstance(clearance, (int, float)) and math.isfinite(clearance) and clearance >= 0):
        raise EnvError(f"the candidate clearance must be a number >= 0 metres, got {clearance!r}")
    h, w = occupancy.shape
    res = occupancy.resolution
    local = occupancy.to_map_frame(np.asarray(anchor, dtype=np.float64).reshape(2))

    def axis(start: float, n_cells: int) -> np.ndarray:
        k = np.arange(
            math.ceil(-start / spacing - 1e-9), math.floor((n_cells * res - start) / spacing) + 1
        )
        index = np.floor((start + k * spacing) / res + 1e-9).astype(np.int64)
        return np.unique(index[(index >= 0) & (index < n_cells)])

    cols = axis(float(local[0]), w)
    ys = axis(float(local[1]), h)  # cell index counted from the bottom row
    grid_y, grid_x = np.meshgrid(ys, cols, indexing="ij")
    rows = (h - 1 - grid_y).reshape(-1)
    cols = grid_x.reshape(-1)
    distance_cells = clearance_map(occupancy)[rows, cols] / res
    keep = occupancy.free[rows, cols] & (distance_cells > clearance / res + 1e-9)
    return rows[keep], cols[keep]


def lattice_candidates(
    occupancy: OccupancyMap,
    spacing: float = DEFAULT_SPACING,
    clearance: float = DEFAULT_CLEARANCE,
    anchor: Sequence[float] = (0.0, 0.0),
) -> np.ndarray:
    """``[A, 2]`` float64 world coordinates (cell centres) of the candidate points; see
    :func:`lattice_cells` for the arguments and the order."""
    rows, cols = lattice_cells(occupancy, spacing, clearance, anchor)
    return occupancy.cell_to_world(rows, cols).reshape(-1, 2)
