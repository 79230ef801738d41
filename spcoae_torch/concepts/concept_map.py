"""A concept map: what a run learned, as one file a robot can use (``docs/concept_map.md``).

The file (YAML; its JSON Schema is ``docs/concept_map.schema.json``) holds the map the concepts
were learned on and, for each spatial concept C = l, its weight π_l, its word distribution W_l
(every word of the vocabulary with its probability W_ls and its PMI) and its position
distributions: the weights φ_lk of the position distributions i = k it links to, each with its
mean μ_k and covariance Σ_k in the map frame (metres). These are the posterior means of Θ
(Appendix A.4) of one particle (the best) or of every particle, each concept's weight then
multiplied by its particle's weight.

The queries use numpy only (no particle, no torch), with Θ plugged in:

- :meth:`ConceptMap.where`: where would a person mean by the words S (a bag, ``S_s`` counts)?

  p(C = l | S) ∝ π_l Π_s W_ls^{S_s}
  p(x | S) = Σ_l p(C = l | S) Σ_k φ_lk N(x | μ_k, Σ_k)

  the goal is the mode of p(x | S) on a free cell a robot can reach from the map's main free
  space (snapped there when the mode itself is not), with the map's candidate points ranked
  by p(x_a | S) / Σ_a' p(x_a' | S);
- :meth:`ConceptMap.what`: what is this place?

  p(C = l | x) ∝ π_l Σ_k φ_lk N(x | μ_k, Σ_k),  p(i = k | x) ∝ (Σ_l π_l φ_lk) N(x | μ_k, Σ_k)
  p(s | x) = Σ_l p(C = l | x) W_ls,  PMI(s; x) = log p(s | x) − log p(s),  p(s) = Σ_l π_l W_ls.

Concepts and position distributions that no observation was assigned to are identical under
the weak-limit prior (same π_l, the prior's W_l, uniform φ_l; the NIW prior's μ and Σ), so
each particle's unobserved ones are merged into one entry whose weight is their sum: the
file's predictive is exactly the particle's, with every one of its L concepts and K position
distributions.
"""

from __future__ import annotations

import difflib
import json
import math
from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from spcoae_torch.concept_file import (
    FORMAT,
    VERSION,
    ConceptMapError,
    plain,
    read_document,
    write_document,
)
from spcoae_torch.envs import EnvError, OccupancyMap, load_environment
from spcoae_torch.envs.travel import snap_to_free

#: Points per block when a density is evaluated over many points (memory: block · P values).
BLOCK = 8192


def _check_top(top: Any) -> None:
    """``top`` (how many entries an answer lists) must be an int >= 1."""
    if isinstance(top, bool) or not isinstance(top, int | np.integer) or top < 1:
        raise ConceptMapError(f"top must be an int >= 1, got {top!r}")


class UnknownWordError(ConceptMapError, KeyError):
    """A word the run never heard; :attr:`closest` lists the known words nearest to it."""

    def __init__(self, word: str, closest: Sequence[str], vocabulary: Sequence[str]) -> None:
        self.word, self.closest = word, list(closest)
        if self.closest:
            hint = "closest known words: " + ", ".join(self.closest)
        else:
            shown = ", ".join(list(vocabulary)[:20]) + (" ..." if len(vocabulary) > 20 else "")
            hint = f"known words: {shown}" if vocabulary else "no word was heard at all"
        super().__init__(f"the word {word!r} was never heard in this run; {hint}")

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0])


class OffMapError(ConceptMapError):
    """A position outside the map the concepts were learned on."""


