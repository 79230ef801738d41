"""``InformationGain``: SpCoAE's destination utility (Algorithm 2, Eq. draw_Z_X_a).

For candidate ``a`` with the given modalities ``x_a`` fixed, each particle ``r`` (weight
``ω_r``) draws ``J`` pseudo-observations ``S^{rj} ~ p(S | x_a, Z^r)`` (paper, Eq. draw_Z_X_a and
the sampling line after Eq. p_Xa) and

    IG_a = Σ_r Σ_j v_r log [ f_r(S^{rj}) / Σ_{r'} u_{r'} f_{r'}(S^{rj}) ]

with three readings of the ratio, chosen by ``form`` (``--ig-form``):

=============== ============================ ============================ ====================
form            weights ``v_r``               ``f_r(S)``                  denominator ``u``
=============== ============================ ============================ ====================
``paper``       ``ω_r``                      ``p(x_a, S | Z^r)`` (p_Xa)   ``ω``
``conditional`` ``ω_r``                      ``p(S | x_a, Z^r)``          ``ω``
``bayes``       ``q_r ∝ ω_r p(x_a | Z^r)``   ``p(x_a, S | Z^r)``          ``ω``
=============== ============================ ============================ ====================

Their expectations given the particles, per pseudo-observation, with ``p_r(S) = p(S | x_a, Z^r)``
and ``p̄_w = Σ_r w_r p_r`` (all three are sums of KL divergences):

- ``conditional`` = ``Σ_r ω_r KL(p_r || p̄_ω)``: the mutual information between the particle
  and the words heard at ``x_a``; never negative (the lab's public code computes this one);
- ``bayes`` = ``Σ_r q_r KL(p_r || p̄_q) + KL(q || ω)``: the expected KL of Eq. KL_max with
  ``x_a`` fixed, ``E_{S | x_a} KL(p(Z | x_a, S) || p(Z))``, i.e. ``conditional`` under ``q``
  plus what the position alone reveals; never negative;
- ``paper`` = ``Σ_r ω_r KL(p_r || p̄_q) − KL(ω || q)``: Eq. draw_Z_X_a literally; negative
  where the particles disagree about the density of ``x_a`` itself (``KL(ω || q)``) more than
  about the words heard there (e.g. far from every observation).

Scale: the sum over ``j`` is kept (not an average), as in Algorithm 2, because the paper's
``η = 0.005`` per cell is traded against it (``WithTravelCost``); ``normalise=True`` divides by
``J`` (nats per pseudo-observation).

Modes: ``sample`` draws the pseudo-observations; ``exact`` sums over the finite support of the
sampled modalities (the vocabulary, for one-word utterances) instead: the expectation of the
``sample`` estimate given the particles, without its Monte Carlo error. In ``sample`` mode with
``sampler="auto"`` a finite support is used too, to *draw* the ``J`` pseudo-observations from the
exact ``p(S | x_a, Z^r)`` (the same law as the components' ``sample``, far cheaper);
``sampler="component"`` always draws through ``Component.sample``. ``sampler="pooled"`` draws
``J`` pseudo-observations from each of the ``U`` distinct units once per decision (through
``Component.sample``) and shares them between all candidates and particles, summing the unit
of each particle's mixture exactly:

    IG_a = Σ_r v_r Σ_m p(m | x_a, Z^r) (1/J) Σ_j log [ f_r(S^{uj}) / Σ_{r'} u_{r'} f_{r'}(S^{uj}) ],
    u = u(r, m),

which has the same expectation given the particles as Algorithm 2's draws (``S ~ p(S | x_a,
Z^r)`` is ``m ~ p(m | x_a, Z^r)``, then ``S ~ p(S | m, Z^r)``) with the slot drawn out
exactly, and common pseudo-observations for every candidate (their comparison is less noisy).
It draws ``U J`` pseudo-observations instead of ``A R J``: the path for costly modalities
without a finite support (1000-class pseudo-images, see docs/planners.md).

Distinct particles: every term is computed once per distinct particle (copies and
relabellings with equal weights, :mod:`spcoae_torch.planners.distinct`; ``D <= R``, 33 of 1000
in the benchmark's Experiment I state) with the summed weight, and a group of ``n_d`` particles
draws ``n_d J`` pseudo-observations, Algorithm 2's law: the support sampler as the counts of
those draws over the support (``V − 1`` binomials per candidate and distinct particle), the
component sampler ``J`` per original particle.

Cost (sample mode, the component sampler): ``A R J`` pseudo-observations, each drawn and
evaluated against the ``U`` distinct slot tables of the sampled modalities (``U <= R M``, ``M
= L`` for words, see :mod:`spcoae_torch.planners.tables`; ``Component.sample_log_predictive``):
``O(A R J (E U + M))`` with ``E`` the elements of one pseudo-observation that its score reads
(the ``W`` words drawn for the bag of words' plug-in product, ``G`` for its Pólya predictive)
plus ``O(A D L K)`` for the mixture weights. Exact or support-drawn: ``O(A D V M)`` with ``V``
the support size. Pooled: ``U J`` pseudo-observations against ``U`` units once (a ``[J, U, U]``
table, not chunked), then ``O(A (D M J M + U J U))``. Memory: chunks over candidates and
particles keep every intermediate under ``max_elements`` elements (or one candidate's ``[R, L,
K]`` if larger); a component's ``log_predictive`` may allocate more internally (the
Pólya word predictive allocates ``[N, U, G]``).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from typing import ClassVar, Literal

import torch
from torch import Tensor

from spcoae_torch.engine.particles import stats_rows
from spcoae_torch.models.base import first_rows
from spcoae_torch.planners.base import (
    MAX_ELEMENTS,
    Planner,
    Scores,
    ScoringInputs,
    check_num_pseudo,
)
from spcoae_torch.planners.distinct import distinct_particles, draw_rows
from spcoae_torch.planners.registry import option, register_planner
from spcoae_torch.planners.tables import PseudoObservationTables, log_einsum, softmax
from spcoae_torch.rng import multinomial_counts

Form = Literal["paper", "conditional", "bayes"]
Mode = Literal["sample", "exact"]

FORMS: tuple[str, ...] = ("paper", "conditional", "bayes")


# -- what every sampler shares ---------------------------------------------------------------
@dataclass(frozen=True)
class CandidateTerms:
    """The mixture terms of a chunk of ``A_c`` candidates (Eq. p_Xa), what the samplers share.

    Attributes:
        logits: ``b [A_c, R, M]``, ``log p(x_a, unit m | Z^r)``.
        log_px: ``log p(x_a | Z^r)`` ``[A_c, R]``.
        coef: ``[A_c, R, M]``, the log weight of unit ``m`` in ``f_r``: ``b`` (``paper``,
            ``bayes``) or ``b − log p(x_a | Z^r)`` (``conditional``).
        outer: ``v_r [A_c, R]``: ``ω_r``, or ``q_r ∝ ω_r p(x_a | Z^r)`` (``bayes``).
        log_c: ``log c[a, u] = log Σ_{(r, m) ↦ u} ω_r exp(coef[a, r, m])`` ``[A_c, U]``: the
            denominator ``Σ_r' ω_r' f_r'(S) = Σ_u c[a, u] p(S | u)``.
    """

    logits: Tensor
    log_px: Tensor
    coef: Tensor
    outer: Tensor
    log_c: Tensor


@dataclass(frozen=True)
class IGProblem:
    """One decision of :class:`InformationGain` as its :class:`Sampler` sees it.

    The particles are the ``D`` distinct ones (:mod:`spcoae_torch.planners.distinct`: copies
    and relabellings with equal weights merged, weights summed); a sampler that draws ``J``
    pseudo-observations per particle draws ``copies · J`` for each.

    Attributes:
        inputs: the validated inputs, with the merged state and summed weights ``[D]``.
        tables: the per-decision tables of the sampled modalities (of the merged state).
        form: the IG form.
        num_pseudo: ``J``.
        max_support: the largest joint support enumerated.
        max_elements: bound on the elements of each intermediate tensor.
        copies: ``[D]`` long, the particles each merged one stands for.
    """

    inputs: ScoringInputs
    tables: PseudoObservationTables
    form: str
    num_pseudo: int
    max_support: int
    max_elements: int
    copies: Tensor

    @classmethod
    def build(
        cls, inputs: ScoringInputs, form: str, num_pseudo: int, max_support: int, max_elements: int
    ) -> IGProblem:
        """The problem of ``inputs`` with its particles merged (equal weights only)."""
        distinct = distinct_particles(
            inputs.model, inputs.state, inputs.weights, equal_weights=True
        )
        merged = replace(inputs, state=distinct.state, weights=distinct.weights)
        tables = PseudoObservationTables(inputs.model, distinct.state, list(inputs.candidates))
        return cls(
            merged, tables, form, num_pseudo, max_support, max_elements, distinct.copies
        )  # fmt: skip

    def support(self) -> tuple[dict[str, Tensor], int] | None:
        """The sampled modalities' joint finite support (``[V, *event]`` each, ``V``), if any."""
        return self.tables.support(self.max_support)

    def require_support(self, mode: str) -> tuple[dict[str, Tensor], int]:
        """:meth:`support`, or ``ValueError`` naming the modalities without one."""
        support = self.support()
        if support is None:
            names = [c.name for c in self.tables.sampled]
            raise ValueError(
                f"{mode} mode needs a finite support of at most {self.max_support} "
                f"values for the sampled modalities {names} (see each component's "
                "enumerate_support; a bag of words has one for one-word pseudo-utterances)"
            )
        return support

    def generator(self) -> torch.Generator:
        return self.inputs.require_generator("sampling IG")

    def chunk_sizes(
        self, width: int, block: int, r_width: int, rows: int | None = None
    ) -> tuple[int, int]:
        """``(a_chunk, r_block)``: candidates per chunk and particles per block such that
        ``[A_c, D, width]`` and ``[A_c, R_b, r_width]`` fit ``max_elements`` (and
        ``[R_b, block]``), at least 1 each; blocks of ``rows`` (default ``D``) rows."""
        budget, D = self.max_elements, self.tables.R
        a_chunk = max(1, min(self.inputs.num_candidates, budget // (D * width)))
        r_block = max(1, min(rows or D, budget // block, budget // (a_chunk * r_width)))
        return a_chunk, r_block

    def over_chunks(self, a_chunk: int, per_chunk: Callable[[CandidateTerms], Tensor]) -> Tensor:
        """``per_chunk`` of the :class:`CandidateTerms` of every ``a_chunk`` candidates,
        concatenated: ``[A]``."""
        tables, w = self.tables, self.inputs.weights
        A, R = self.inputs.num_candidates, tables.R
        log_w = w.log()
        out = torch.empty(A, device=tables.device, dtype=tables.dtype)
        for a0 in range(0, A, a_chunk):
            a1 = min(A, a0 + a_chunk)
            chunk = {name: x[a0:a1] for name, x in self.inputs.candidates.items()}
            on_c, on_i = tables.given_terms(chunk)
            logits = tables.mixture_logits(on_c, on_i, a1 - a0)  # b [A_c, R, M]
            log_px = torch.logsumexp(logits, -1)  # log p(x_a | Z^r) [A_c, R]
            coef = logits - log_px.unsqueeze(-1) if self.form == "conditional" else logits
            if self.form == "bayes":
                outer = softmax(log_w + log_px)  # q_r ∝ ω_r p(x_a | Z^r)
            else:
                outer = w.expand(a1 - a0, R)
            log_c = tables.unit_logsumexp(log_w[:, None] + coef)  # [A_c, U]
            out[a0:a1] = per_chunk(CandidateTerms(logits, log_px, coef, outer, log_c))
        return out


# -- the samplers ---------------------------------------------------------------------------
class Sampler(ABC):
    """How :class:`InformationGain` takes the expectation over the pseudo-observations
    ``S ~ p(S | x_a, Z^r)`` (the sum over ``j`` of Eq. draw_Z_X_a), one class per ``sampler``
    option (and :class:`ExactSum` for ``mode="exact"``)."""

    #: The ``sampler`` option that names it.
    name: ClassVar[str]

    @abstractmethod
    def __call__(self, problem: IGProblem) -> Tensor:
        """The IG per pseudo-observation of every candidate: ``[A]``."""

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"


class _OverSupport(Sampler):
    """Through the finite support of the sampled modalities: ``log f_r(v)`` for every value
    ``v`` against the ``U`` distinct units; subclasses take the expectation over ``v``."""

    def over_support(
        self,
        problem: IGProblem,
        support: tuple[dict[str, Tensor], int],
        generator: torch.Generator | None,
    ) -> Tensor:
        values, V = support
        tables, J = problem.tables, problem.num_pseudo
        log_lik = tables.unit_log_likelihood(values, V)  # log p(v | u): [V, U]
        width = max(V, tables.M, J, tables.units.logit_width)
        a_chunk, r_block = problem.chunk_sizes(width, V * tables.M, width)

        def per_chunk(t: CandidateTerms) -> Tensor:
            A_c, R, _ = t.coef.shape
            den = log_einsum("au,uv->av", t.log_c, log_lik.T, shift_b_first=True)  # [A_c, V]
            total = torch.zeros(A_c, device=t.coef.device, dtype=t.coef.dtype)
            for r0 in range(0, R, r_block):
                r1 = min(R, r0 + r_block)
                table = log_lik[:, tables.unit_inverse[r0:r1]]  # log p(v | m, Z^r) [V, R_b, M]
                block = t.coef[:, r0:r1]
                num = log_einsum("arm,vrm->arv", block, table)  # log f_r(v): [A_c, R_b, V]
                if problem.form == "conditional":
                    log_p = num
                else:
                    log_p = num - t.log_px[:, r0:r1, None]  # log p(v | x_a, Z^r)
                ratio = num - den.unsqueeze(1)
                copies = problem.copies[r0:r1].expand(A_c, -1)
                per = self.expectation(log_p, ratio, J * copies, generator)  # [A_c, R_b]
                total = total + (per * t.outer[:, r0:r1]).sum(-1)
            return total

        return problem.over_chunks(a_chunk, per_chunk)

    @abstractmethod
    def expectation(
        self, log_p: Tensor, ratio: Tensor, draws: Tensor, generator: torch.Generator | None
    ) -> Tensor:
        """``E_{v ~ p} ratio`` per row: ``log_p``, ``ratio [*B, V]``, ``draws [*B]`` (the
        pseudo-observations a sampled estimate averages: ``J`` per particle merged) -> ``[*B]``."""


class ExactSum(_OverSupport):
    """``mode="exact"``: the sum over the finite support, ``Σ_v p(v | x_a, Z^r) ratio(v)``, the
    expectation of the sampled estimate given the particles (no draws)."""

    name = "exact"

    def __call__(self, problem: IGProblem) -> Tensor:
        return self.over_support(problem, problem.require_support("exact"), None)

    def expectation(
        self, log_p: Tensor, ratio: Tensor, draws: Tensor, generator: torch.Generator | None
    ) -> Tensor:
        p = log_p.exp()
        return torch.where(p > 0, p * ratio, torch.zeros_like(p)).sum(-1)


class SupportSampler(_OverSupport):
    """``sampler="support"``: ``J`` indices into the finite support per particle drawn from
    the exact ``p(v | x_a, Z^r)`` (the law of ``Component.sample``, far cheaper);
    ``ValueError`` without a finite support.

    The estimate is the mean of ``ratio`` over the draws, so only how many of a merged
    particle's ``copies · J`` draws fall on each value matters: those counts are drawn
    (:func:`~spcoae_torch.rng.multinomial_counts`, the law of the counts of independent
    draws), ``V − 1`` binomials per (candidate, distinct particle) instead of ``R J``
    uniforms per candidate."""

    name = "support"

    def __call__(self, problem: IGProblem) -> Tensor:
        support = problem.require_support("sample")
        return self.over_support(problem, support, problem.generator())

    def expectation(
        self, log_p: Tensor, ratio: Tensor, draws: Tensor, generator: torch.Generator | None
    ) -> Tensor:
        assert generator is not None
        totals = draws.to(log_p.dtype)
        counts = multinomial_counts(log_p.exp(), totals, generator)  # [*B, V]
        hits = torch.where(counts > 0, counts * ratio, torch.zeros_like(ratio))
        return hits.sum(-1) / totals


class ComponentSampler(Sampler):
    """``sampler="component"``: ``J`` pseudo-observations per particle and candidate through
    ``Component.sample`` (the generic path: multi-word bags, modalities without a support);
    each of the ``R`` original particles draws its own ``J`` from its merged particle, with
    the merged weight shared out equally."""

    name = "component"

    def __call__(self, problem: IGProblem) -> Tensor:
        generator = problem.generator()
        tables, J = problem.tables, problem.num_pseudo
        M, U = tables.M, tables.U
        width = max(U, M, tables.event_numel)
        drawing = draw_rows(problem.copies)  # [R]: the merged particle of each original one
        share = problem.copies.to(tables.dtype).reciprocal()[drawing]  # 1 / copies
        a_chunk, r_block = problem.chunk_sizes(J * width, 1, J * width, drawing.shape[0])

        def per_chunk(t: CandidateTerms) -> Tensor:
            A_c = t.coef.shape[0]
            total = torch.zeros(A_c, device=t.coef.device, dtype=t.coef.dtype)
            for e0 in range(0, drawing.shape[0], r_block):
                rows = drawing[e0 : e0 + r_block]
                R_b = rows.shape[0]
                block = t.coef[:, rows]
                # log p(S | u) of the pseudo-observations S ~ p(S | x_a, Z^r): [A_c, J R_b, U]
                log_lik = tables.sample_log_likelihood(block, rows, J, generator)
                log_lik = log_lik.reshape(A_c, J * R_b, U)
                den = log_einsum("anu,aux->anx", log_lik, t.log_c.unsqueeze(-1)).reshape(
                    A_c, J, R_b
                )
                index = tables.unit_inverse[rows].expand(A_c, J, R_b, M)
                own = log_lik.reshape(A_c, J, R_b, U).gather(-1, index)  # log p(S | m, Z^r)
                num = torch.logsumexp(block.unsqueeze(1) + own, -1)  # log f_r(S) [A_c, J, R_b]
                weight = t.outer[:, rows] * share[e0 : e0 + R_b]
                total = total + ((num - den).mean(1) * weight).sum(-1)
            return total

        return problem.over_chunks(a_chunk, per_chunk)


class AutoSampler(Sampler):
    """``sampler="auto"`` (default): :class:`SupportSampler` when the sampled modalities have a
    finite support of at most ``max_support`` values, else :class:`ComponentSampler`."""

    name = "auto"

    def __call__(self, problem: IGProblem) -> Tensor:
        support = problem.support()
        if support is None:
            return ComponentSampler()(problem)
        return SupportSampler().over_support(problem, support, problem.generator())


class PooledSampler(Sampler):
    """``sampler="pooled"``: ``J`` pseudo-observations of each of the ``U`` distinct units, drawn
    once per decision through ``Component.sample`` and shared by every candidate and particle;
    each particle's mixture over the units is summed exactly (module docstring)."""

    name = "pooled"

    def __call__(self, problem: IGProblem) -> Tensor:
        generator = problem.generator()
        tables, J = problem.tables, problem.num_pseudo
        M, U = tables.M, tables.U
        pool = self.pool(tables, J, generator)  # [J, U, U]
        width = max(M * J * M, U * J, tables.units.logit_width)
        a_chunk, r_block = problem.chunk_sizes(width, M * J * M, width)
        den_table = pool.reshape(J * U, U).T  # log p(S^{u, j} | u') as [U', J U]

        def per_chunk(t: CandidateTerms) -> Tensor:
            A_c, R, _ = t.coef.shape
            den = log_einsum("au,un->an", t.log_c, den_table, shift_b_first=True)
            den = den.reshape(A_c, J, U)
            draw = softmax(t.logits)  # p(m | x_a, Z^r): [A_c, R, M]
            total = torch.zeros(A_c, device=t.coef.device, dtype=t.coef.dtype)
            for r0 in range(0, R, r_block):
                r1 = min(R, r0 + r_block)
                units = tables.unit_inverse[r0:r1]  # [R_b, M]
                # log p(S^{u(r,m), j} | u(r,m')): [R_b, M, J, M']
                own = pool[:, units[:, :, None], units[:, None, :]].permute(1, 2, 0, 3)
                block = t.coef[:, r0:r1]
                num = log_einsum("arn,rmjn->armj", block, own)  # log f_r(S) [A_c, R_b, M, J]
                ratio = num - den[:, :, units].permute(0, 2, 3, 1)  # [A_c, R_b, M, J]
                p = draw[:, r0:r1]
                per = torch.where(p > 0, p * ratio.mean(-1), torch.zeros_like(p)).sum(-1)
                total = total + (per * t.outer[:, r0:r1]).sum(-1)
            return total

        return problem.over_chunks(a_chunk, per_chunk)

    @staticmethod
    def pool(tables: PseudoObservationTables, J: int, generator: torch.Generator) -> Tensor:
        """``J`` pseudo-observations of every distinct unit (``Component.sample`` of one
        particle and slot that has it), against every unit: ``log p(S^{u, j} | u')``,
        ``[J, U, U']``."""
        U = tables.U
        first = first_rows(tables.unit_inverse.reshape(-1))  # [U]
        M = tables.unit_inverse.shape[1]
        rows, units = first // M, first % M  # a (particle, unit) of each distinct unit
        stats = stats_rows(tables.state.stats, rows)
        values = {}
        for c in tables.sampled:
            x = c.sample(stats[c.name], tables.unit_to_slot(units, c).expand(J, U), generator)
            values[c.name] = x.reshape(J * U, *x.shape[2:])  # [J U, *event]
        return tables.unit_log_likelihood(values, J * U).reshape(J, U, U)


#: The samplers by their ``sampler`` option.
SAMPLERS: dict[str, type[Sampler]] = {
    cls.name: cls for cls in (AutoSampler, ComponentSampler, SupportSampler, PooledSampler)
}


class InformationGain(Planner):
    """IG of each candidate (Algorithm 2, line 9; Eq. draw_Z_X_a), larger is better.

    Args:
        form: ``"paper"`` (default), ``"conditional"`` or ``"bayes"`` (module docstring).
        num_pseudo: ``J``, pseudo-observations per particle and candidate (10 in the paper).
        mode: ``"sample"`` (Algorithm 2) or ``"exact"`` (sum over the finite support,
            :class:`ExactSum`).
        normalise: divide by ``J`` (nats per pseudo-observation) instead of the paper's sum.
        sampler: in ``sample`` mode, how the pseudo-observations are drawn: a :class:`Sampler`
            or its name, ``"auto"`` (:class:`AutoSampler`: from the finite support when there
            is one of at most ``max_support`` values), ``"component"`` (always
            ``Component.sample``), ``"support"`` (requires the support), ``"pooled"`` (``J``
            per distinct unit once per decision, shared by all candidates).
        max_support: the largest joint support enumerated.
        max_elements: bound on the elements of each intermediate tensor (chunking).

    The number of words of a pseudo-utterance is the sampled component's own parameter
    (``BagOfWords(pseudo_length=1)`` in Experiment I, ``"observed"`` in Experiment II).

    Attributes:
        sampler: the sampler's name; ``sampling``: the :class:`Sampler` that :meth:`evaluate`
            calls (:class:`ExactSum` in the exact mode).
    """

    name = "ig"

    def __init__(
        self,
        form: Form = "paper",
        num_pseudo: int = 10,
        *,
        mode: Mode = "sample",
        normalise: bool = False,
        sampler: str | Sampler = "auto",
        max_support: int = 4096,
        max_elements: int = MAX_ELEMENTS,
    ) -> None:
        if form not in FORMS:
            raise ValueError(f"form must be one of {FORMS}, got {form!r}")
        check_num_pseudo(num_pseudo)
        if mode not in ("sample", "exact"):
            raise ValueError(f"mode must be 'sample' or 'exact', got {mode!r}")
        if not isinstance(sampler, Sampler):
            if sampler not in SAMPLERS:
                raise ValueError(f"sampler must be one of {tuple(SAMPLERS)}, got {sampler!r}")
            sampler = SAMPLERS[sampler]()
        if not (isinstance(max_support, int) and max_support >= 1):
            raise ValueError(f"max_support must be an int >= 1, got {max_support!r}")
        if not (isinstance(max_elements, int) and max_elements >= 1):
            raise ValueError(f"max_elements must be an int >= 1, got {max_elements!r}")
        self.form, self.num_pseudo, self.mode = form, num_pseudo, mode
        self.normalise, self.sampler = bool(normalise), sampler.name
        self.sampling: Sampler = ExactSum() if mode == "exact" else sampler
        self.max_support, self.max_elements = max_support, max_elements

    def __repr__(self) -> str:
        return (
            f"InformationGain(form={self.form!r}, num_pseudo={self.num_pseudo}, "
            f"mode={self.mode!r}, sampler={self.sampler!r}, normalise={self.normalise})"
        )

    def evaluate(self, inputs: ScoringInputs) -> Scores:
        """``IG_a`` of Eq. draw_Z_X_a (summed over ``j``, or per pseudo-observation with
        ``normalise``) as both the utilities and the information gain: ``[A]``."""
        problem = IGProblem.build(
            inputs, self.form, self.num_pseudo, self.max_support, self.max_elements
        )
        per_observation = self.sampling(problem)  # [A]
        out = per_observation if self.normalise else per_observation * self.num_pseudo
        return Scores(out, out)


@dataclass(frozen=True)
class InformationGainOptions:
    """The options of the IG planners (``ig``, ``ig-min``; ``ig-cost`` adds ``eta``)."""

    form: str = option(
        "paper",
        "which IG estimator (docs/planners.md)",
        flag="ig-form",
        spec="form",
        choices=FORMS,
        positional=True,
    )
    num_pseudo: int = option(
        10, "pseudo-observations J per particle and candidate", flag="pseudo", spec="J"
    )
    sampler: str = option(
        "auto",
        "how the IG draws pseudo-observations (pooled: J per distinct slot, shared by the "
        "candidates, for modalities without a finite support such as vision)",
        flag="ig-sampler",
        spec="sampler",
        choices=tuple(SAMPLERS),
    )
    mode: str = option(
        "sample",
        "sample (Algorithm 2's draws) or exact (a sum over the finite support)",
        flag="ig-mode",
        spec="mode",
        choices=("sample", "exact"),
        cli=False,
    )
    normalise: bool = option(
        False, "divide the IG by J (nats per pseudo-observation)", spec="normalise", cli=False
    )

    def __post_init__(self) -> None:
        check_num_pseudo(self.num_pseudo)


@register_planner(
    "ig",
    options=InformationGainOptions,
    label="SpCoAE",
    summary="(A) SpCoAE: the information gain of Algorithm 2",
    order=0,
)
def _information_gain(options: InformationGainOptions) -> InformationGain:
    return InformationGain(**asdict(options))
