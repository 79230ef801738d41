"""Travel costs: shortest paths on the 8-connected grid of free cells.

A step to a side neighbour costs 1 cell, a diagonal step ``sqrt(2)`` cells; a diagonal step
is allowed only when both cells beside it are free too (no squeezing between the corners of two
walls, which also keeps paths from leaking through one-cell diagonal walls). The graph of a map
is built once and cached on the map (:func:`travel_graph`). The costs from one position to every
cell come from one Dijkstra search (:meth:`TravelGraph.lengths_from`); the path drawn to one
target is networkx A* with the octile heuristic (:meth:`TravelGraph.astar`).
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Sequence

import networkx as nx
import numpy as np
import scipy.sparse as sp
from scipy import ndimage
from scipy.sparse import csgraph

from spcoae_torch.envs.errors import MapError
from spcoae_torch.envs.occupancy import OccupancyMap

SQRT2 = math.sqrt(2.0)
_SIDE_STEPS = ((0, 1), (1, 0))
_DIAGONAL_STEPS = ((1, 1), (1, -1))


class TravelGraph:
    """The 8-connected graph of the free cells of a ``[H, W]`` grid.

    Attributes:
        node_of: ``[H, W]`` int64, the node index of each free cell, -1 elsewhere.
        cells: ``[N, 2]`` int64, ``(row, col)`` of each node (row-major order).
        adjacency: ``[N, N]`` scipy CSR matrix of step lengths in cells (1 or sqrt 2).
        components: ``[N]`` int64, the connected component of each node.
    """

    def __init__(self, free: np.ndarray) -> None:
        free = np.asarray(free, dtype=bool)
        h, w = free.shape
        self.node_of = np.full((h, w), -1, dtype=np.int64)
        rows, cols = np.nonzero(free)
        self.cells = np.stack([rows, cols], axis=1).astype(np.int64)
        self.node_of[rows, cols] = np.arange(rows.size)
        padded = np.pad(free, 1)

        def shifted(dr: int, dc: int) -> np.ndarray:
            return padded[1 + dr : 1 + dr + h, 1 + dc : 1 + dc + w]

        sources, targets, weights = [], [], []
        for dr, dc in _SIDE_STEPS + _DIAGONAL_STEPS:
            ok = free & shifted(dr, dc)
            if dr and dc:
                ok &= shifted(dr, 0) & shifted(0, dc)
            r, c = np.nonzero(ok)
            sources.append(self.node_of[r, c])
            targets.append(self.node_of[r + dr, c + dc])
            weights.append(np.full(r.size, SQRT2 if dr and dc else 1.0))
        src = np.concatenate(sources)
        dst = np.concatenate(targets)
        wgt = np.concatenate(weights)
        n = rows.size
        self.adjacency = sp.coo_matrix(
            (np.concatenate([wgt, wgt]), (np.concatenate([src, dst]), np.concatenate([dst, src]))),
            shape=(n, n),
        ).tocsr()
        _, labels = csgraph.connected_components(self.adjacency, directed=False)
        self.components = labels.astype(np.int64)
        self._nx: nx.Graph | None = None

    @property
    def n_nodes(self) -> int:
        """N, the number of free cells."""
        return int(self.cells.shape[0])

    @property
    def nx_graph(self) -> nx.Graph:
        """The same graph in networkx (nodes ``0..N-1``, edge attribute ``weight``); built on
        first use."""
        if self._nx is None:
            self._nx = nx.from_scipy_sparse_array(self.adjacency, edge_attribute="weight")
        return self._nx

    def node(self, row: int, col: int) -> int:
        """The node of cell ``(row, col)``, or -1 when it is not free (or off the grid)."""
        h, w = self.node_of.shape
        if 0 <= row < h and 0 <= col < w:
            return int(self.node_of[row, col])
        return -1

    def lengths_from(self, source: int, backend: str = "scipy") -> np.ndarray:
        """``[N]`` float64 shortest path lengths in cells from one node to every node (inf where
        unreachable), by one Dijkstra search.

        Args:
            source: the start node.
            backend: ``"scipy"`` (``scipy.sparse.csgraph.dijkstra``, compiled, the default) or
                ``"networkx"`` (``networkx.single_source_dijkstra_path_length``); both give the
                lengths A* gives to each target.
        """
        if backend == "scipy":
            return csgraph.dijkstra(self.adjacency, directed=False, indices=int(source))
        if backend == "networkx":
            found = nx.single_source_dijkstra_path_length(self.nx_graph, int(source))
            out = np.full(self.n_nodes, np.inf)
            out[np.fromiter(found.keys(), np.int64)] = np.fromiter(found.values(), np.float64)
            return out
        raise ValueError(f"backend must be 'scipy' or 'networkx', got {backend!r}")

    def nearest_source(self, sources: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
        """For every node, the geodesically nearest of several source nodes (one search).

        Returns:
            ``(lengths, which)``: ``[N]`` float64 path length to the nearest source (inf where
            none is reachable) and ``[N]`` int64 position in ``sources`` of that source (-1
            where none is reachable). Ties go to the source found first by Dijkstra.
        """
        sources = np.asarray(sources, dtype=np.int64)
        lengths, _, nearest = csgraph.dijkstra(
            self.adjacency,
            directed=False,
            indices=sources,
            min_only=True,
            return_predecessors=True,
        )
        position = np.full(self.n_nodes, -1, dtype=np.int64)
        position[sources[::-1]] = np.arange(sources.size - 1, -1, -1)  # the first one wins
        which = np.where(nearest >= 0, position[np.maximum(nearest, 0)], -1)
        which[~np.isfinite(lengths)] = -1
        return lengths, which

    def astar(self, source: int, target: int) -> list[int]:
        """The nodes of a shortest path from ``source`` to ``target`` (networkx A*, octile
        heuristic), both included.

        Raises:
            networkx.NetworkXNoPath: when the target cannot be reached.
        """
        cells = self.cells

        def octile(u: int, v: int) -> float:
            dr = abs(int(cells[u, 0]) - int(cells[v, 0]))
            dc = abs(int(cells[u, 1]) - int(cells[v, 1]))
            return max(dr, dc) + (SQRT2 - 1.0) * min(dr, dc)

        return nx.astar_path(self.nx_graph, int(source), int(target), octile, weight="weight")


_CACHE: weakref.WeakKeyDictionary[OccupancyMap, tuple[np.ndarray, TravelGraph]] = (
    weakref.WeakKeyDictionary()
)


def travel_graph(occupancy: OccupancyMap) -> TravelGraph:
    """The travel graph of a map, built on first use and cached for the map's lifetime."""
    cached = _CACHE.get(occupancy)
    if cached is not None and cached[0] is occupancy.grid:
        return cached[1]
    graph = TravelGraph(occupancy.free)
    _CACHE[occupancy] = (occupancy.grid, graph)
    return graph


