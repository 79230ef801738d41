"""The particle state: every tensor's first dimension is the particle (``R``)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property

import torch
from torch import Tensor

from spcoae_torch.models.base import Stats, first_rows, select_rows, unique_rows


@dataclass(frozen=True)
class Genealogy:
    """What each particle assigned at every step, kept without copying the past.

    Step ``n`` records the pre-resampling assignments ``concepts[n], positions[n] [R]`` and the
    ancestors ``ancestors[n] [R]`` chosen by the resampling that followed (``arange(R)`` when
    none did). A step costs ``O(R)``; the full history ``[R, N]`` of the current particles is
    rebuilt on demand by following the ancestors backwards (:meth:`trace`, ``O(R N)``).
    """

    concepts: tuple[Tensor, ...] = ()
    positions: tuple[Tensor, ...] = ()
    ancestors: tuple[Tensor, ...] = ()

    def __len__(self) -> int:
        return len(self.concepts)

    def append(self, concept: Tensor, position: Tensor) -> Genealogy:
        identity = torch.arange(concept.shape[-1], device=concept.device)
        return Genealogy(
            self.concepts + (concept,), self.positions + (position,), self.ancestors + (identity,)
        )

    def resampled(self, ancestors: Tensor) -> Genealogy:
        """The genealogy after the last step's particles were resampled to ``ancestors``."""
        if not self.concepts:
            return self
        last = self.ancestors[-1].index_select(0, ancestors)
        return Genealogy(self.concepts, self.positions, self.ancestors[:-1] + (last,))

    def trace(self) -> tuple[Tensor, Tensor]:
        """``(concepts, positions)``, each ``[R, N]``: the history of the current particles."""
        if not self.concepts:
            raise ValueError("trace of an empty genealogy")
        steps = len(self.concepts)
        R = self.ancestors[-1].shape[0]
        device = self.ancestors[-1].device
        concepts = torch.empty(R, steps, dtype=torch.long, device=device)
        positions = torch.empty_like(concepts)
        index = torch.arange(R, device=device)
        for n in range(steps - 1, -1, -1):
            index = self.ancestors[n][index]
            concepts[:, n] = self.concepts[n][index]
            positions[:, n] = self.positions[n][index]
        return concepts, positions

    def stacked(self) -> dict[str, Tensor]:
        """``[N, R]`` tensors of the three records (for checkpoints)."""
        return {
            "concepts": torch.stack(self.concepts),
            "positions": torch.stack(self.positions),
            "ancestors": torch.stack(self.ancestors),
        }

    @classmethod
    def from_stacked(cls, tensors: dict[str, Tensor]) -> Genealogy:
        return cls(
            tuple(tensors["concepts"].unbind(0)),
            tuple(tensors["positions"].unbind(0)),
            tuple(tensors["ancestors"].unbind(0)),
        )


