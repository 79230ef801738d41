"""Procedural homes (and office floors), so that a fresh install runs with no data.

A home is a rectangular footprint of about 60 to 150 m² split into 6 to 10 named rooms: a hall
strip (the entrance at one end, the corridor along the rest) between a band of living rooms
(living room, kitchen, maybe a dining room and a bedroom) and a band of private rooms
(bedrooms, toilet, bathroom, washroom, storeroom). Walls are 0.1 m thick; every room has a door
onto the hall (the bathroom opens onto the washroom when they are neighbours, and the living
rooms open onto each other), so every room can be reached. Furniture stands against the outer
walls. The layout is then turned and mirrored at random. Each room is at least 2.1 m across so
that the candidate rule (0.8 m lattice, 0.5 m clearance) leaves it at least one candidate; a
layout that fails a check is redrawn from the next sub-seed, so a seed always gives the same
home.

:func:`generate_flat6` makes the six-area flat of the paper's Experiment II (about 74 m², six
areas, about 50 candidates): walled bathroom, toilet and bedroom along one end, and an
open-plan kitchen, dining room and living room with no walls between them.

:func:`generate_office` makes larger floors for scaling benchmarks: wings of offices on both
sides of a corridor, joined by a spine corridor with a lobby (50 rooms by default).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from spcoae_torch.envs.candidates import DEFAULT_CLEARANCE, DEFAULT_SPACING, lattice_cells
from spcoae_torch.envs.environment import Environment, unique_names
from spcoae_torch.envs.errors import EnvError
from spcoae_torch.envs.occupancy import FREE, OCCUPIED, UNKNOWN, OccupancyMap
from spcoae_torch.envs.travel import TravelGraph

#: Nominal floor areas (m²) of the rooms of a home, before the layout stretches them.
NOMINAL_AREA = {
    "entrance": 3.0,
    "living_room": 15.0,
    "dining_room": 9.0,
    "kitchen": 7.5,
    "bedroom": 10.0,
    "bathroom": 4.0,
    "toilet": 2.0,
    "washroom": 3.5,
    "storeroom": 2.5,
}
_PUBLIC = ("living_room", "dining_room", "kitchen")
_SMALL = ("toilet", "washroom", "bathroom", "storeroom")
#: The rooms every home has, and those added in order (after a shuffle of the last four).
_BASE_KINDS = ("entrance", "corridor", "living_room", "kitchen", "bedroom", "toilet")
_EXTRA_KINDS = ("bathroom", "dining_room", "bedroom", "washroom", "bedroom", "storeroom")
MIN_ROOM_WIDTH = 2.1
#: Footprints (m²) the six-area flat aims at and accepts (the paper's room: 8 m x 9.4 m).
FLAT6_AREA_TARGET = (72.0, 76.0)
FLAT6_AREA_RANGE = (70.0, 78.0)
#: Candidates (0.8 m lattice, 0.5 m clearance) a six-area flat must have
#: (the paper's room had 53); a draw outside is redrawn, like one that fails another check.
FLAT6_CANDIDATES = (46, 58)
WALL_THICKNESS = 0.1
_MAX_ATTEMPTS = 100


@dataclass(frozen=True)
class _Rect:
    """Cells ``[r0, r1) x [c0, c1)`` of a layout (row 0 at the top)."""

    r0: int
    r1: int
    c0: int
    c1: int


@dataclass
class _Layout:
    """Rooms as rectangles tiling a footprint, doors between them, furniture inside; rooms in
    ``open`` pairs share no wall (areas of one open-plan space)."""

    kinds: list[str] = field(default_factory=list)
    rects: list[_Rect] = field(default_factory=list)
    doors: list[tuple[int, int, float]] = field(default_factory=list)  # (room, room, width m)
    furniture: list[tuple[int, _Rect]] = field(default_factory=list)
    open: list[tuple[int, int]] = field(default_factory=list)

    def add(self, kind: str, rect: _Rect) -> int:
        self.kinds.append(kind)
        self.rects.append(rect)
        return len(self.kinds) - 1


@dataclass(eq=False)
class GeneratedHome:
    """A generated layout.

    Attributes:
        name: ``default:SEED``, ``flat6:SEED`` or ``office:SEED``.
        seed: the seed it was drawn from.
        map: the occupancy map (walls and furniture occupied, outside unknown).
        labels: ``[H, W]`` int16, the room of each free cell, -1 elsewhere.
        room_names: ``[L]`` unique room names (``bedroom_A``, ``bedroom_B``...).
        room_kinds: ``[L]`` room types (``bedroom``...).
        footprint_m2: the area inside the outer walls' outline.
        attempt: which sub-seed gave the layout (0 unless a draw failed a check).
    """

    name: str
    seed: int
    map: OccupancyMap
    labels: np.ndarray
    room_names: list[str]
    room_kinds: list[str]
    footprint_m2: float
    attempt: int = 0

    @property
    def n_rooms(self) -> int:
        """L, the number of rooms."""
        return len(self.room_names)

    def room_areas_m2(self) -> np.ndarray:
        """``[L]`` free floor area of each room in m²."""
        counts = np.bincount(self.labels[self.labels >= 0], minlength=self.n_rooms)
        return counts * self.map.resolution**2

    def environment(
        self,
        spacing: float = DEFAULT_SPACING,
        clearance: float = DEFAULT_CLEARANCE,
        start: Sequence[float] | None = None,
    ) -> Environment:
        """The home as an environment: lattice candidates, each in its room (the ideal C and
        i), the teacher saying the room's unique name."""
        rows, cols = lattice_cells(self.map, spacing, clearance)
        place_of = self.labels[rows, cols].astype(np.int64)
        keep = place_of >= 0
        rows, cols, place_of = rows[keep], cols[keep], place_of[keep]
        return Environment(
            name=self.name,
            map=self.map,
            candidates=self.map.cell_to_world(rows, cols).reshape(-1, 2),
            place_of=place_of,
            place_names=self.room_names,
            words=[[self.room_names[p]] for p in place_of],
            start=start,
            info={"source": self.name, "footprint_m2": self.footprint_m2, "attempt": self.attempt},
        )

    def save(self, yaml_path: str | Path) -> tuple[Path, Path]:
        """Write the map (``map_server`` YAML + PGM) and a labels file beside it
        (``<stem>.labels.yaml`` with a PNG of the rooms), readable by
        :func:`spcoae_torch.envs.load_environment`. Returns the two YAML paths."""
        from spcoae_torch.envs.labels import save_labels

        yaml_path = Path(yaml_path)
        self.map.save(yaml_path)
        labels_path = yaml_path.with_name(yaml_path.stem + ".labels.yaml")
        save_labels(labels_path, self.labels, self.room_names, map_yaml=yaml_path)
        return yaml_path, labels_path