def node_at(occupancy: OccupancyMap, xy: Sequence[float] | np.ndarray, what: str = "point") -> int:
    """The graph node of the free cell holding a world point ``[2]``.

    Raises:
        MapError: when the point is off the map or on a cell that is not free.
    """
    xy = np.asarray(xy, dtype=np.float64).reshape(2)
    row, col = (int(v) for v in occupancy.world_to_cell(xy))
    node = travel_graph(occupancy).node(row, col)
    if node < 0:
        where = f" of {occupancy.source}" if occupancy.source else ""
        state = "off the map" if not occupancy.in_bounds(row, col) else "not on a free cell"
        raise MapError(f"the {what} ({xy[0]:.3f}, {xy[1]:.3f}) is {state}{where}")
    return node


def nodes_at(occupancy: OccupancyMap, xy: np.ndarray) -> np.ndarray:
    """``[A]`` int64 graph nodes of world points ``[A, 2]`` (-1 where not on a free cell)."""
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    rows, cols = occupancy.world_to_cell(xy)
    inside = occupancy.in_bounds(rows, cols)
    nodes = np.full(rows.shape, -1, dtype=np.int64)
    nodes[inside] = travel_graph(occupancy).node_of[rows[inside], cols[inside]]
    return nodes


def travel_costs(
    occupancy: OccupancyMap, from_xy: np.ndarray, targets_xy: np.ndarray
) -> np.ndarray:
    """Shortest path lengths in cells from one world point to many, by one search.

    Args:
        occupancy: the map.
        from_xy: ``[2]`` the start, on a free cell.
        targets_xy: ``[A, 2]`` the targets.

    Returns:
        ``[A]`` float64 lengths in cells (inf for a target that cannot be reached or that is
        not on a free cell).
    """
    graph = travel_graph(occupancy)
    lengths = graph.lengths_from(node_at(occupancy, from_xy, "start"))
    targets = nodes_at(occupancy, targets_xy)
    out = np.full(targets.shape, np.inf)
    ok = targets >= 0
    out[ok] = lengths[targets[ok]]
    return out


