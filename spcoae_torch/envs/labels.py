"""Labels files: the ground-truth places of a ROS map.

A labels file is YAML (or JSON) beside a map::

    map: home.yaml               # optional: the map it belongs to (checked when given)
    image: home.labels.png       # optional: room image, same size as the map; pixel k > 0
                                 #   marks a cell of place k (1-based), 0 marks none
    places:
      - name: kitchen
        words: [kitchen]         # optional, default [name]: what a person says there
        points: [[1.2, -0.4]]    # optional: points of the place in world metres

Every place needs pixels or points. Each candidate takes the place of the labelled cell or
point nearest to it by walking through free cells (for a room image, the candidate's own
cell). Points must fall on the map; a point on a cell that is not free is snapped to the
nearest free one when that lies within :data:`MAX_SNAP` (0.5 m), and refused otherwise.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from PIL import Image, UnidentifiedImageError

from spcoae_torch.envs.errors import LabelsError
from spcoae_torch.envs.occupancy import (
    OCCUPIED,
    UNKNOWN,
    OccupancyMap,
    image_size_problem,
    one_line,
)
from spcoae_torch.envs.travel import geodesic_labels, snap_to_free

#: How far (m) a labelled point on a cell that is not free may be moved to the nearest free
#: cell: a slip beside a wall is; a point deep inside an obstacle or outside the building is
#: refused (the SIGVerse teaching points move at most 0.41 m).
MAX_SNAP = 0.5


@dataclass(eq=False)
class PlaceLabels:
    """The places of a map, from a labels file.

    Attributes:
        names: ``[L]`` place names (unique).
        words: ``[L]`` what a person says in each place.
        seeds: ``[S, 2]`` world points (cell centres or given points) that carry a place.
        seed_place: ``[S]`` int64 place of each seed.
        source: the labels file.
    """

    names: list[str]
    words: list[list[str]]
    seeds: np.ndarray
    seed_place: np.ndarray
    source: Path | None = None

    def assign(self, occupancy: OccupancyMap, candidates: np.ndarray) -> np.ndarray:
        """``[A]`` int64 place of each candidate ``[A, 2]`` (-1 where no seed can be reached)."""
        return geodesic_labels(occupancy, self.seeds, self.seed_place, candidates)


def load_labels(path: str | Path, occupancy: OccupancyMap) -> PlaceLabels:
    """Read a labels file and check it against its map.

    Raises:
        LabelsError: a missing or malformed file, or one that does not match the map (image
            size, place indices, points off the map, a place with no pixel and no point);
            the message names the file.
    """
    path = Path(path)
    if not path.is_file():
        raise LabelsError(f"{path}: labels file not found")
    try:
        meta = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (yaml.YAMLError, UnicodeDecodeError) as error:
        raise LabelsError(f"{path}: not a valid YAML/JSON file ({one_line(error)})") from None
    if not isinstance(meta, dict) or not isinstance(meta.get("places"), list) or not meta["places"]:
        raise LabelsError(f"{path}: a labels file needs a non-empty list 'places'")
    _check_map_name(meta, path, occupancy)
    names, words, points = _read_places(meta["places"], path)
    seeds, seed_place = [], []
    if meta.get("image") is not None:
        cells_xy, cells_place = _read_image(meta["image"], path, occupancy, len(names))
        seeds.append(cells_xy)
        seed_place.append(cells_place)
    for p, pts in enumerate(points):
        if pts.size:
            rows, cols = occupancy.world_to_cell(pts)
            off = ~occupancy.in_bounds(rows, cols)
            if off.any():
                x, y = pts[np.flatnonzero(off)[0]]
                raise LabelsError(
                    f"{path}: point ({x:g}, {y:g}) of place {names[p]!r} lies off the map "
                    f"{occupancy.source or ''}".rstrip()
                )
            seeds.append(_snap_points(occupancy, pts, names[p], path))
            seed_place.append(np.full(len(pts), p, dtype=np.int64))
    all_places = np.concatenate(seed_place) if seed_place else np.zeros(0, dtype=np.int64)
    missing = [names[p] for p in range(len(names)) if p not in set(all_places.tolist())]
    if missing:
        raise LabelsError(
            f"{path}: place(s) with no labelled free cell and no point: {', '.join(missing)}"
        )
    return PlaceLabels(
        names=names,
        words=words,
        seeds=np.concatenate(seeds).reshape(-1, 2),
        seed_place=all_places,
        source=path,
    )


def save_labels(
    path: str | Path,
    labels: np.ndarray,
    names: Sequence[str],
    words: Sequence[Sequence[str]] | None = None,
    map_yaml: str | Path | None = None,
) -> Path:
    """Write a labels file with a room image (PNG beside it, ``<stem>.png``).

    Args:
        path: the labels YAML to write.
        labels: ``[H, W]`` int place per cell, -1 for none.
        names: ``[L]`` place names.
        words: ``[L]`` words per place (default: each place's name).
        map_yaml: the map's YAML, recorded by file name.

    Returns:
        The image's path.
    """
    path = Path(path)
    labels = np.asarray(labels)
    if len(names) > 65534:
        raise LabelsError(f"{path}: at most 65534 places fit a 16-bit label image")
    image_path = path.with_suffix(".png")
    pixels = (labels.astype(np.int64) + 1).clip(0)
    if len(names) < 255:
        Image.fromarray(pixels.astype(np.uint8), mode="L").save(image_path)
    else:
        Image.fromarray(pixels.astype(np.uint16)).save(image_path)
    places = [
        {"name": str(n), "words": [str(w) for w in (words[i] if words else [n])]}
        for i, n in enumerate(names)
    ]
    meta: dict[str, Any] = {}
    if map_yaml is not None:
        meta["map"] = Path(map_yaml).name
    meta["image"] = image_path.name
    meta["places"] = places
    path.write_text(yaml.safe_dump(meta, allow_unicode=True, sort_keys=False), encoding="utf-8")
    return image_path


# ---------------------------------------------------------------------- helpers
def _check_map_name(meta: dict[str, Any], path: Path, occupancy: OccupancyMap) -> None:
    named = meta.get("map")
    if named is None or occupancy.source is None:
        return
    if Path(str(named)).name != occupancy.source.name:
        raise LabelsError(
            f"{path}: the labels are for the map {named!r}, not {occupancy.source.name!r}"
        )


def _read_places(
    places: list[Any], path: Path
) -> tuple[list[str], list[list[str]], list[np.ndarray]]:
    names, words, points = [], [], []
    for k, place in enumerate(places):
        if not isinstance(place, dict) or not isinstance(place.get("name"), str):
            raise LabelsError(f"{path}: places[{k}] must be a mapping with a string 'name'")
        name = place["name"].strip()
        if not name or name in names:
            raise LabelsError(f"{path}: places[{k}] has an empty or repeated name {name!r}")
        said = place.get("words", [name])
        if isinstance(said, str):
            said = said.split()
        if not isinstance(said, list) or not all(
            isinstance(w, str) and w and w == w.strip() for w in said
        ):
            raise LabelsError(
                f"{path}: places[{k}] ({name}): 'words' must be a list of non-empty strings "
                f"without spaces around them, got {said!r}"
            )
        try:
            pts = np.asarray(place.get("points", []), dtype=np.float64).reshape(-1, 2)
        except (TypeError, ValueError):
            raise LabelsError(
                f"{path}: places[{k}] ({name}): 'points' must be a list of [x, y]"
            ) from None
        if not np.isfinite(pts).all():
            raise LabelsError(f"{path}: places[{k}] ({name}): points must be finite")
        names.append(name)
        words.append(list(said))
        points.append(pts)
    return names, words, points


def _snap_points(occupancy: OccupancyMap, points: np.ndarray, name: str, path: Path) -> np.ndarray:
    """``points [P, 2]`` moved to free cells; one farther than :data:`MAX_SNAP` from every
    free cell is a mistake, not a slip beside a wall."""
    snapped, _ = snap_to_free(occupancy, points)
    moved = np.linalg.norm(snapped - points, axis=-1)
    if moved.max() > MAX_SNAP:
        k = int(np.argmax(moved))
        (x, y), (row, col) = points[k], occupancy.world_to_cell(points[k])
        kind = {OCCUPIED: "an occupied", UNKNOWN: "an unknown"}.get(
            int(occupancy.grid[row, col]), "a free but unreachable"
        )
        raise LabelsError(
            f"{path}: point ({x:g}, {y:g}) of place {name!r} lies on {kind} cell, "
            f"{moved[k]:.1f} m from the nearest free cell (a point is moved to it only "
            f"within {MAX_SNAP} m)"
        )
    return snapped


def _read_image(
    image: Any, path: Path, occupancy: OccupancyMap, n_places: int
) -> tuple[np.ndarray, np.ndarray]:
    """World points ``[S, 2]`` of the labelled free cells and their places ``[S]``."""
    if not isinstance(image, str):
        raise LabelsError(f"{path}: 'image' must be a file name, got {image!r}")
    image_path = Path(image)
    if not image_path.is_absolute():
        image_path = path.parent / image_path
    if not image_path.is_file():
        raise LabelsError(f"{path}: the label image {image_path} does not exist")
    problem = image_size_problem(image_path)
    if problem is not None:
        raise LabelsError(f"{path}: the label image {image_path} is damaged: {problem}")
    unreadable = (OSError, UnidentifiedImageError, ValueError, Image.DecompressionBombError)
    try:
        opened = Image.open(image_path)
    except unreadable as error:
        raise _unreadable(path, image_path, error) from None
    with opened:
        width, height = opened.size  # from the header: compared before decoding
        if (height, width) != occupancy.shape:
            raise LabelsError(
                f"{path}: the label image {image_path} is {width} x {height} "
                f"but the map is {occupancy.shape[1]} x {occupancy.shape[0]}"
            )
        try:
            pixels = np.asarray(opened)
        except unreadable as error:
            raise _unreadable(path, image_path, error) from None
    if pixels.ndim != 2:
        raise LabelsError(f"{path}: the label image {image_path} must have one channel")
    pixels = pixels.astype(np.int64)
    if pixels.max() > n_places:
        raise LabelsError(
            f"{path}: the label image marks place {int(pixels.max())} but only {n_places} "
            "places are listed"
        )
    rows, cols = np.nonzero((pixels > 0) & occupancy.free)
    return occupancy.cell_to_world(rows, cols).reshape(-1, 2), pixels[rows, cols] - 1


def _unreadable(path: Path, image_path: Path, error: BaseException) -> LabelsError:
    return LabelsError(f"{path}: cannot read the label image {image_path} ({one_line(error)})")