@dataclass(frozen=True)
class Frame:
    """The map frame of a concept map: the grid's placement, as in a ROS map YAML.

    Attributes:
        resolution: metres per cell.
        origin: ``[3]`` ``(x, y, yaw)`` of the lower-left corner of the lower-left cell.
        width, height: the grid's size in cells.
    """

    resolution: float
    origin: tuple[float, float, float]
    width: int
    height: int

    def contains(self, xy: np.ndarray) -> np.ndarray:
        """``[...]`` bool: whether each world point ``[..., 2]`` lies on the grid."""
        xy = np.asarray(xy, dtype=np.float64)
        x0, y0, yaw = self.origin
        dx, dy = xy[..., 0] - x0, xy[..., 1] - y0
        c, s = math.cos(yaw), math.sin(yaw)
        u, v = (c * dx + s * dy) / self.resolution, (-s * dx + c * dy) / self.resolution
        return (u >= 0) & (u < self.width) & (v >= 0) & (v < self.height)

    def matches(self, occupancy: OccupancyMap) -> bool:
        """Whether ``occupancy`` is a grid of this frame (same size, resolution, origin)."""
        return (
            occupancy.shape == (self.height, self.width)
            and math.isclose(occupancy.resolution, self.resolution, rel_tol=1e-9)
            and np.allclose(occupancy.origin, self.origin, atol=1e-9)
        )


@dataclass(frozen=True)
class Where:
    """The answer of :meth:`ConceptMap.where`.

    Attributes:
        words: the words asked about.
        goal: ``[2]`` where to go: the mode of p(x | S) on a free, reachable cell.
        mode: ``[2]`` the mode of p(x | S) itself (``goal`` unless it was snapped).
        snapped: whether the mode was off the reachable free space and moved to ``goal``.
        density: p(goal | S) (per square metre).
        concept: the concept most probable given the words: ``{"id", "probability"}``.
        concepts: the most probable concepts, p(C | S), best first.
        position_distribution: the position distribution the goal belongs to most:
            ``{"id", "probability"}`` with p(i = k | goal, S).
        candidates: the ``top`` candidate points of the map by p(x_a | S) normalised over the
            candidates: ``{"index", "position", "probability"}``, best first.
    """

    words: list[str]
    goal: np.ndarray
    mode: np.ndarray
    snapped: bool
    density: float
    concept: dict[str, Any]
    concepts: list[dict[str, Any]]
    position_distribution: dict[str, Any]
    candidates: list[dict[str, Any]]

    def to_dict(self) -> dict[str, Any]:
        """Plain data (lists and numbers), e.g. for JSON."""
        return {
            "words": list(self.words),
            "goal": [float(v) for v in self.goal],
            "mode": [float(v) for v in self.mode],
            "snapped": self.snapped,
            "density": self.density,
            "concept": dict(self.concept),
            "concepts": [dict(c) for c in self.concepts],
            "position_distribution": dict(self.position_distribution),
            "candidates": [dict(c) for c in self.candidates],
        }


@dataclass(frozen=True)
class What:
    """The answer of :meth:`ConceptMap.what` at one position.

    Attributes:
        position: ``[2]`` the position asked about.
        free: whether it lies on a free cell (``None`` when no occupancy grid is at hand).
        words: every word (or the ``top``) with p(s | x) and PMI(s; x), most probable first.
        concept / concepts: the most probable concept and the best ones, p(C | x).
        position_distribution / position_distributions: the same for p(i | x).
    """

    position: np.ndarray
    free: bool | None
    words: list[dict[str, Any]]
    concept: dict[str, Any]
    concepts: list[dict[str, Any]]
    position_distribution: dict[str, Any]
    position_distributions: list[dict[str, Any]]

    def to_dict(self) -> dict[str, Any]:
        """Plain data (lists and numbers), e.g. for JSON."""
        return {
            "position": [float(v) for v in self.position],
            "free": self.free,
            "words": [dict(w) for w in self.words],
            "concept": dict(self.concept),
            "concepts": [dict(c) for c in self.concepts],
            "position_distribution": dict(self.position_distribution),
            "position_distributions": [dict(p) for p in self.position_distributions],
        }