# ---------------------------------------------------------------------- public entry points
def generate_home(
    seed: int = 0,
    n_rooms: int | None = None,
    resolution: float = 0.05,
    furniture: bool = True,
) -> GeneratedHome:
    """A seeded procedural home (see the module's doc).

    Args:
        seed: the seed; the same seed gives the same home.
        n_rooms: rooms including the entrance and the corridor, 6 to 12 (default: drawn from
            6 to 10).
        resolution: metres per cell, 0.02 to 0.2 (0.05 as gmapping's default, 0.1 as the
            SIGVerse maps).
        furniture: put beds, sofas, counters and baths against the outer walls.

    Raises:
        EnvError: for arguments out of range.
    """
    _check_resolution(resolution)
    if n_rooms is not None and not 6 <= int(n_rooms) <= 12:
        raise EnvError(f"a home has 6 to 12 rooms, got n_rooms={n_rooms}")

    def draw(rng: np.random.Generator) -> tuple[_Layout, float]:
        count = int(n_rooms) if n_rooms is not None else int(rng.integers(6, 11))
        return _home_layout(rng, count, resolution, furniture)

    return _generate(f"default:{seed}", seed, draw, resolution, area_range=(60.0, 150.0))


def generate_office(
    seed: int = 0, n_rooms: int = 50, resolution: float = 0.1, furniture: bool = False
) -> GeneratedHome:
    """A seeded office floor for scaling benchmarks: ``n_rooms`` rooms (offices, meeting
    rooms, toilets, a kitchenette, storage, corridors and a lobby) in wings off a spine
    corridor.

    Args:
        seed: the seed.
        n_rooms: rooms including corridors and the lobby (>= 8).
        resolution: metres per cell.
        furniture: put desks against the outer walls of offices.
    """
    _check_resolution(resolution)
    if int(n_rooms) < 8:
        raise EnvError(f"an office floor has at least 8 rooms, got n_rooms={n_rooms}")

    def draw(rng: np.random.Generator) -> tuple[_Layout, float]:
        return _office_layout(rng, int(n_rooms), resolution, furniture)

    return _generate(f"office:{seed}", seed, draw, resolution, area_range=None)


