"""The SIGVerse 3LDK homes (shared data, read at run time, never copied into the project).

A home folder ``3LDK_NN/`` holds ``map/*.yaml`` (+ its PGM), ``position/<i>.txt`` (teaching
position i: ``x<TAB>y`` then ``sin<TAB>cos``), ``name/per_100/word<i>.txt`` (the words said
there) and ``googlenet_prob/<i>.csv`` (image features, first 150 points). Positions are
mirrored in x against the map: ``x_map = -x - h`` with ``h`` per home in ``homes.json`` beside
the homes. Points come in blocks of 15 consecutive indices, one block per place.

Three modes turn a home into an :class:`~spcoae_torch.envs.environment.Environment`:

- ``grid`` (the paper's Experiment I): candidates on the 0.8 m lattice; each takes the place
  of the teaching position nearest by walking through free cells; each place has its own word
  (its English name, duplicates made unique: ``bedroom_A``, ``bedroom_B``, ``bedroom_C``).
- ``spoken``: the same candidates and places, but the teacher says the recorded Japanese
  words of the place, so the three bedrooms share 寝室 (words and places are many-to-many).
- ``teaching``: the candidates are the teaching positions themselves (snapped), with the words
  recorded at each and ``extras["features_path"]`` (the GoogLeNet CSV, or None).
"""

from __future__ import annotations

import json
import warnings
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from spcoae_torch.envs.candidates import DEFAULT_CLEARANCE, DEFAULT_SPACING, lattice_candidates
from spcoae_torch.envs.environment import (
    Environment,
    EnvironmentWarning,
    unique_names,
    words_by_place,
)
from spcoae_torch.envs.errors import DatasetError, MapError
from spcoae_torch.envs.occupancy import OccupancyMap
from spcoae_torch.envs.travel import geodesic_labels, snap_to_free
from spcoae_torch.paths import data_root_search, sigverse_root

#: The modes of :func:`load_sigverse`.
MODES = ("grid", "spoken", "teaching")
#: Consecutive teaching points per place.
BLOCK_SIZE = 15
#: English names of the words said in the homes (README of the data).
ENGLISH = {
    "玄関": "entrance",
    "廊下": "corridor",
    "リビング": "living_room",
    "ダイニング": "dining_room",
    "キッチン": "kitchen",
    "風呂": "bathroom",
    "洗面所": "washroom",
    "トイレ": "toilet",
    "寝室": "bedroom",
    "物置き": "storeroom",
    "広場": "open_space",
    "東": "east",
    "南": "south",
}


@dataclass(eq=False)
class SigverseHome:
    """One home's raw data, with the coordinate fix applied.

    Attributes:
        name: the folder name, e.g. ``3LDK_01``.
        folder: the home's folder.
        map: its occupancy map.
        x_offset: ``h`` of ``x_map = -x - h``.
        raw_positions: ``[N, 2]`` positions as written in ``position/<i>.txt``.
        positions: ``[N, 2]`` positions in the map frame (after the fix, before snapping).
        snapped: ``[N, 2]`` positions moved onto the map's main free component where needed.
        moved: ``[N]`` bool, which positions snapping moved.
        on_free: ``[N]`` bool, which fixed positions lie on a free cell (before snapping).
        headings: ``[N]`` float64 headings in radians (as recorded, not mirrored).
        words: ``[N]`` the words said at each point.
        block_of: ``[N]`` int64 place (block) of each point.
        place_words: ``[L]`` the words of each place (its most common utterance).
        place_names: ``[L]`` unique English names of the places.
        feature_paths: ``[N]`` the GoogLeNet CSV of each point, or None.
    """

    name: str
    folder: Path
    map: OccupancyMap
    x_offset: float
    raw_positions: np.ndarray
    positions: np.ndarray
    snapped: np.ndarray
    moved: np.ndarray
    on_free: np.ndarray
    headings: np.ndarray
    words: list[list[str]]
    block_of: np.ndarray
    place_words: list[list[str]]
    place_names: list[str]
    feature_paths: list[Path | None]

    @property
    def n_points(self) -> int:
        """N, the number of teaching points."""
        return int(self.positions.shape[0])

    @property
    def free_fraction(self) -> float:
        """The fraction of teaching positions on a free cell after the fix, before snapping."""
        return float(self.on_free.mean())


def is_home_folder(path: Path) -> bool:
    """Whether a folder looks like a SIGVerse home (has ``map/`` and ``position/``)."""
    return (path / "map").is_dir() and (path / "position").is_dir()