class ConceptMap:
    """A concept map read from its document (the parsed YAML, see ``docs/concept_map.md``).

    Args:
        document: the file's content as plain data; it is checked, and kept as it is
            (:meth:`to_dict`, :meth:`save` write it back unchanged).
        occupancy: the occupancy grid of the map, for snapping goals to free space; default:
            loaded on first use from the file's ``map`` section (its ``yaml``, else its
            ``environment``) and checked against the frame.
        path: the file it was read from (named in error messages).

    Arrays (M concepts, P position distributions, G words, A candidates): :attr:`weights`
    ``[M]`` π, :attr:`word_probabilities` ``[M, G]`` W, :attr:`phi` ``[M, P]`` φ (zero where a
    concept does not list a distribution), :attr:`means` ``[P, 2]``, :attr:`covariances`
    ``[P, 2, 2]``, :attr:`candidates` ``[A, 2]``.

    Raises:
        ConceptMapError: a missing or malformed field, naming it.
    """

    def __init__(
        self,
        document: Mapping[str, Any],
        *,
        occupancy: OccupancyMap | None = None,
        path: str | Path | None = None,
    ) -> None:
        self.path = Path(path) if path is not None else None
        self.document = plain(document)
        where = str(self.path) if self.path is not None else "concept map"
        self._parse(_Reader(self.document, where))
        self._occupancy = occupancy
        if occupancy is not None:
            self._check_frame(occupancy, "the occupancy grid given")

    # ------------------------------------------------------------------ files
    @classmethod
    def load(cls, path: str | Path, occupancy: OccupancyMap | None = None) -> ConceptMap:
        """Read a concept-map file: YAML, or the same document as JSON (a ``.json`` file,
        which reads about ten times faster: a weighted map of a hundred particles).

        Raises:
            ConceptMapError: a file that is missing, not YAML, or not a concept map.
        """
        path = Path(path)
        document = read_document(path)
        return cls(document, occupancy=occupancy, path=path)

    @classmethod
    def from_run(cls, run: str | Path, particle: str = "best") -> ConceptMap:
        """The concept map of the run kept in the folder ``run`` as of its last checkpoint,
        from its ``particle``\\ s: ``best`` (the particle whose Θ has the largest posterior
        mass, the summed weight of its copies) or ``weighted`` (every distinct particle,
        weighted). Needs torch (the particles); the map it gives does not.

        Raises:
            UserError: no run in ``run``, or a run without a checkpoint.
        """
        from spcoae_torch.concepts.export import run_concept_map

        return run_concept_map(run, particle)

    def to_dict(self) -> dict[str, Any]:
        """The document (a copy)."""
        return json.loads(json.dumps(self.document))

    def save(self, path: str | Path) -> Path:
        """Write the document to ``path`` (atomically): YAML, or JSON for a ``.json`` file;
        returns the path."""
        return write_document(path, self.document)

    # ------------------------------------------------------------------ contents
    @property
    def vocabulary(self) -> list[str]:
        """``[G]`` the words the run heard, in the order the file lists them."""
        return list(self._vocabulary)

    @property
    def frame(self) -> Frame:
        """The map frame the means and covariances are in."""
        return self._frame

    def occupancy(self) -> OccupancyMap:
        """The occupancy grid of the map (loaded on first use, see the class)."""
        if self._occupancy is None:
            self._occupancy = self._load_occupancy()
        return self._occupancy

    def concept_ids(self) -> list[int]:
        """``[M]`` the ids of the concepts, in the file's order."""
        return [int(c["id"]) for c in self.document["concepts"]]

    def position_ids(self) -> list[int]:
        """``[P]`` the ids of the position distributions, in the file's order."""
        return [int(p["id"]) for p in self.document["position_distributions"]]

    # ------------------------------------------------------------------ queries
    def word_counts(self, words: Iterable[str]) -> np.ndarray:
        """``[G]`` the bag of ``words`` as counts over the vocabulary.

        Raises:
            UnknownWordError: a word not in the vocabulary (with the closest known ones).
        """
        counts = np.zeros(len(self._vocabulary))
        for word, n in Counter(words).items():
            g = self._index.get(word)
            if g is None:
                closest = difflib.get_close_matches(word, self._vocabulary, n=3, cutoff=0.5)
                raise UnknownWordError(word, closest, self._vocabulary)
            counts[g] = n
        return counts

    def concept_log_posterior(self, words: Iterable[str]) -> np.ndarray:
        """``[M]`` log p(C = l | S) = log π_l + Σ_s S_s log W_ls − log Σ_l' (same)."""
        counts = self.word_counts(words)
        logits = self._log_pi + self._log_W @ counts
        return logits - _logsumexp(logits)

    def slot_weights(self, words: Iterable[str]) -> np.ndarray:
        """``[P]`` ω_k = Σ_l p(C = l | S) φ_lk: p(x | S) = Σ_k ω_k N(x | μ_k, Σ_k)."""
        return np.exp(self.concept_log_posterior(words)) @ self.phi

    def log_density(self, points: np.ndarray, words: Iterable[str]) -> np.ndarray:
        """``[N]`` log p(x | S) at ``points`` ``[N, 2]``."""
        return self._log_mixture(np.asarray(points, dtype=np.float64), self.slot_weights(words))

    def where(self, words: Sequence[str], top: int = 5) -> Where:
        """Where the words S mean: the goal point and the best candidates (see the module).

        Raises:
            UnknownWordError: a word never heard; ConceptMapError: no word at all.
        """
        if isinstance(words, str):
            raise ConceptMapError(f"where takes a list of words, got the string {words!r}")
        words = list(words)
        if not words:
            raise ConceptMapError("where needs at least one word")
        if not all(isinstance(word, str) for word in words):
            raise ConceptMapError(f"where takes words (strings), got {words!r}")
        _check_top(top)
        log_c = self.concept_log_posterior(words)
        omega = np.exp(log_c) @ self.phi
        mode = self._mode(omega)
        snapped, moved = snap_to_free(self.occupancy(), mode[None])
        goal = snapped[0]
        log_goal = self._log_components(goal[None])[0] + _log(omega)
        log_cand = self._log_mixture(self.candidates, omega)
        p_cand = np.exp(log_cand - _logsumexp(log_cand))
        best = np.argsort(-p_cand, kind="stable")[:top]
        k = int(np.argmax(log_goal))
        return Where(
            words=words,
            goal=goal,
            mode=mode,
            snapped=bool(moved[0]),
            density=float(np.exp(_logsumexp(log_goal))),
            concept=self._concept_entry(int(np.argmax(log_c)), float(np.exp(log_c.max()))),
            concepts=self._concepts_ranked(np.exp(log_c), 3),
            position_distribution={
                "id": self._position_ids[k],
                "probability": float(np.exp(log_goal[k] - _logsumexp(log_goal))),
            },
            candidates=[
                {
                    "index": int(a),
                    "position": [float(v) for v in self.candidates[a]],
                    "probability": float(p_cand[a]),
                }
                for a in best
            ],
        )

    def what(self, position: Sequence[float], top: int | None = None) -> What:
        """What the place at ``position`` ``[2]`` is: words, concepts, position
        distributions (see the module).

        Raises:
            OffMapError: a position outside the map.
        """
        if top is not None:
            _check_top(top)
        try:
            xy = np.asarray(position, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError):
            xy = np.empty(0)
        if xy.shape != (2,) or not np.isfinite(xy).all():
            raise OffMapError(f"a position is two finite numbers (x, y), got {position!r}")
        if not self._frame.contains(xy):
            x0, x1, y0, y1 = self._bounds()
            raise OffMapError(
                f"({xy[0]:g}, {xy[1]:g}) is off the map (x in [{x0:g}, {x1:g}], y in "
                f"[{y0:g}, {y1:g}] m)"
            )
        log_n = self._log_components(xy[None])[0]  # [P]
        joint = self._log_pi[:, None] + _log(self.phi) + log_n[None]  # [M, P]
        log_c = _logsumexp(joint, axis=1)
        log_c -= _logsumexp(log_c)
        log_k = _logsumexp(joint, axis=0)
        log_k -= _logsumexp(log_k)
        p_c, p_k = np.exp(log_c), np.exp(log_k)
        p_s = p_c @ self.word_probabilities
        pmi = np.log(p_s) - np.log(self._marginal)
        order = np.argsort(-p_s, kind="stable")[: top if top is not None else None]
        free = None
        if self._occupancy is not None or self._can_load_occupancy():
            free = bool(self.occupancy().is_free(xy[None])[0])
        c, k = int(np.argmax(p_c)), int(np.argmax(p_k))
        return What(
            position=xy,
            free=free,
            words=[
                {"word": self._vocabulary[g], "probability": float(p_s[g]), "pmi": float(pmi[g])}
                for g in order
            ],
            concept=self._concept_entry(c, float(p_c[c])),
            concepts=self._concepts_ranked(p_c, 3),
            position_distribution={"id": self._position_ids[k], "probability": float(p_k[k])},
            position_distributions=self._ranked(self._position_ids, p_k, 3),
        )

    def density_grid(self, words: Sequence[str], step: int = 1) -> np.ndarray:
        """``[H', W']`` p(x | S) at the centres of every ``step``-th cell of the occupancy
        grid (rows from the top, as the grid), for pictures."""
        occupancy = self.occupancy()
        h, w = occupancy.shape
        rows, cols = np.meshgrid(np.arange(0, h, step), np.arange(0, w, step), indexing="ij")
        points = occupancy.cell_to_world(rows, cols).reshape(-1, 2)
        return np.exp(self.log_density(points, words)).reshape(rows.shape)

    # ------------------------------------------------------------------ internals
    def _parse(self, doc: _Reader) -> None:
        if doc.get("format") != FORMAT:
            raise doc.error("format", f"must be {FORMAT!r}")
        if doc.get("version") != VERSION:
            raise doc.error("version", f"must be {VERSION} (the version this code reads)")
        section = doc.section("map")
        self._frame = Frame(
            resolution=section.positive("resolution"),
            origin=tuple(section.numbers("origin", 3)),
            width=section.count("width"),
            height=section.count("height"),
        )
        self.candidates = section.points("candidates")
        vocabulary = doc.strings("vocabulary")
        if len(set(vocabulary)) != len(vocabulary):
            raise doc.error("vocabulary", "repeats a word")
        self._vocabulary = vocabulary
        self._index = {word: g for g, word in enumerate(vocabulary)}

        positions = doc.items("position_distributions")
        self._position_ids = [p.integer("id") for p in positions]
        _unique(self._position_ids, doc, "position_distributions")
        self.means = np.array([p.numbers("mean", 2) for p in positions]).reshape(-1, 2)
        self.covariances = np.array([p.covariance("covariance") for p in positions]).reshape(
            -1, 2, 2
        )
        slot_of = {k: j for j, k in enumerate(self._position_ids)}

        concepts = doc.items("concepts")
        if not concepts:
            raise doc.error("concepts", "is empty")
        self._concept_ids = [c.integer("id") for c in concepts]
        _unique(self._concept_ids, doc, "concepts")
        M, P, G = len(concepts), len(positions), len(vocabulary)
        self.weights = np.array([c.probability("weight") for c in concepts])
        self.word_probabilities = np.zeros((M, G))
        self.phi = np.zeros((M, P))
        for m, concept in enumerate(concepts):
            for entry in concept.items("words"):
                word = entry.string("word")
                if word not in self._index:
                    raise entry.error("word", f"{word!r} is not in the vocabulary")
                self.word_probabilities[m, self._index[word]] = entry.probability("probability")
            for entry in concept.items("positions"):
                k = entry.integer("id")
                if k not in slot_of:
                    raise entry.error("id", f"names no position distribution ({k})")
                self.phi[m, slot_of[k]] = entry.probability("weight")
        _sums_to_one(self.weights, doc, "concepts[*].weight")
        for m in range(M):
            if G:
                _sums_to_one(self.word_probabilities[m], concepts[m], "words[*].probability")
            _sums_to_one(self.phi[m], concepts[m], "positions[*].weight")
        self._log_pi = _log(self.weights)
        self._log_W = _log(self.word_probabilities)
        self._marginal = self.weights @ self.word_probabilities  # p(s) [G]
        self._precisions = np.linalg.inv(self.covariances) if P else np.zeros((0, 2, 2))
        self._log_norm = -0.5 * (2 * math.log(2 * math.pi) + np.linalg.slogdet(self.covariances)[1])

    def _log_components(self, points: np.ndarray) -> np.ndarray:
        """``[N, P]`` log N(x_n | μ_k, Σ_k)."""
        out = np.empty((points.shape[0], self.means.shape[0]))
        for start in range(0, points.shape[0], BLOCK):
            d = points[start : start + BLOCK, None, :] - self.means[None]  # [n, P, 2]
            maha = np.einsum("npi,pij,npj->np", d, self._precisions, d)
            out[start : start + BLOCK] = self._log_norm - 0.5 * maha
        return out

    def _log_mixture(self, points: np.ndarray, omega: np.ndarray) -> np.ndarray:
        """``[N]`` log Σ_k ω_k N(x_n | μ_k, Σ_k)."""
        keep = omega > 0
        out = np.empty(points.shape[0])
        log_w = np.log(omega[keep])
        for start in range(0, points.shape[0], BLOCK):
            block = self._log_components(points[start : start + BLOCK])[:, keep]
            out[start : start + BLOCK] = _logsumexp(block + log_w, axis=1)
        return out

    def _mode(self, omega: np.ndarray, starts: int = 20, steps: int = 500) -> np.ndarray:
        """The highest mode of Σ_k ω_k N(x | μ_k, Σ_k), by the Gaussian-mixture mean shift
        x ← (Σ_k r_k Σ_k⁻¹)⁻¹ Σ_k r_k Σ_k⁻¹ μ_k, r_k ∝ ω_k N(x | μ_k, Σ_k) (a fixed point of
        ∇p = 0 that p increases towards), started from the means of the ``starts``
        heaviest components."""
        best, best_value = self.means[int(np.argmax(omega))], -np.inf
        for k in np.argsort(-omega, kind="stable")[:starts]:
            if omega[k] <= 0:
                break
            x = self.means[k].copy()
            for _ in range(steps):
                log_r = self._log_components(x[None])[0] + _log(omega)
                r = np.exp(log_r - log_r.max())
                A = np.einsum("k,kij->ij", r, self._precisions)
                b = np.einsum("k,kij,kj->i", r, self._precisions, self.means)
                new = np.linalg.solve(A, b)
                done = np.abs(new - x).max() < 1e-10
                x = new
                if done:
                    break
            value = self._log_mixture(x[None], omega)[0]
            if value > best_value + 1e-12:
                best, best_value = x, value
        return np.asarray(best, dtype=np.float64)

    def _concept_entry(self, m: int, probability: float) -> dict[str, Any]:
        """``{"id", "probability", "words"}`` of concept row ``m`` (those of its three
        likeliest words with positive PMI: the words that name it), with its ``particle`` in a
        map of several particles."""
        concept = self.document["concepts"][m]
        entry: dict[str, Any] = {"id": self._concept_ids[m], "probability": probability}
        if self.document.get("source", {}).get("particle") == "weighted":
            entry["particle"] = concept.get("particle")
        entry["words"] = [w["word"] for w in concept["words"][:3] if w.get("pmi", 1) > 0]
        return entry

    def _concepts_ranked(self, p: np.ndarray, top: int) -> list[dict[str, Any]]:
        return [
            self._concept_entry(int(m), float(p[m])) for m in np.argsort(-p, kind="stable")[:top]
        ]

    @staticmethod
    def _ranked(ids: Sequence[int], p: np.ndarray, top: int) -> list[dict[str, Any]]:
        order = np.argsort(-p, kind="stable")[:top]
        return [{"id": ids[j], "probability": float(p[j])} for j in order]

    def _bounds(self) -> tuple[float, float, float, float]:
        f = self._frame
        corners = np.array([[0, 0], [f.width, 0], [0, f.height], [f.width, f.height]])
        c, s = math.cos(f.origin[2]), math.sin(f.origin[2])
        local = corners * f.resolution
        x = f.origin[0] + c * local[:, 0] - s * local[:, 1]
        y = f.origin[1] + s * local[:, 0] + c * local[:, 1]
        return float(x.min()), float(x.max()), float(y.min()), float(y.max())

    def _can_load_occupancy(self) -> bool:
        section = self.document["map"]
        return bool(section.get("yaml") or section.get("environment"))

    def _load_occupancy(self) -> OccupancyMap:
        section = self.document["map"]
        yaml_path, env = section.get("yaml"), section.get("environment")
        try:
            if yaml_path and Path(yaml_path).is_file():
                occupancy = OccupancyMap.load(yaml_path)
                what = f"the map {yaml_path}"
            elif env:
                options = {k: env[k] for k in ("spacing", "clearance") if k in env}
                loaded = load_environment(
                    env["name"],
                    mode=env.get("mode", "grid"),
                    data_root=env.get("data_root"),
                    **options,
                )
                occupancy, what = loaded.map, f"the environment {env['name']!r}"
            else:
                raise ConceptMapError(
                    f"{self.path or 'the concept map'}: its map section names no map YAML "
                    "and no environment to snap goals with; pass the occupancy grid"
                )
        except EnvError as error:
            raise ConceptMapError(
                f"{self.path or 'the concept map'}: cannot load its map: {error}"
            ) from None
        self._check_frame(occupancy, what)
        return occupancy

    def _check_frame(self, occupancy: OccupancyMap, what: str) -> None:
        if not self._frame.matches(occupancy):
            f = self._frame
            raise ConceptMapError(
                f"{what} ({occupancy.shape[1]} x {occupancy.shape[0]} cells at "
                f"{occupancy.resolution:g} m, origin {occupancy.origin.tolist()}) is not the "
                f"map the concepts were learned on ({f.width} x {f.height} cells at "
                f"{f.resolution:g} m, origin {list(f.origin)})"
            )


