"""An environment: a map, its candidate points, and the ground truth at each candidate."""

from __future__ import annotations

import string
import warnings
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from spcoae_torch.envs.errors import EnvError
from spcoae_torch.envs.occupancy import OccupancyMap
from spcoae_torch.envs.travel import (
    node_at,
    nodes_at,
    travel_costs,
    travel_graph,
    travel_path,
)

if TYPE_CHECKING:
    from spcoae_torch.envs.teacher import Teacher


class EnvironmentWarning(UserWarning):
    """Something was left out while building an environment (a candidate or a place)."""


@dataclass(eq=False)
class Environment:
    """Where the robot explores, and what is true there.

    Building one checks the shapes, checks that :attr:`start` is on a free cell, and leaves
    out, with an :class:`EnvironmentWarning`, every candidate that cannot be reached from the
    start and every place left with no candidate (places are then renumbered in order; what
    was left out is listed in :attr:`info`).

    Attributes:
        name: a short name (``default:0``, ``3LDK_01``, a map's file name).
        map: the occupancy map.
        candidates: ``[A, 2]`` float64 world coordinates (metres) of the candidate points.
        place_of: ``[A]`` int64, the ground-truth place of each candidate; the ideal
            spatial concept C and position distribution i (one to one, as in Experiment I).
        place_names: ``[L]`` the names of the places (unique).
        words: ``[A]`` the words a person says at each candidate (a list of str each).
        start: ``[2]`` where the robot starts; default: the first candidate of the connected
            part of the map that holds the most candidates (usually the first candidate).
        extras: other per-candidate values, name -> ``[A]`` sequence (e.g. ``features_path``).
        info: a free-form record of the source and of what was left out.
        ground_truth: whether ``place_of`` is a ground truth to score learning against
            (``False`` for a map without labels: one place where nothing is said).
    """

    name: str
    map: OccupancyMap
    candidates: np.ndarray
    place_of: np.ndarray
    place_names: list[str]
    words: list[list[str]]
    start: np.ndarray | None = None
    extras: dict[str, list[Any]] = field(default_factory=dict)
    info: dict[str, Any] = field(default_factory=dict)
    ground_truth: bool = True

    def __post_init__(self) -> None:
        self.candidates = np.asarray(self.candidates, dtype=np.float64).reshape(-1, 2)
        self.place_of = np.asarray(self.place_of, dtype=np.int64).reshape(-1)
        self.place_names = [str(name) for name in self.place_names]
        self.words = [[str(word) for word in words] for words in self.words]
        self.extras = {key: list(values) for key, values in self.extras.items()}
        self.info = dict(self.info)
        n = self.candidates.shape[0]
        self._check_shapes(n)
        self.start = self._pick_start()
        self._drop_unreachable()
        self._drop_empty_places()

    # ------------------------------------------------------------------ building
    def _check_shapes(self, n: int) -> None:
        if n == 0:
            raise EnvError(f"environment {self.name!r} has no candidate point")
        if self.place_of.shape != (n,) or len(self.words) != n:
            raise EnvError(
                f"environment {self.name!r}: {n} candidates but {self.place_of.size} places "
                f"and {len(self.words)} word lists"
            )
        if len(set(self.place_names)) != len(self.place_names):
            raise EnvError(f"environment {self.name!r}: place names repeat: {self.place_names}")
        if self.place_of.min() < 0 or self.place_of.max() >= len(self.place_names):
            raise EnvError(
                f"environment {self.name!r}: place indices must lie in "
                f"0..{len(self.place_names) - 1}"
            )
        for key, values in self.extras.items():
            if len(values) != n:
                raise EnvError(
                    f"environment {self.name!r}: extras[{key!r}] has {len(values)} values for "
                    f"{n} candidates"
                )

    def _pick_start(self) -> np.ndarray:
        if self.start is not None:
            start = np.asarray(self.start, dtype=np.float64).reshape(2)
            node_at(self.map, start, "start")  # raises when not on a free cell
            return start
        nodes = nodes_at(self.map, self.candidates)
        components = travel_graph(self.map).components
        on_map = nodes >= 0
        if not on_map.any():
            raise EnvError(f"environment {self.name!r}: no candidate lies on a free cell")
        comp = np.where(on_map, components[np.maximum(nodes, 0)], -1)
        biggest = np.bincount(comp[on_map]).argmax()
        return self.candidates[int(np.flatnonzero(comp == biggest)[0])].copy()

    def _keep(self, keep: np.ndarray) -> None:
        index = np.flatnonzero(keep)
        self.candidates = self.candidates[index]
        self.place_of = self.place_of[index]
        self.words = [self.words[i] for i in index]
        self.extras = {key: [values[i] for i in index] for key, values in self.extras.items()}

    def _drop_unreachable(self) -> None:
        costs = travel_costs(self.map, self.start, self.candidates)
        lost = ~np.isfinite(costs)
        if not lost.any():
            return
        if lost.all():
            raise EnvError(
                f"environment {self.name!r}: no candidate can be reached from the start "
                f"({self.start[0]:.2f}, {self.start[1]:.2f})"
            )
        points = ", ".join(f"({x:.2f}, {y:.2f})" for x, y in self.candidates[lost][:10])
        warnings.warn(
            f"{self.name}: left out {int(lost.sum())} candidate(s) that cannot be reached from "
            f"the start: {points}{' ...' if lost.sum() > 10 else ''}",
            EnvironmentWarning,
            stacklevel=3,
        )
        self.info["unreachable_candidates"] = self.candidates[lost].tolist()
        self._keep(~lost)

    def _drop_empty_places(self) -> None:
        used = np.unique(self.place_of)
        if used.size == len(self.place_names):
            return
        empty = [name for i, name in enumerate(self.place_names) if i not in set(used.tolist())]
        warnings.warn(
            f"{self.name}: place(s) with no candidate left out: {', '.join(empty)}",
            EnvironmentWarning,
            stacklevel=3,
        )
        self.info.setdefault("places_without_candidates", []).extend(empty)
        renumber = np.full(len(self.place_names), -1, dtype=np.int64)
        renumber[used] = np.arange(used.size)
        self.place_of = renumber[self.place_of]
        self.place_names = [self.place_names[i] for i in used]

    # ------------------------------------------------------------------ queries
    @property
    def n_candidates(self) -> int:
        """A, the number of candidate points."""
        return int(self.candidates.shape[0])

    @property
    def n_places(self) -> int:
        """L, the number of ground-truth places."""
        return len(self.place_names)

    def travel_costs(self, from_xy: Sequence[float] | np.ndarray) -> np.ndarray:
        """``[A]`` float64 travel cost in cells (the paper's unit) from a world point ``[2]``
        to every candidate: the 8-connected shortest path length (diagonal step sqrt 2),
        found by one Dijkstra search; inf for a candidate that cannot be reached."""
        return travel_costs(self.map, np.asarray(from_xy, dtype=np.float64), self.candidates)

    def travel_costs_m(self, from_xy: Sequence[float] | np.ndarray) -> np.ndarray:
        """``[A]`` float64 travel cost in metres (:meth:`travel_costs` times the resolution)."""
        return self.travel_costs(from_xy) * self.map.resolution

    def path(self, from_xy: Sequence[float] | np.ndarray, a: int) -> np.ndarray:
        """``[P, 2]`` world points of a shortest path (networkx A*) from a world point to
        candidate ``a``: the cell centres along it, the last one candidate ``a``'s cell."""
        return travel_path(
            self.map, np.asarray(from_xy, dtype=np.float64), self.candidates[self._index(a)]
        )

    def teacher(self, include: Sequence[str] | Mapping[str, str] = ()) -> Teacher:
        """The default teacher: it says the ground-truth words of a candidate's place (see
        :class:`~spcoae_torch.envs.teacher.Teacher`)."""
        from spcoae_torch.envs.teacher import Teacher

        return Teacher(self, include=include)

    def candidates_of(self, place: int | str) -> np.ndarray:
        """``[n]`` int64 indices of the candidates of one place (by index or name)."""
        if isinstance(place, str):
            if place not in self.place_names:
                raise EnvError(f"environment {self.name!r} has no place {place!r}")
            place = self.place_names.index(place)
        return np.flatnonzero(self.place_of == int(place))

    def summary(self) -> str:
        """A few lines: the map, the candidate count, and the candidates per place."""
        h, w = self.map.shape
        free_m2 = float(self.map.free.sum()) * self.map.resolution**2
        counts = np.bincount(self.place_of, minlength=self.n_places)
        lines = [
            f"{self.name}: {w} x {h} cells at {self.map.resolution:g} m, {free_m2:.1f} m2 free, "
            f"{self.n_candidates} candidates, {self.n_places} places",
            "  " + ", ".join(f"{n}: {c}" for n, c in zip(self.place_names, counts, strict=True)),
        ]
        empty = self.info.get("places_without_candidates")
        if empty:
            lines.append(f"  places with no candidate: {', '.join(empty)}")
        lost = self.info.get("unreachable_candidates")
        if lost:
            lines.append(f"  unreachable candidates left out: {len(lost)}")
        return "\n".join(lines)

    def _index(self, a: int) -> int:
        a = int(a)
        if not 0 <= a < self.n_candidates:
            raise EnvError(
                f"candidate {a} is out of range: environment {self.name!r} has "
                f"{self.n_candidates} candidates"
            )
        return a


def words_by_place(place_words: Sequence[Sequence[str]], place_of: np.ndarray) -> list[list[str]]:
    """``[A]`` word lists: each candidate gets a copy of the words of its place."""
    return [list(place_words[int(p)]) for p in place_of]


def unique_names(names: Sequence[str]) -> list[str]:
    """Make repeated names unique in order of appearance: three ``bedroom`` become
    ``bedroom_A``, ``bedroom_B``, ``bedroom_C``; names that occur once are kept."""
    counts = Counter(names)
    seen: Counter[str] = Counter()
    out = []
    for name in names:
        if counts[name] == 1:
            out.append(name)
            continue
        k = seen[name]
        seen[name] += 1
        suffix = string.ascii_uppercase[k] if k < 26 else str(k + 1)
        out.append(f"{name}_{suffix}")
    return out