def home_folders(root: str | Path | None = None) -> list[Path]:
    """The home folders under the data root (default :func:`spcoae_torch.paths.sigverse_root`),
    sorted by name."""
    root = Path(root) if root is not None else sigverse_root()
    if not root.is_dir():
        raise DatasetError(
            f"{root}: the SIGVerse 3LDK folder does not exist (pass --data-root, set "
            f"SPCOAE_DATA or SPCOAE_SIGVERSE; {data_root_search()})"
        )
    return sorted(p for p in root.iterdir() if p.is_dir() and is_home_folder(p))


def resolve_home(spec: str | Path, data_root: str | Path | None = None) -> Path:
    """A home folder from a path or a name such as ``3LDK_01`` under the data root."""
    path = Path(spec)
    if path.is_dir():
        if not is_home_folder(path):
            raise DatasetError(f"{path}: not a SIGVerse home folder (no map/ and position/)")
        return path
    root = Path(data_root) if data_root is not None else sigverse_root()
    candidate = root / str(spec)
    if candidate.is_dir() and is_home_folder(candidate):
        return candidate
    raise DatasetError(
        f"{spec}: no such SIGVerse home folder (looked in {root}; {data_root_search()})"
    )


def x_offset_of(folder: Path) -> float:
    """``h`` for a home, read from ``homes.json`` beside the home folders."""
    index = folder.parent / "homes.json"
    try:
        homes = json.loads(index.read_text(encoding="utf-8"))["homes"]
        return float(homes[folder.name]["x_offset"])
    except FileNotFoundError:
        raise DatasetError(f"{index}: not found; it gives each home's x_offset") from None
    except (json.JSONDecodeError, KeyError, TypeError, ValueError) as error:
        raise DatasetError(
            f"{index}: no usable homes.{folder.name}.x_offset ({type(error).__name__}: {error})"
        ) from None


def read_home(
    folder: str | Path, x_offset: float | None = None, block_size: int = BLOCK_SIZE
) -> SigverseHome:
    """Read one home: its map, teaching positions (fixed and snapped), words and features.

    Args:
        folder: the home folder, e.g. ``.../sigverse_3ldk/3LDK_01``.
        x_offset: ``h`` of the coordinate fix (default: from ``homes.json``).
        block_size: consecutive points per place.

    Raises:
        DatasetError: a missing or malformed file, named in the message.
    """
    folder = Path(folder)
    if not is_home_folder(folder):
        raise DatasetError(f"{folder}: not a SIGVerse home folder (no map/ and position/)")
    yamls = sorted((folder / "map").glob("*.yaml"))
    if len(yamls) != 1:
        raise DatasetError(f"{folder / 'map'}: expected one map YAML, found {len(yamls)}")
    occupancy = OccupancyMap.load(yamls[0])
    h = x_offset_of(folder) if x_offset is None else float(x_offset)
    indices = _point_indices(folder)
    raw, headings = _read_positions(folder, indices)
    words = [_read_words(folder / "name" / "per_100" / f"word{i}.txt") for i in indices]
    positions = np.stack([-raw[:, 0] - h, raw[:, 1]], axis=1)
    snapped, moved = snap_to_free(occupancy, positions)
    block_of = np.arange(len(indices), dtype=np.int64) // block_size
    n_places = int(block_of.max()) + 1
    place_words = [
        _most_common([words[i] for i in np.flatnonzero(block_of == p)]) for p in range(n_places)
    ]
    features = [folder / "googlenet_prob" / f"{i}.csv" for i in indices]
    return SigverseHome(
        name=folder.name,
        folder=folder,
        map=occupancy,
        x_offset=h,
        raw_positions=raw,
        positions=positions,
        snapped=snapped,
        moved=moved,
        on_free=occupancy.is_free(positions),
        headings=headings,
        words=words,
        block_of=block_of,
        place_words=place_words,
        place_names=unique_names([english_name(w) for w in place_words]),
        feature_paths=[p if p.is_file() else None for p in features],
    )


