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

Cost (sample mode, through ``Component.sample``): ``A R J`` pseudo-observations, each evaluated
against the ``U`` distinct slot tables of the sampled modalities (``U <= R M``, ``M = L`` for
words, see :mod:`spcoae_torch.planners.tables`): ``O(A R J (U + M + E))`` with ``E`` the
elements of one pseudo-observation (``G`` for a bag of words) plus ``O(A R L K)`` for the
mixture weights. Exact or support-drawn: ``O(A R V M)`` with ``V`` the support size. Pooled: ``U J``
pseudo-observations against ``U`` units once (a ``[J, U, U]`` table, not chunked), then
``O(A (R M J M + U J U))``. Memory: chunks over candidates and particles keep every
intermediate under ``max_elements`` elements (or one candidate's
``[R, L, K]`` if larger); a component's ``log_predictive`` may allocate more internally (the
Pólya word predictive allocates ``[N, U, G]``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Literal

import torch
from torch import Tensor

from spcoae_torch.planners.base import MAX_ELEMENTS, Decision, Planner
from spcoae_torch.planners.registry import option, register_planner
from spcoae_torch.planners.tables import (
    PseudoObservationTables,
    draw_categorical,
    log_matmat,
    log_matvec,
    softmax,
)

Form = Literal["paper", "conditional", "bayes"]
Mode = Literal["sample", "exact"]
Sampler = Literal["auto", "component", "support", "pooled"]
SAMPLERS: tuple[str, ...] = ("auto", "component", "support", "pooled")

FORMS: tuple[str, ...] = ("paper", "conditional", "bayes")