def generate_flat6(
    seed: int = 0, resolution: float = 0.05, furniture: bool = True
) -> GeneratedHome:
    """A seeded six-area flat like the paper's real room of Experiment II (about 8 m x 9.4 m,
    74 m², six areas, 53 candidates): a band of walled private rooms (bathroom, toilet,
    bedroom, each with a door) along one end, and an open-plan space (kitchen and dining room
    side by side, the living room across the other end) with no walls between its areas.
    Every area is at least 2.1 m across, so the candidate rule leaves each one a candidate. A
    furnished flat has 46 to 58 candidates at the 0.8 m lattice and 0.5 m clearance (about 51
    on average; a draw outside that range is redrawn); an empty one has about 60.

    Args:
        seed: the seed; the same seed gives the same flat.
        resolution: metres per cell, 0.02 to 0.15 (the doors need at least three cells of
            wall on each side).
        furniture: a bed, a bathtub, a toilet bowl, a kitchen counter, a dining table, and in
            the living room a sofa, a low table and a TV stand.

    Raises:
        EnvError: for arguments out of range.
    """
    _check_resolution(resolution)
    if resolution > 0.15:
        raise EnvError(f"a six-area flat needs a resolution of at most 0.15 m, got {resolution}")

    def draw(rng: np.random.Generator) -> tuple[_Layout, float]:
        return _flat6_layout(rng, resolution, furniture)

    return _generate(
        f"flat6:{seed}",
        seed,
        draw,
        resolution,
        area_range=FLAT6_AREA_RANGE,
        candidates_range=FLAT6_CANDIDATES if furniture else None,
    )