def load_sigverse(
    folder: str | Path,
    mode: str = "grid",
    spacing: float = DEFAULT_SPACING,
    clearance: float = DEFAULT_CLEARANCE,
    start: Sequence[float] | None = None,
    x_offset: float | None = None,
    data_root: str | Path | None = None,
) -> Environment:
    """A SIGVerse home as an environment, in one of :data:`MODES` (see the module's doc).

    Args:
        folder: the home folder, or its name under ``data_root``.
        mode: ``grid``, ``spoken`` or ``teaching``.
        spacing, clearance: the candidate rule (grid and spoken modes).
        start: ``[2]`` where the robot starts (default: the first candidate).
        x_offset: overrides ``homes.json``.
        data_root: where to look for a home given by name (default: ``sigverse_root()``).
    """
    if mode not in MODES:
        raise DatasetError(f"unknown SIGVerse mode {mode!r}; choose one of {', '.join(MODES)}")
    home = read_home(resolve_home(folder, data_root), x_offset=x_offset)
    info = {
        "source": str(home.folder),
        "mode": mode,
        "teaching_points": home.n_points,
        "teaching_on_free_before_snap": home.free_fraction,
        "teaching_snapped": int(home.moved.sum()),
        "teaching_positions": home.snapped.tolist(),
        "teaching_places": [home.place_names[b] for b in home.block_of],
    }
    if mode == "teaching":
        return Environment(
            name=home.name,
            map=home.map,
            candidates=home.snapped,
            place_of=home.block_of,
            place_names=home.place_names,
            words=home.words,
            start=start,
            extras={
                "features_path": home.feature_paths,
                "heading": home.headings.tolist(),
                "teaching_index": list(range(home.n_points)),
            },
            info=info,
        )
    candidates = lattice_candidates(home.map, spacing=spacing, clearance=clearance)
    if candidates.size == 0:
        raise MapError(
            f"{home.map.source}: no candidate point (spacing {spacing}, clearance {clearance})"
        )
    place_of = geodesic_labels(home.map, home.snapped, home.block_of, candidates)
    unassigned = place_of < 0
    if unassigned.any():
        warnings.warn(
            f"{home.name}: left out {int(unassigned.sum())} candidate(s) that no teaching "
            "position reaches through free cells",
            EnvironmentWarning,
            stacklevel=2,
        )
        info["candidates_without_place"] = candidates[unassigned].tolist()
        candidates, place_of = candidates[~unassigned], place_of[~unassigned]
    if mode == "grid":
        words = words_by_place([[name] for name in home.place_names], place_of)
    else:
        words = words_by_place(home.place_words, place_of)
    return Environment(
        name=home.name,
        map=home.map,
        candidates=candidates,
        place_of=place_of,
        place_names=home.place_names,
        words=words,
        start=start,
        info=info,
    )


def english_name(words: Sequence[str]) -> str:
    """One place name from the Japanese words of a place (``玄関 廊下`` -> ``entrance_corridor``);
    a word with no known translation is kept as it is."""
    return "_".join(ENGLISH.get(word, word) for word in words) or "unnamed"


# ---------------------------------------------------------------------- files
def _point_indices(folder: Path) -> list[int]:
    positions = {int(p.stem) for p in (folder / "position").glob("*.txt") if p.stem.isdigit()}
    words_dir = folder / "name" / "per_100"
    words = {int(p.stem[4:]) for p in words_dir.glob("word*.txt") if p.stem[4:].isdigit()}
    if not positions:
        raise DatasetError(f"{folder / 'position'}: no teaching position files <i>.txt")
    if positions != words:
        raise DatasetError(
            f"{folder}: position/<i>.txt and name/per_100/word<i>.txt disagree on the points "
            f"(only positions: {sorted(positions - words)[:5]}, only words: "
            f"{sorted(words - positions)[:5]})"
        )
    indices = sorted(positions)
    if indices != list(range(len(indices))):
        raise DatasetError(f"{folder / 'position'}: point indices are not 0..{len(indices) - 1}")
    return indices


def _read_positions(folder: Path, indices: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
    xy = np.empty((len(indices), 2))
    headings = np.empty(len(indices))
    for k, i in enumerate(indices):
        path = folder / "position" / f"{i}.txt"
        try:
            lines = path.read_text(encoding="utf-8").split("\n")
            xy[k] = [float(v) for v in lines[0].split()[:2]]
            sin, cos = (float(v) for v in lines[1].split()[:2])
        except (ValueError, IndexError) as error:
            raise DatasetError(f"{path}: expected 'x<TAB>y' then 'sin<TAB>cos' ({error})") from None
        headings[k] = np.arctan2(sin, cos)
    return xy, headings


def _read_words(path: Path) -> list[str]:
    try:
        return path.read_text(encoding="utf-8").split()
    except UnicodeDecodeError as error:
        raise DatasetError(f"{path}: not UTF-8 text ({error})") from None


def _most_common(utterances: Sequence[list[str]]) -> list[str]:
    counts = Counter(tuple(words) for words in utterances)
    return list(counts.most_common(1)[0][0])