class InformationGain(Planner):
    """IG of each candidate (Algorithm 2, line 9; Eq. draw_Z_X_a), larger is better.

    Args:
        form: ``"paper"`` (default), ``"conditional"`` or ``"bayes"`` (module docstring).
        num_pseudo: ``J``, pseudo-observations per particle and candidate (10 in the paper).
        mode: ``"sample"`` (Algorithm 2) or ``"exact"`` (sum over the finite support).
        normalise: divide by ``J`` (nats per pseudo-observation) instead of the paper's sum.
        sampler: in ``sample`` mode, ``"auto"`` draws from the finite support when there is one
            of at most ``max_support`` values, ``"component"`` always uses ``Component.sample``,
            ``"support"`` requires the support, ``"pooled"`` draws ``J`` per distinct unit once
            per decision, shared by all candidates (module docstring).
        max_support: the largest joint support enumerated.
        max_elements: bound on the elements of each intermediate tensor (chunking).

    The number of words of a pseudo-utterance is the sampled component's own parameter
    (``BagOfWords(pseudo_length=1)`` in Experiment I, ``"observed"`` in Experiment II).
    """

    name = "ig"

    def __init__(
        self,
        form: Form = "paper",
        num_pseudo: int = 10,
        *,
        mode: Mode = "sample",
        normalise: bool = False,
        sampler: Sampler = "auto",
        max_support: int = 4096,
        max_elements: int = MAX_ELEMENTS,
    ) -> None:
        if form not in FORMS:
            raise ValueError(f"form must be one of {FORMS}, got {form!r}")
        if isinstance(num_pseudo, bool) or not isinstance(num_pseudo, int) or num_pseudo < 1:
            raise ValueError(f"num_pseudo (J) must be an int >= 1, got {num_pseudo!r}")
        if mode not in ("sample", "exact"):
            raise ValueError(f"mode must be 'sample' or 'exact', got {mode!r}")
        if sampler not in SAMPLERS:
            raise ValueError(f"sampler must be one of {SAMPLERS}, got {sampler!r}")
        if not (isinstance(max_support, int) and max_support >= 1):
            raise ValueError(f"max_support must be an int >= 1, got {max_support!r}")
        if not (isinstance(max_elements, int) and max_elements >= 1):
            raise ValueError(f"max_elements must be an int >= 1, got {max_elements!r}")
        self.form, self.num_pseudo, self.mode = form, num_pseudo, mode
        self.normalise, self.sampler = bool(normalise), sampler
        self.max_support, self.max_elements = max_support, max_elements

    def __repr__(self) -> str:
        return (
            f"InformationGain(form={self.form!r}, num_pseudo={self.num_pseudo}, "
            f"mode={self.mode!r}, sampler={self.sampler!r}, normalise={self.normalise})"
        )

    def _score(self, decision: Decision) -> Tensor:
        d = decision
        tables = PseudoObservationTables(d.model, d.state, list(d.candidates))
        R, M, U, J = tables.R, tables.M, tables.U, self.num_pseudo
        A = d.num_candidates
        support = None
        if self.mode == "exact" or self.sampler not in ("component", "pooled"):
            support = tables.support(self.max_support)
            if support is None and (self.mode == "exact" or self.sampler == "support"):
                names = [c.name for c in tables.sampled]
                raise ValueError(
                    f"{self.mode} mode needs a finite support of at most {self.max_support} "
                    f"values for the sampled modalities {names} (see each component's "
                    "enumerate_support; a bag of words has one for one-word pseudo-utterances)"
                )
        generator = None if self.mode == "exact" else d.require_generator("sampling IG")
        budget = self.max_elements
        lk = tables.L * tables.K if tables.units in ("Ci", "none") else max(tables.L, tables.K)
        pool = None
        if support is not None:
            values, V = support
            log_lik = tables.unit_log_likelihood(values, V)  # [V, U]
            width = max(V, M, J, lk)
            a_chunk = max(1, min(A, budget // (R * width)))
            r_block = max(1, min(R, budget // (V * M), budget // (a_chunk * width)))
        elif self.sampler == "pooled":
            assert generator is not None
            pool = self._pool(tables, generator)  # [J, U, U]
            width = max(M * J * M, U * J, lk)
            a_chunk = max(1, min(A, budget // (R * width)))
            r_block = max(1, min(R, budget // (a_chunk * width), budget // (M * J * M)))
        else:
            assert generator is not None
            width = max(U, M, tables.event_numel)
            a_chunk = max(1, min(A, budget // (R * J * width)))
            r_block = max(1, min(R, budget // (a_chunk * J * width)))
        log_w = d.weights.log()
        out = torch.empty(A, device=tables.device, dtype=tables.dtype)
        for a0 in range(0, A, a_chunk):
            a1 = min(A, a0 + a_chunk)
            chunk = {name: x[a0:a1] for name, x in d.candidates.items()}
            on_c, on_i = tables.given_terms(chunk)
            logits = tables.mixture_logits(on_c, on_i, a1 - a0)  # b [A_c, R, M]
            log_px = torch.logsumexp(logits, -1)  # log p(x_a | Z^r) [A_c, R]
            coef = logits - log_px.unsqueeze(-1) if self.form == "conditional" else logits
            if self.form == "bayes":
                outer = softmax(log_w + log_px)  # q_r ∝ ω_r p(x_a | Z^r)
            else:
                outer = d.weights.expand(a1 - a0, R)
            log_c = tables.unit_logsumexp(log_w[:, None] + coef)  # [A_c, U]
            if support is not None:
                out[a0:a1] = self._support_chunk(
                    tables, log_lik, coef, log_px, outer, log_c, generator, r_block
                )
            elif pool is not None:
                out[a0:a1] = self._pooled_chunk(tables, pool, logits, coef, outer, log_c, r_block)
            else:
                assert generator is not None
                out[a0:a1] = self._sample_chunk(tables, coef, outer, log_c, generator, r_block)
        out = out if self.normalise else out * J
        self.last_information_gain = out
        return out

    def _support_chunk(
        self,
        tables: PseudoObservationTables,
        log_lik: Tensor,
        coef: Tensor,
        log_px: Tensor,
        outer: Tensor,
        log_c: Tensor,
        generator: torch.Generator | None,
        r_block: int,
    ) -> Tensor:
        """Per-observation IG of a chunk of candidates by summing over (or drawing from) the
        support: ``log_lik [V, U]``, ``coef [A_c, R, M]`` -> ``[A_c]``."""
        A_c, R, _ = coef.shape
        den = log_matmat(log_lik, log_c)  # log Σ_r' u_r' f_r'(v): [A_c, V]
        total = torch.zeros(A_c, device=coef.device, dtype=coef.dtype)
        for r0 in range(0, R, r_block):
            r1 = min(R, r0 + r_block)
            table = log_lik[:, tables.unit_inverse[r0:r1]]  # log p(v | m, Z^r): [V, R_b, M]
            t_max = table.amax(-1)  # [V, R_b]
            block = coef[:, r0:r1]
            c_max = block.amax(-1, keepdim=True)
            product = torch.einsum(
                "arm,vrm->arv", (block - c_max).exp(), (table - t_max.unsqueeze(-1)).exp()
            )
            num = product.log() + c_max + t_max.T  # log f_r(v): [A_c, R_b, V]
            if not bool(torch.isfinite(num).all()):
                exact = torch.logsumexp(block.unsqueeze(2) + table.permute(1, 0, 2), -1)
                num = torch.where(torch.isfinite(num), num, exact)
            if self.form == "conditional":
                log_p = num
            else:
                log_p = num - log_px[:, r0:r1, None]  # log p(v | x_a, Z^r)
            ratio = num - den.unsqueeze(1)
            if self.mode == "exact":
                p = log_p.exp()
                per = torch.where(p > 0, p * ratio, torch.zeros_like(p)).sum(-1)
            else:
                assert generator is not None
                drawn = draw_categorical(log_p, self.num_pseudo, generator)  # [A_c, R_b, J]
                per = ratio.gather(-1, drawn).mean(-1)
            total = total + (per * outer[:, r0:r1]).sum(-1)
        return total

    def _sample_chunk(
        self,
        tables: PseudoObservationTables,
        coef: Tensor,
        outer: Tensor,
        log_c: Tensor,
        generator: torch.Generator,
        r_block: int,
    ) -> Tensor:
        """Per-observation IG of a chunk of candidates from ``J`` drawn pseudo-observations
        per particle (through ``Component.sample``): ``coef [A_c, R, M]`` -> ``[A_c]``."""
        A_c, R, M = coef.shape
        J, U = self.num_pseudo, tables.U
        total = torch.zeros(A_c, device=coef.device, dtype=coef.dtype)
        for r0 in range(0, R, r_block):
            r1 = min(R, r0 + r_block)
            R_b = r1 - r0
            rows = None if R_b == R else torch.arange(r0, r1, device=coef.device)
            block = coef[:, r0:r1]
            values, _ = tables.sample(block, rows, J, generator)  # [A_c, J, R_b, *event]
            N = A_c * J * R_b
            flat = {name: v.reshape(N, *v.shape[3:]) for name, v in values.items()}
            log_lik = tables.unit_log_likelihood(flat, N).reshape(A_c, J * R_b, U)
            den = log_matvec(log_lik, log_c).reshape(A_c, J, R_b)
            index = tables.unit_inverse[r0:r1].expand(A_c, J, R_b, M)
            own = log_lik.reshape(A_c, J, R_b, U).gather(-1, index)  # log p(S | m, Z^r)
            num = torch.logsumexp(block.unsqueeze(1) + own, -1)  # log f_r(S): [A_c, J, R_b]
            total = total + ((num - den).mean(1) * outer[:, r0:r1]).sum(-1)
        return total

    def _pool(self, tables: PseudoObservationTables, generator: torch.Generator) -> Tensor:
        """``J`` pseudo-observations of every distinct unit (``Component.sample`` of one
        particle and slot that has it), against every unit: ``log p(S^{u, j} | u')``,
        ``[J, U, U']``."""
        J, U = self.num_pseudo, tables.U
        flat = tables.unit_inverse.reshape(-1)
        first = torch.full((U,), flat.numel(), dtype=torch.long, device=flat.device)
        first = first.scatter_reduce(
            0, flat, torch.arange(flat.numel(), device=flat.device), reduce="amin"
        )
        M = tables.unit_inverse.shape[1]
        rows, units = first // M, first % M  # a (particle, unit) of each distinct unit
        stats = tables.state.select(rows).stats
        values = {}
        for c in tables.sampled:
            x = c.sample(stats[c.name], tables.unit_to_slot(units, c).expand(J, U), generator)
            values[c.name] = x.reshape(J * U, *x.shape[2:])  # [J U, *event]
        return tables.unit_log_likelihood(values, J * U).reshape(J, U, U)

    def _pooled_chunk(
        self,
        tables: PseudoObservationTables,
        pool: Tensor,
        logits: Tensor,
        coef: Tensor,
        outer: Tensor,
        log_c: Tensor,
        r_block: int,
    ) -> Tensor:
        """Per-observation IG of a chunk of candidates from the shared pool ``[J, U, U]``:
        ``coef [A_c, R, M]`` -> ``[A_c]``."""
        A_c, R, M = coef.shape
        J, U = pool.shape[0], pool.shape[1]
        den = log_matmat(pool.reshape(J * U, U), log_c).reshape(A_c, J, U)
        draw = softmax(logits)  # p(m | x_a, Z^r): [A_c, R, M]
        total = torch.zeros(A_c, device=coef.device, dtype=coef.dtype)
        for r0 in range(0, R, r_block):
            r1 = min(R, r0 + r_block)
            units = tables.unit_inverse[r0:r1]  # [R_b, M]
            # log p(S^{u(r,m), j} | u(r,m')): [R_b, M, J, M']
            own = pool[:, units[:, :, None], units[:, None, :]].permute(1, 2, 0, 3)
            o_max = own.amax(-1)  # [R_b, M, J]
            block = coef[:, r0:r1]
            c_max = block.amax(-1, keepdim=True)  # [A_c, R_b, 1]
            product = torch.einsum(
                "arn,rmjn->armj", (block - c_max).exp(), (own - o_max.unsqueeze(-1)).exp()
            )
            num = product.log() + c_max.unsqueeze(-1) + o_max  # log f_r(S): [A_c, R_b, M, J]
            if not bool(torch.isfinite(num).all()):
                exact = torch.logsumexp(block[:, :, None, None, :] + own, -1)
                num = torch.where(torch.isfinite(num), num, exact)
            ratio = num - den[:, :, units].permute(0, 2, 3, 1)  # [A_c, R_b, M, J]
            p = draw[:, r0:r1]
            per = torch.where(p > 0, p * ratio.mean(-1), torch.zeros_like(p)).sum(-1)
            total = total + (per * outer[:, r0:r1]).sum(-1)
        return total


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
        choices=SAMPLERS,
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
        if isinstance(self.num_pseudo, bool) or not isinstance(self.num_pseudo, int):
            raise ValueError(f"num_pseudo (J) must be an int >= 1, got {self.num_pseudo!r}")
        if self.num_pseudo < 1:
            raise ValueError(f"num_pseudo (J) must be an int >= 1, got {self.num_pseudo!r}")


@register_planner(
    "ig",
    options=InformationGainOptions,
    label="SpCoAE",
    summary="(A) SpCoAE: the information gain of Algorithm 2",
    order=0,
)
def _information_gain(options: InformationGainOptions) -> InformationGain:
    return InformationGain(**asdict(options))