# ---------------------------------------------------------------------- layouts
def _home_layout(
    rng: np.random.Generator, n_rooms: int, res: float, furniture: bool
) -> tuple[_Layout, float]:
    extras = list(_EXTRA_KINDS[:2]) + list(rng.permutation(_EXTRA_KINDS[2:]))
    kinds = list(_BASE_KINDS) + extras[: n_rooms - len(_BASE_KINDS)]
    banded = [k for k in kinds if k not in ("entrance", "corridor")]
    public = [k for k in banded if k in _PUBLIC]
    private = [k for k in banded if k not in _PUBLIC]
    rng.shuffle(private)
    area = NOMINAL_AREA
    while (
        sum(area[k] for k in private) - sum(area[k] for k in public) > area["bedroom"]
        and private.count("bedroom") > 1
    ):
        private.remove("bedroom")
        public.append("bedroom")
    _neighbour_wet_rooms(private)

    depth_pub = rng.uniform(3.2, 4.2)
    depth_pri = rng.uniform(2.7, 3.6)
    hall = rng.uniform(1.9, 2.3)
    entrance = rng.uniform(2.1, 2.6)

    def widths(band: list[str], depth: float) -> np.ndarray:
        w = [max(MIN_ROOM_WIDTH, area[k] / depth) for k in band]
        return np.array([min(x, 2.6) if k in _SMALL else x for k, x in zip(band, w, strict=True)])

    w_pub, w_pri = widths(public, depth_pub), widths(private, depth_pri)
    length = max(w_pub.sum(), w_pri.sum(), entrance + MIN_ROOM_WIDTH)
    total_depth = depth_pub + hall + depth_pri
    target = float(np.clip(rng.uniform(10.0 * n_rooms, 10.0 * n_rooms + 25.0), 60.0, 150.0))
    length = max(length, target / total_depth)
    w_pub, w_pri = _stretch(public, w_pub, length), _stretch(private, w_pri, length)

    cells = _Cells(res)
    d_pub, d_hall, d_pri = cells(depth_pub), cells(hall), cells(depth_pri)
    n_len = cells(length)
    layout = _Layout()
    hall_rows = (d_pub, d_pub + d_hall)
    e_cells = cells(entrance)
    i_entrance = layout.add("entrance", _Rect(*hall_rows, 0, e_cells))
    i_corridor = layout.add("corridor", _Rect(*hall_rows, e_cells, n_len))
    layout.doors.append((i_entrance, i_corridor, rng.uniform(0.9, 1.2)))
    band_rows = {"public": (0, d_pub), "private": (d_pub + d_hall, d_pub + d_hall + d_pri)}
    for band, kinds_in, w in (("public", public, w_pub), ("private", private, w_pri)):
        edges = _edges(w, n_len, cells)
        outer_top = band == "public"
        ids = [
            layout.add(kind, _Rect(*band_rows[band], int(edges[j]), int(edges[j + 1])))
            for j, kind in enumerate(kinds_in)
        ]
        _band_doors(layout, rng, ids, (i_entrance, i_corridor))
        if furniture:
            for i in ids:
                _furnish(layout, rng, i, outer_top, res)
    return layout, n_len * (d_pub + d_hall + d_pri) * res * res


def _flat6_layout(rng: np.random.Generator, res: float, furniture: bool) -> tuple[_Layout, float]:
    """The six-area flat (see :func:`generate_flat6`), rows from the private band down."""
    width = rng.uniform(7.6, 8.4)
    depth = rng.uniform(*FLAT6_AREA_TARGET) / width
    d_private = rng.uniform(2.8, 3.2)
    d_kitchen = rng.uniform(2.6, 3.0)
    w_bath = rng.uniform(2.2, 2.6)
    w_toilet = rng.uniform(MIN_ROOM_WIDTH, 2.3)
    w_kitchen = rng.uniform(3.2, 3.8)
    cells = _Cells(res)
    n_w, n_d = cells(width), cells(depth)
    r_open, r_living = cells(d_private), cells(d_private + d_kitchen)
    c_toilet, c_bed, c_dining = cells(w_bath), cells(w_bath + w_toilet), cells(w_kitchen)
    layout = _Layout()
    bath = layout.add("bathroom", _Rect(0, r_open, 0, c_toilet))
    toilet = layout.add("toilet", _Rect(0, r_open, c_toilet, c_bed))
    bed = layout.add("bedroom", _Rect(0, r_open, c_bed, n_w))
    kitchen = layout.add("kitchen", _Rect(r_open, r_living, 0, c_dining))
    dining = layout.add("dining_room", _Rect(r_open, r_living, c_dining, n_w))
    living = layout.add("living_room", _Rect(r_living, n_d, 0, n_w))
    layout.open += [(kitchen, dining), (kitchen, living), (dining, living)]
    for room in (bath, toilet, bed):
        onto = max(
            (kitchen, dining), key=lambda o: _overlap(layout.rects[room], layout.rects[o])[1]
        )
        layout.doors.append((room, onto, rng.uniform(0.8, 0.9)))
    if furniture:
        _furnish_flat6(layout, rng, cells, (bath, toilet, bed, kitchen, dining, living))
    return layout, n_w * n_d * res * res