@dataclass(frozen=True)
class History:
    """Each particle's own assignment of every observation, kept once per distinct row.

    The genealogy stores a step's assignments once and the ancestors that link them, which is
    enough as long as a past assignment never changes after it was drawn. A move that changes
    past assignments (the filter's rejuvenation, :mod:`spcoae_torch.engine.rejuvenation`)
    makes the histories of two copies of one particle differ, so a filter that rejuvenates
    keeps every particle's full history instead. Most particles are copies (a few tens of
    lineages among R = 1000), so the histories are stored as rows ``concept_rows,
    position_rows [U, N]`` and the row of each particle ``row [R]``: a step appends a column to
    the rows of the new lineages (``O(U N)``), resampling takes entries of ``row`` (``O(R)``);
    the ``[R, N]`` histories (:attr:`concepts`, :attr:`positions`) are built when read. On the
    rejuvenation benchmark's state (R = 1000, 31 lineages, about 185 observations) the
    per-particle ``[R, N]`` copies took about 0.25 ms of a 1.8 ms step.

    Attributes:
        concept_rows, position_rows: ``[U, N]`` long, the distinct histories (a history may
            appear in more than one row).
        row: ``[R]`` long, the row of each particle.
    """

    concept_rows: Tensor
    position_rows: Tensor
    row: Tensor

    @classmethod
    def empty(cls, num_particles: int, device: torch.device) -> History:
        empty = torch.zeros(1, 0, dtype=torch.long, device=device)
        row = torch.zeros(num_particles, dtype=torch.long, device=device)
        return cls(empty, empty.clone(), row)

    @classmethod
    def of_particles(cls, concepts: Tensor, positions: Tensor) -> History:
        """The histories ``concepts, positions [R, N]``, a row per particle."""
        row = torch.arange(concepts.shape[0], device=concepts.device)
        return cls(concepts, positions, row)

    @property
    def num_observations(self) -> int:
        return self.concept_rows.shape[1]

    @cached_property
    def concepts(self) -> Tensor:
        """``[R, N]``: the concept C_n each particle gave each observation."""
        return self.concept_rows.index_select(0, self.row)

    @cached_property
    def positions(self) -> Tensor:
        """``[R, N]``: the position distribution i_n each particle gave each observation."""
        return self.position_rows.index_select(0, self.row)

    def of(self, particles: Tensor) -> tuple[Tensor, Tensor]:
        """``(concepts, positions)``, each ``[M, N]``: the histories of ``particles [M]``."""
        rows = self.row.index_select(0, particles)
        return self.concept_rows.index_select(0, rows), self.position_rows.index_select(0, rows)

    def extended(self, concept: Tensor, position: Tensor, sources: Tensor, row: Tensor) -> History:
        """The histories after a step whose particles drew ``concept, position [R]``: row ``u``
        is particle ``sources[u]``'s history with its draw as the last column, and particle
        ``r`` of the new state reads row ``row[r]`` (the filter's new lineages: every particle
        of lineage ``u`` descends from a copy of ``sources[u]`` that drew the same cell)."""
        concepts, positions = self.of(sources)
        return History(
            torch.cat([concepts, concept.index_select(0, sources).unsqueeze(1)], 1),
            torch.cat([positions, position.index_select(0, sources).unsqueeze(1)], 1),
            row,
        )

    def select(self, ancestors: Tensor) -> History:
        """The histories of particles ``ancestors [R]`` (resampling)."""
        return History(self.concept_rows, self.position_rows, self.row.index_select(0, ancestors))


@dataclass(frozen=True)
class Lineages:
    """Which particles share their whole assignment history (so equal counts and statistics).

    Particles of one lineage have one history; in the paper's filter the converse holds too
    (one lineage per distinct history). After rejuvenation, whose groups become the lineages,
    two groups whose moves made their histories equal stay apart: a finer split, still exact.
    A rejuvenating filter's step builds its :class:`History` rows from them (one row per new
    lineage, :meth:`History.extended`), so the record is valid only with the histories it was
    made with: :meth:`describes` checks the counts and statistics, not the history, and a
    state whose history is replaced must drop its ``lineage_record`` too.

    Attributes:
        inverse: ``[R]`` long, the lineage of each particle, in ``[0, U)``.
        first: ``[U]`` long, one particle of each lineage (the first).
        tensors: the counts and statistics they describe (the tensor objects, not copies):
            a state whose counts or statistics were replaced is not described
            (:attr:`ParticleState.lineages` is then ``None``).

    The paper's filter resamples every step, so most particles are copies: after 100
    observations of the update benchmark's ten places, 1000 particles hold 13 lineages. A step
    that draws ``(C_n, i_n)`` computes the terms of Eq. (qn) once per lineage
    (:meth:`~spcoae_torch.engine.model.SpatialConceptModel.sample_assignment`); the children of
    one lineage that drew the same cell form one lineage again (:meth:`after_step`).
    """

    inverse: Tensor
    first: Tensor
    tensors: tuple[Tensor, ...] = ()

    def describing(self, state: ParticleState) -> Lineages:
        """These lineages, recorded as those of ``state``'s counts and statistics."""
        return Lineages(self.inverse, self.first, state.particle_tensors())

    def describes(self, state: ParticleState) -> bool:
        """Whether these are the lineages of ``state``'s tensors (the same objects)."""
        current = state.particle_tensors()
        return len(current) == len(self.tensors) and all(
            a is b for a, b in zip(current, self.tensors, strict=True)
        )

    @classmethod
    def of(cls, keys: Tensor) -> Lineages:
        """The lineages of particles with integer ``keys [R]`` (equal key, one lineage)."""
        _, inverse = torch.unique(keys, return_inverse=True)
        return cls(inverse, first_rows(inverse))

    @classmethod
    def single(cls, num_particles: int, device: torch.device) -> Lineages:
        """Every particle in one lineage (the empty particles before the first observation)."""
        return cls(
            torch.zeros(num_particles, dtype=torch.long, device=device),
            torch.zeros(1, dtype=torch.long, device=device),
        )

    @property
    def num_lineages(self) -> int:
        """``U``, the number of lineages."""
        return self.first.shape[0]

    @classmethod
    def after_step(
        cls, before: Lineages | None, cell: Tensor, num_cells: int, ancestors: Tensor | None
    ) -> Lineages:
        """The lineages once each particle of lineages ``before`` has drawn its ``cell [R]``
        (``C_n K + i_n``, in ``[0, num_cells)``) and the particles were resampled to
        ``ancestors [R]`` (``None``: no resampling). ``before=None`` (unknown: e.g. after
        split-merge proposals, which move particles one at a time) counts every particle as its
        own lineage."""
        if before is None:
            parent = torch.arange(cell.shape[0], device=cell.device)
        else:
            parent = before.inverse
        keys = parent * num_cells + cell
        return cls.of(keys if ancestors is None else keys.index_select(0, ancestors))