def travel_path(occupancy: OccupancyMap, from_xy: np.ndarray, to_xy: np.ndarray) -> np.ndarray:
    """``[P, 2]`` world points (cell centres) of a shortest path between two world points,
    both ends included (networkx A*).

    Raises:
        MapError: when an end is not on a free cell or the target cannot be reached.
    """
    graph = travel_graph(occupancy)
    source = node_at(occupancy, from_xy, "start")
    target = node_at(occupancy, to_xy, "target")
    try:
        nodes = graph.astar(source, target)
    except nx.NetworkXNoPath:
        raise MapError(
            f"no path from ({from_xy[0]:.3f}, {from_xy[1]:.3f}) to ({to_xy[0]:.3f}, "
            f"{to_xy[1]:.3f}) through free cells"
        ) from None
    cells = graph.cells[nodes]
    return occupancy.cell_to_world(cells[:, 0], cells[:, 1])


def main_component(occupancy: OccupancyMap) -> np.ndarray:
    """``[H, W]`` bool: the free cells of the largest connected component of the travel
    graph (where a robot can go from most of the map)."""
    graph = travel_graph(occupancy)
    mask = np.zeros(occupancy.shape, dtype=bool)
    if graph.n_nodes:
        biggest = np.bincount(graph.components).argmax()
        cells = graph.cells[graph.components == biggest]
        mask[cells[:, 0], cells[:, 1]] = True
    return mask


def snap_to_free(occupancy: OccupancyMap, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Move world points that are not on the map's main free component to the nearest cell
    centre that is (Euclidean distance between cells; points off the map are clipped to its
    edge first).

    Args:
        occupancy: the map.
        xy: ``[A, 2]`` world points.

    Returns:
        ``(snapped, moved)``: ``[A, 2]`` float64 points (unmoved points keep their exact
        coordinates) and ``[A]`` bool, which points were moved.
    """
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    target = main_component(occupancy)
    if not target.any():
        raise MapError(f"the map {occupancy.source or ''} has no free cell to snap to".strip())
    rows, cols = occupancy.world_to_cell(xy)
    h, w = occupancy.shape
    inside = occupancy.in_bounds(rows, cols)
    rows, cols = np.clip(rows, 0, h - 1), np.clip(cols, 0, w - 1)
    moved = ~inside | ~target[rows, cols]
    _, (near_r, near_c) = ndimage.distance_transform_edt(~target, return_indices=True)
    snapped = xy.copy()
    if moved.any():
        r, c = near_r[rows[moved], cols[moved]], near_c[rows[moved], cols[moved]]
        snapped[moved] = occupancy.cell_to_world(r, c)
    return snapped, moved


def geodesic_labels(
    occupancy: OccupancyMap, seeds_xy: np.ndarray, seed_labels: np.ndarray, targets_xy: np.ndarray
) -> np.ndarray:
    """The label of the seed nearest to each target by walking through free cells (one
    multi-source Dijkstra search).

    Args:
        occupancy: the map.
        seeds_xy: ``[S, 2]`` world points on free cells (others are ignored).
        seed_labels: ``[S]`` int labels of the seeds.
        targets_xy: ``[A, 2]`` world points.

    Returns:
        ``[A]`` int64 labels, -1 for a target that no seed can reach or off free space.
    """
    seed_nodes = nodes_at(occupancy, seeds_xy)
    seed_labels = np.asarray(seed_labels, dtype=np.int64).reshape(-1)
    ok = seed_nodes >= 0
    seed_nodes, seed_labels = seed_nodes[ok], seed_labels[ok]
    targets = nodes_at(occupancy, targets_xy)
    out = np.full(targets.shape, -1, dtype=np.int64)
    if seed_nodes.size == 0:
        return out
    _, which = travel_graph(occupancy).nearest_source(seed_nodes)
    found = targets >= 0
    nearest = which[targets[found]]
    out[found] = np.where(nearest >= 0, seed_labels[np.maximum(nearest, 0)], -1)
    return out