# ---------------------------------------------------------------------- reading helpers
class _Reader:
    """One mapping of the document with the path to it, for errors that name the field."""

    def __init__(self, value: Any, where: str) -> None:
        if not isinstance(value, Mapping):
            raise ConceptMapError(f"{where}: must be a mapping, got {type(value).__name__}")
        self.value, self.where = value, where

    def error(self, key: str, problem: str) -> ConceptMapError:
        return ConceptMapError(f"{self.where}.{key}: {problem}")

    def get(self, key: str) -> Any:
        return self.value.get(key)

    def need(self, key: str) -> Any:
        if key not in self.value:
            raise ConceptMapError(f"{self.where}: no {key!r}")
        return self.value[key]

    def section(self, key: str) -> _Reader:
        return _Reader(self.need(key), f"{self.where}.{key}")

    def items(self, key: str) -> list[_Reader]:
        value = self.need(key)
        if not isinstance(value, list):
            raise self.error(key, "must be a list")
        return [_Reader(v, f"{self.where}.{key}[{j}]") for j, v in enumerate(value)]

    def number(self, key: str) -> float:
        value = self.need(key)
        if (
            isinstance(value, bool)
            or not isinstance(value, int | float)
            or not math.isfinite(value)
        ):
            raise self.error(key, f"must be a finite number, got {value!r}")
        return float(value)

    def positive(self, key: str) -> float:
        value = self.number(key)
        if value <= 0:
            raise self.error(key, f"must be > 0, got {value}")
        return value

    def probability(self, key: str) -> float:
        value = self.number(key)
        if not 0 <= value <= 1:
            raise self.error(key, f"must lie in [0, 1], got {value}")
        return value

    def integer(self, key: str) -> int:
        value = self.need(key)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(key, f"must be an integer, got {value!r}")
        return value

    def count(self, key: str) -> int:
        value = self.integer(key)
        if value < 1:
            raise self.error(key, f"must be >= 1, got {value}")
        return value

    def string(self, key: str) -> str:
        value = self.need(key)
        if not isinstance(value, str) or not value:
            raise self.error(key, f"must be a non-empty string, got {value!r}")
        return value

    def strings(self, key: str) -> list[str]:
        value = self.need(key)
        if not isinstance(value, list) or not all(isinstance(v, str) and v for v in value):
            raise self.error(key, "must be a list of non-empty strings")
        return list(value)

    def numbers(self, key: str, size: int) -> list[float]:
        value = self.need(key)
        ok = isinstance(value, list) and len(value) == size
        ok = ok and all(
            isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
            for v in value
        )
        if not ok:
            raise self.error(key, f"must be a list of {size} finite numbers, got {value!r}")
        return [float(v) for v in value]

    def points(self, key: str) -> np.ndarray:
        value = self.need(key)
        if not isinstance(value, list):
            raise self.error(key, "must be a list of [x, y] points")
        sub = _Reader({str(j): v for j, v in enumerate(value)}, f"{self.where}.{key}")
        return np.array([sub.numbers(str(j), 2) for j in range(len(value))]).reshape(-1, 2)

    def covariance(self, key: str) -> np.ndarray:
        value = self.need(key)
        rows = value if isinstance(value, list) and len(value) == 2 else None
        if rows is None:
            raise self.error(key, "must be a 2 x 2 matrix [[a, b], [b, c]]")
        sub = _Reader({"0": rows[0], "1": rows[1]}, f"{self.where}.{key}")
        matrix = np.array([sub.numbers("0", 2), sub.numbers("1", 2)])
        if not np.allclose(matrix, matrix.T, rtol=1e-9, atol=1e-12):
            raise self.error(key, "must be symmetric")
        if np.linalg.eigvalsh(matrix).min() <= 0:
            raise self.error(key, "must be positive definite")
        return matrix


def _unique(ids: list[int], doc: _Reader, key: str) -> None:
    repeated = sorted({i for i in ids if ids.count(i) > 1})
    if repeated:
        raise doc.error(key, f"repeats the id(s) {repeated}")


def _sums_to_one(p: np.ndarray, doc: _Reader, key: str) -> None:
    total = float(p.sum())
    if abs(total - 1.0) > 1e-6:
        raise ConceptMapError(f"{doc.where}.{key}: must sum to 1, sums to {total:.9g}")


def _log(x: np.ndarray) -> np.ndarray:
    """log x with log 0 = −inf and no warning."""
    with np.errstate(divide="ignore"):
        return np.log(x)


def _logsumexp(a: np.ndarray, axis: int | None = None) -> np.ndarray:
    """log Σ exp(a) along ``axis`` (−inf where every term is −inf)."""
    a = np.asarray(a, dtype=np.float64)
    top = np.max(a, axis=axis, keepdims=True)
    top = np.where(np.isfinite(top), top, 0.0)
    with np.errstate(divide="ignore"):
        out = np.log(np.sum(np.exp(a - top), axis=axis, keepdims=True)) + top
    return out.squeeze(axis) if axis is not None else out.reshape(())[()]