def effective_sample_size(weights: Tensor) -> Tensor:
    """``1 / Σ w_r²`` of normalised weights ``[R]`` (0-dim)."""
    return 1.0 / (weights * weights).sum()


def stats_rows(stats: Mapping[str, Stats], rows: Tensor) -> dict[str, Stats]:
    """Every component's statistics at rows ``rows [M]`` of their leading (particle) dim."""
    return {name: select_rows(s, rows) for name, s in stats.items()}


@dataclass(frozen=True)
class ParticleState:
    """All particles at once (immutable: an update makes a new state).

    Attributes:
        n_ci: ``[R, L, K]`` how many observations each particle put in concept l and
            position distribution k (``t_lk``; ``t_l`` and ``t`` are its sums).
        stats: per component name, its sufficient statistics ``[R, S, ...]``.
        log_weights: ``[R]`` unnormalised log importance weights (0 after resampling).
        log_evidence: running estimate of log p(X_1:N) (a 0-dim tensor).
        genealogy: the assignments of every step (see :class:`Genealogy`).
        history: ``None`` (the paper's filter: the genealogy holds the assignments), or every
            particle's own history (see :class:`History`; the genealogy is then empty).
        lineage_record: which particles are copies of one another (see :class:`Lineages`),
            recorded by the filter for these counts and statistics; read it through
            :attr:`lineages`.
    """

    n_ci: Tensor
    stats: dict[str, Stats]
    log_weights: Tensor
    log_evidence: Tensor
    genealogy: Genealogy = field(default_factory=Genealogy)
    history: History | None = None
    lineage_record: Lineages | None = None

    @property
    def lineages(self) -> Lineages | None:
        """The recorded lineages if they describe this state's counts and statistics, else
        ``None`` (unknown: a selection of rows, a state moved by split-merge proposals, loaded
        from a checkpoint, or made by replacing its tensors)."""
        record = self.lineage_record
        return record if record is not None and record.describes(self) else None

    def particle_tensors(self) -> tuple[Tensor, ...]:
        """The counts and every component's statistics, in a fixed order: ``[R, ...]`` each."""
        return (self.n_ci, *(t for stats in self.stats.values() for t in stats.values()))

    @property
    def num_particles(self) -> int:
        return self.n_ci.shape[0]

    @property
    def num_observations(self) -> int:
        if self.history is not None:
            return self.history.num_observations
        return len(self.genealogy)

    @cached_property
    def _trace(self) -> tuple[Tensor, Tensor]:
        if self.history is not None:
            return self.history.concepts, self.history.positions
        if not len(self.genealogy):
            empty = torch.zeros(self.num_particles, 0, dtype=torch.long, device=self.n_ci.device)
            return empty, empty
        return self.genealogy.trace()

    @property
    def concepts(self) -> Tensor:
        """``[R, N]``: the concept C_n each particle gave each observation."""
        return self._trace[0]

    @property
    def positions(self) -> Tensor:
        """``[R, N]``: the position distribution i_n each particle gave each observation."""
        return self._trace[1]

    def select(self, ancestors: Tensor) -> ParticleState:
        """Resampling: the state of particles ``ancestors [R]`` with uniform weights
        (``index_select``: the rows of advanced indexing, 1.4-1.9x faster at R = 1000)."""
        return ParticleState(
            n_ci=self.n_ci.index_select(0, ancestors),
            stats=stats_rows(self.stats, ancestors),
            log_weights=torch.zeros_like(self.log_weights),
            log_evidence=self.log_evidence,
            genealogy=self.genealogy.resampled(ancestors),
            history=None if self.history is None else self.history.select(ancestors),
        )

    def distinct_rows(self) -> tuple[Tensor, Tensor]:
        """The particles whose counts and statistics are equal to the bit: ``(inverse [R],
        first [D])`` as :func:`~spcoae_torch.models.base.unique_rows` of every tensor's rows.

        With :attr:`lineages` the rows compared are one per lineage (copies are equal), so the
        cost is in ``U`` instead of ``R``; the groups, their order and their first particles
        are the same as comparing all ``R`` rows."""
        tensors, lineages = self.particle_tensors(), self.lineages
        if lineages is None:
            R = self.num_particles
            return unique_rows(torch.cat([t.reshape(R, -1) for t in tensors], 1))
        U = lineages.num_lineages
        rows = torch.cat([t.index_select(0, lineages.first).reshape(U, -1) for t in tensors], 1)
        inverse = unique_rows(rows)[0].index_select(0, lineages.inverse)
        return inverse, first_rows(inverse)

    def normalized_weights(self) -> Tensor:
        """``[R]`` weights summing to one."""
        return torch.softmax(self.log_weights, dim=0)

    def effective_sample_size(self) -> Tensor:
        """``1 / Σ w_r²`` of the normalised weights (0-dim)."""
        return effective_sample_size(self.normalized_weights())

    def tensors(self) -> dict[str, Tensor]:
        """Every tensor by a flat name (for checkpoints)."""
        flat = {
            "n_ci": self.n_ci,
            "log_weights": self.log_weights,
            "log_evidence": self.log_evidence,
        }
        if len(self.genealogy):
            for key, t in self.genealogy.stacked().items():
                flat[f"genealogy.{key}"] = t
        if self.history is not None:
            flat["history.concepts"] = self.history.concepts
            flat["history.positions"] = self.history.positions
        for name, stats in self.stats.items():
            for key, t in stats.items():
                flat[f"stats.{name}.{key}"] = t
        return flat

    @classmethod
    def from_tensors(cls, flat: dict[str, Tensor]) -> ParticleState:
        """Inverse of :meth:`tensors`."""
        stats: dict[str, Stats] = {}
        history: dict[str, Tensor] = {}
        for key, t in flat.items():
            if key.startswith("stats."):
                _, name, stat = key.split(".", 2)
                stats.setdefault(name, {})[stat] = t
            elif key.startswith("genealogy."):
                history[key.split(".", 1)[1]] = t
        own = None
        if "history.concepts" in flat:
            own = History.of_particles(flat["history.concepts"], flat["history.positions"])
        return cls(
            n_ci=flat["n_ci"],
            stats=stats,
            log_weights=flat["log_weights"],
            log_evidence=flat["log_evidence"],
            genealogy=Genealogy.from_stacked(history) if history else Genealogy(),
            history=own,
        )