def _furnish_flat6(
    layout: _Layout, rng: np.random.Generator, cells: _Cells, rooms: Sequence[int]
) -> None:
    """Furniture of the six-area flat, clear of its doors (which lie in the private band's
    wall): everything stands against an outer wall or, in the living room, in the middle."""
    bath, toilet, bed, kitchen, dining, living = (layout.rects[i] for i in rooms)
    m = cells(0.15)

    def put(room: int, r0: int, n_rows: int, c0: int, n_cols: int) -> None:
        layout.furniture.append((room, _Rect(r0, r0 + n_rows, c0, c0 + n_cols)))

    # a bathtub and a toilet bowl against the outer (top) wall, a bed against the side wall
    put(rooms[0], bath.r0 + m, cells(0.75), bath.c0 + m, cells(1.4))
    put(rooms[1], toilet.r0 + m, cells(0.7), (toilet.c0 + toilet.c1 - cells(0.4)) // 2, cells(0.4))
    put(rooms[2], bed.r0 + m, cells(2.0), bed.c1 - m - cells(1.2), cells(1.2))
    # a counter along the kitchen's outer side wall, below the doors' wall
    top = kitchen.r0 + cells(1.0)
    put(rooms[3], top, kitchen.r1 - m - top, kitchen.c0 + m, cells(0.6))
    # a dining table near the middle of the dining room
    rows, cols = cells(0.8), cells(1.4)
    r0 = (dining.r0 + dining.r1 - rows) // 2 + int(rng.integers(-cells(0.2), cells(0.2) + 1))
    c0 = (dining.c0 + dining.c1 - cols) // 2 + int(rng.integers(-cells(0.3), cells(0.3) + 1))
    put(rooms[4], r0, rows, c0, cols)
    # the paper's "low table between the TV and the sofa": TV stand against the outer wall
    lo, hi = living.c0 + cells(1.3), living.c1 - cells(1.3)
    centre = int(rng.integers(lo, max(lo, hi) + 1))
    tv = living.r1 - m - cells(0.45)
    put(rooms[5], tv, cells(0.45), centre - cells(0.6), cells(1.2))
    table = tv - cells(0.7) - cells(0.5)
    put(rooms[5], table, cells(0.5), centre - cells(0.5), cells(1.0))
    sofa = table - cells(0.35) - cells(0.85)
    put(rooms[5], max(sofa, living.r0), cells(0.85), centre - cells(0.95), cells(1.9))


def _office_layout(
    rng: np.random.Generator, n_rooms: int, res: float, furniture: bool
) -> tuple[_Layout, float]:
    n_wings = max(1, math.ceil(math.sqrt(n_rooms / 8)))
    n_band_rooms = n_rooms - n_wings - 2  # wing corridors, spine, lobby
    bands = 2 * n_wings
    per_band = [
        n_band_rooms // bands + (1 if b < n_band_rooms % bands else 0) for b in range(bands)
    ]
    if min(per_band) < 1:
        raise EnvError(f"too few rooms ({n_rooms}) for an office floor of {n_wings} wings")
    depth = [rng.uniform(4.0, 5.0) for _ in range(bands)]
    corridor = [rng.uniform(2.0, 2.4) for _ in range(n_wings)]
    widths = [rng.uniform(3.0, 4.5, size=n) for n in per_band]
    length = max(float(w.sum()) for w in widths)
    spine = rng.uniform(2.2, 2.6)
    cells = _Cells(res)
    n_len, n_spine = cells(length), cells(spine)
    layout = _Layout()
    rows, row = [], 0
    for wing in range(n_wings):
        north = (row, row + cells(depth[2 * wing]))
        hall = (north[1], north[1] + cells(corridor[wing]))
        south = (hall[1], hall[1] + cells(depth[2 * wing + 1]))
        rows.append((north, hall, south))
        row = south[1]
    lobby_len = cells(rng.uniform(4.0, 5.0))
    i_spine = layout.add("corridor", _Rect(0, row - lobby_len, 0, n_spine))
    i_lobby = layout.add("lobby", _Rect(row - lobby_len, row, 0, n_spine))
    layout.doors.append((i_spine, i_lobby, 1.6))
    for wing, (north, hall, south) in enumerate(rows):
        i_hall = layout.add("corridor", _Rect(*hall, n_spine, n_spine + n_len))
        layout.doors.append((i_spine, i_hall, 1.6))
        for side, band_rows in ((0, north), (1, south)):
            b = 2 * wing + side
            kinds = ["office"] * per_band[b]
            kinds[0] = "meeting_room" if side == 0 else "toilet"
            if wing == 0 and side == 0 and len(kinds) > 1:
                kinds[-1] = "kitchenette"
            if wing == n_wings - 1 and side == 1 and len(kinds) > 1:
                kinds[-1] = "storage"
            w = _stretch(kinds, widths[b], length, big=("office",))
            edges = _edges(w, n_len, cells) + n_spine
            ids = [
                layout.add(kind, _Rect(*band_rows, int(edges[j]), int(edges[j + 1])))
                for j, kind in enumerate(kinds)
            ]
            _band_doors(layout, rng, ids, (i_hall,))
            if furniture:
                for i in ids:
                    _furnish(layout, rng, i, side == 0, res)
    area = (n_spine + n_len) * row * res * res
    return layout, area


# ---------------------------------------------------------------------- layout helpers
class _Cells:
    """Metres to a whole number of cells (at least 1)."""

    def __init__(self, res: float) -> None:
        self.res = res

    def __call__(self, metres: float) -> int:
        return max(1, int(round(metres / self.res)))


def _edges(widths: np.ndarray, n_len: int, cells: _Cells) -> np.ndarray:
    """Cell boundaries ``[n + 1]`` of rooms of the given widths filling ``n_len`` cells."""
    edges = np.rint(np.concatenate([[0.0], np.cumsum(widths)]) / widths.sum() * n_len)
    return edges.astype(np.int64)


def _stretch(
    kinds: Sequence[str], widths: np.ndarray, length: float, big: Sequence[str] | None = None
) -> np.ndarray:
    """Widths grown to sum to ``length``: the extra goes to the big rooms (all if none)."""
    widths = np.asarray(widths, dtype=np.float64).copy()
    extra = length - widths.sum()
    if extra <= 0:
        return widths
    big = big or ("living_room", "bedroom", "dining_room", "kitchen")
    mask = np.array([k in big for k in kinds])
    if not mask.any():
        mask[:] = True
    widths[mask] += extra * widths[mask] / widths[mask].sum()
    return widths


def _neighbour_wet_rooms(private: list[str]) -> None:
    """Put the bathroom next to the washroom (in place) when the home has both."""
    if "bathroom" in private and "washroom" in private:
        private.remove("bathroom")
        private.insert(private.index("washroom") + 1, "bathroom")


def _band_doors(
    layout: _Layout, rng: np.random.Generator, ids: Sequence[int], halls: Sequence[int]
) -> None:
    """Doors for a band of rooms: each onto the hall room it shares the most wall with; a
    bathroom beside a washroom opens onto it; neighbouring living rooms open wide."""
    kinds = layout.kinds
    for j, i in enumerate(ids):
        left = ids[j - 1] if j > 0 else None
        if kinds[i] == "bathroom" and left is not None and kinds[left] == "washroom":
            layout.doors.append((left, i, rng.uniform(0.75, 0.85)))
            continue
        hall = max(halls, key=lambda h: _overlap(layout.rects[i], layout.rects[h])[1])
        layout.doors.append((i, hall, rng.uniform(0.8, 0.9)))
        if left is not None and kinds[i] in _PUBLIC and kinds[left] in _PUBLIC:
            layout.doors.append((left, i, rng.uniform(1.2, 1.8)))


def _furnish(
    layout: _Layout, rng: np.random.Generator, i: int, outer_top: bool, res: float
) -> None:
    """One piece of furniture against the outer wall of room ``i`` (by its kind)."""
    rect = layout.rects[i]
    width_m = (rect.c1 - rect.c0) * res
    depth_m = (rect.r1 - rect.r0) * res
    sizes = {  # (along the wall, out from the wall) in metres
        "bedroom": (1.0, 2.0) if depth_m >= 3.9 else (2.0, 1.0),
        "living_room": (min(2.0, width_m - 1.4), 0.8),
        "kitchen": (width_m - 0.8, 0.6),
        "bathroom": (0.75, 1.4),
        "washroom": (0.8, 0.5),
        "office": (min(1.6, width_m - 1.4), 0.7),
    }
    if layout.kinds[i] not in sizes:
        return
    along, out = sizes[layout.kinds[i]]
    if along < 0.4 or out > depth_m - 1.9:
        return
    n_along, n_out = max(1, int(round(along / res))), max(1, int(round(out / res)))
    margin = max(2, int(round(0.15 / res)))
    free_cols = (rect.c1 - rect.c0) - 2 * margin - n_along
    if free_cols < 0:
        return
    c0 = rect.c0 + margin + int(rng.integers(0, free_cols + 1))
    r0 = rect.r0 + margin if outer_top else rect.r1 - margin - n_out
    layout.furniture.append((i, _Rect(r0, r0 + n_out, c0, c0 + n_along)))


def _overlap(a: _Rect, b: _Rect) -> tuple[tuple[str, int, int, int] | None, int]:
    """The wall two touching rectangles share: ``(("h" | "v", line, lo, hi), length)``."""
    if a.r1 == b.r0 or b.r1 == a.r0:
        lo, hi = max(a.c0, b.c0), min(a.c1, b.c1)
        if hi > lo:
            return ("h", a.r1 if a.r1 == b.r0 else a.r0, lo, hi), hi - lo
    if a.c1 == b.c0 or b.c1 == a.c0:
        lo, hi = max(a.r0, b.r0), min(a.r1, b.r1)
        if hi > lo:
            return ("v", a.c1 if a.c1 == b.c0 else a.c0, lo, hi), hi - lo
    return None, 0


# ---------------------------------------------------------------------- rasterising
def _rasterise(
    layout: _Layout, res: float, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, list[int]]:
    """``(grid [H, W] int8, labels [H, W] int16, failed doors)`` of a layout, with an unknown
    margin around the footprint."""
    t = max(1, int(round(WALL_THICKNESS / res)))
    pad = max(t + 2, int(round(0.5 / res)))
    height = max(r.r1 for r in layout.rects)
    width = max(r.c1 for r in layout.rects)
    tiles = np.full((height + 2 * pad, width + 2 * pad), -1, dtype=np.int16)
    for i, r in enumerate(layout.rects):
        tiles[r.r0 + pad : r.r1 + pad, r.c0 + pad : r.c1 + pad] = i
    boundary = np.zeros(tiles.shape, dtype=bool)
    right = tiles[:, :-1] != tiles[:, 1:]
    down = tiles[:-1, :] != tiles[1:, :]
    for a, b in layout.open:  # no wall between the areas of an open-plan space
        for diff, one, two in (
            (right, tiles[:, :-1], tiles[:, 1:]),
            (down, tiles[:-1, :], tiles[1:, :]),
        ):
            diff &= ~(((one == a) & (two == b)) | ((one == b) & (two == a)))
    boundary[:, :-1] |= right
    boundary[:-1, :] |= down
    wall = np.zeros_like(boundary)
    h, w = tiles.shape
    for dr in range(t):
        for dc in range(t):
            wall[dr:, dc:] |= boundary[: h - dr, : w - dc]
    failed = []
    margin = t + 2
    for k, (a, b, door_m) in enumerate(layout.doors):
        shared, length = _overlap(layout.rects[a], layout.rects[b])
        n_door = max(2, int(round(door_m / res)))
        room = length - 2 * margin
        if shared is None or room < max(2, int(round(0.7 / res))):
            failed.append(k)
            continue
        n_door = min(n_door, room)
        axis, line, lo, _ = shared
        start = lo + margin + int(rng.integers(0, room - n_door + 1))
        span = slice(start + pad, start + n_door + pad)
        across = slice(line + pad - t - 1, line + pad + t + 1)
        window = (across, span) if axis == "h" else (span, across)
        inside = tiles[window] >= 0
        wall[window] &= ~inside
    grid = np.where(tiles >= 0, FREE, UNKNOWN).astype(np.int8)
    grid[wall] = OCCUPIED
    for _, r in layout.furniture:
        grid[r.r0 + pad : r.r1 + pad, r.c0 + pad : r.c1 + pad] = OCCUPIED
    labels = np.where(grid == FREE, tiles, -1).astype(np.int16)
    return grid, labels, failed


def _generate(
    name: str,
    seed: int,
    draw: Callable[[np.random.Generator], tuple[_Layout, float]],
    res: float,
    area_range: tuple[float, float] | None,
    candidates_range: tuple[int, int] | None = None,
) -> GeneratedHome:
    """Draw layouts from sub-seeds ``(seed, 0), (seed, 1)...`` until one passes the checks."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise EnvError(f"the seed must be an integer >= 0, got {seed!r}")
    problems = []
    for attempt in range(_MAX_ATTEMPTS):
        rng = np.random.default_rng([int(seed), attempt])
        layout, footprint = draw(rng)
        grid, labels, failed = _rasterise(layout, res, rng)
        turns = int(rng.integers(4))
        grid, labels = np.rot90(grid, turns), np.rot90(labels, turns)
        if rng.random() < 0.5:
            grid, labels = grid[:, ::-1], labels[:, ::-1]
        h, w = grid.shape
        occupancy = OccupancyMap(
            grid=np.ascontiguousarray(grid),
            resolution=res,
            origin=(-(w // 2) * res, -(h // 2) * res, 0.0),
        )
        labels = np.ascontiguousarray(labels)
        problem = _check(
            occupancy, labels, len(layout.kinds), failed, footprint, area_range, candidates_range
        )
        if problem is None:
            return GeneratedHome(
                name=name,
                seed=int(seed),
                map=occupancy,
                labels=labels,
                room_names=unique_names(layout.kinds),
                room_kinds=list(layout.kinds),
                footprint_m2=float(footprint),
                attempt=attempt,
            )
        problems.append(problem)
    raise EnvError(f"{name}: no valid layout in {_MAX_ATTEMPTS} draws ({problems[-1]})")


def _check(
    occupancy: OccupancyMap,
    labels: np.ndarray,
    n_rooms: int,
    failed_doors: list[int],
    footprint: float,
    area_range: tuple[float, float] | None,
    candidates_range: tuple[int, int] | None = None,
) -> str | None:
    """Why a drawn layout is unusable, or None when it is fine."""
    if failed_doors:
        return f"{len(failed_doors)} door(s) did not fit"
    if area_range is not None and not area_range[0] <= footprint <= area_range[1]:
        return f"footprint {footprint:.1f} m2 out of {area_range}"
    graph = TravelGraph(occupancy.free)
    if np.unique(graph.components).size != 1:
        return "the free space is not connected"
    rows, cols = lattice_cells(occupancy)
    rooms = np.bincount(labels[rows, cols][labels[rows, cols] >= 0], minlength=n_rooms)
    if (rooms == 0).any():
        return f"{int((rooms == 0).sum())} room(s) without a candidate"
    if candidates_range is not None and not (
        candidates_range[0] <= int(rooms.sum()) <= candidates_range[1]
    ):
        return f"{int(rooms.sum())} candidates, out of {candidates_range}"
    return None


def _check_resolution(resolution: float) -> None:
    if not isinstance(resolution, (int, float)) or not 0.02 <= resolution <= 0.2:
        raise EnvError(f"the resolution must lie in [0.02, 0.2] m per cell, got {resolution!r}")
