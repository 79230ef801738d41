"""What the information planners need from the model at fixed given modalities.

With the given modalities of candidate ``a`` fixed (the paper: the position ``x_a``) and the
sampled ones ``S`` (the words) free, the predictive of one particle ``r`` is a mixture over the
latent slots (paper, Eq. p_Xa and the line after it, the same sum as Eq. weight_sum_ci):

    p(x_a, S | Z^r) = Σ_{l,k} p(C=l, i=k | Z^r) p(x_a | k, Z^r) p(S | l, Z^r)
                    = Σ_m exp(b[a, r, m]) p(S | m, Z^r).

The *units* ``m`` are the slots that the sampled modalities hang from: the concept ``l`` when
every sampled component is on ``C`` (the paper: ``M = L``), the position distribution ``k``
when all are on ``i``, the pair ``(l, k)`` when both occur (``M = L K``), a single unit when
nothing is sampled. ``b[a, r, m]`` sums the prior over ``(C, i)`` and the given modalities'
log predictives over the other index (one ``[A, R, L, K]`` computation, done as a batched
matrix product).

Deduplication. The statistics of the sampled modalities are the same in many ``(r, m)``:
copies after resampling, label-permuted particles, empty slots.
:meth:`~spcoae_torch.models.base.Component.unique_slots` gives the ``U`` distinct ones, and the
mixture over all particles, the denominator of Eq. draw_Z_X_a, becomes exactly

    Σ_{r'} ω_{r'} p(x_a, S | Z^{r'}) = Σ_u c[a, u] p(S | u),
    c[a, u] = Σ_{(r', m) ↦ u} ω_{r'} exp(b[a, r', m]),

so one pseudo-observation costs ``U`` predictive evaluations rather than ``R L``. The given
modalities are deduplicated the same way (``U_x`` Student-t evaluations per candidate instead of
``R K``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import torch
from torch import Tensor

from spcoae_torch.engine.model import SpatialConceptModel
from spcoae_torch.engine.particles import ParticleState
from spcoae_torch.models.base import Component, Stats

Units = Literal["C", "i", "Ci", "none"]


@dataclass(frozen=True)
class Slots:
    """The distinct slots of one component: ``unique`` (``U`` one-slot particles), ``inverse``."""

    unique: Stats
    inverse: Tensor  # [R, S] long

    @property
    def count(self) -> int:
        return next(iter(self.unique.values())).shape[0]


def _event_batch(x: Tensor, component: Component) -> Tensor:
    """``x [N, *event]`` -> ``[N, 1, *event]``: one value broadcast over the particle dim."""
    return x.unsqueeze(x.dim() - component.event_dim)


class PseudoObservationTables:
    """Per-decision tables shared by
    :class:`~spcoae_torch.planners.information_gain.InformationGain` and
    :class:`~spcoae_torch.planners.entropy.EntropyPlanner`.

    Args:
        model: the composed model.
        state: the particles.
        given: names of the given modalities (the candidates' keys); the rest are sampled.
    """

    def __init__(
        self, model: SpatialConceptModel, state: ParticleState, given: Sequence[str]
    ) -> None:
        self.model, self.state = model, state
        self.R, self.L, self.K = state.num_particles, model.L, model.K
        self.device, self.dtype = state.n_ci.device, state.n_ci.dtype
        self.given = [c for c in model.components if c.name in given]
        self.sampled, self.unobservable, self._numel = [], [], 0
        for c in model.components:
            if c.name not in given:
                numel = self._probe(c)
                (self.sampled if numel is not None else self.unobservable).append(c)
                self._numel += max(1, numel or 0)
        on_c = any(c.attach == "C" for c in self.sampled)
        on_i = any(c.attach == "i" for c in self.sampled)
        self.units: Units = "Ci" if on_c and on_i else "C" if on_c else "i" if on_i else "none"
        self.M = {"C": self.L, "i": self.K, "Ci": self.L * self.K, "none": 1}[self.units]
        #: log p(C=l, i=k | Z^r): [R, L, K] (the model with nothing observed is the prior).
        self.log_prior = model.log_joint(state.n_ci, state.stats, {})
        self.slots = {c.name: Slots(*c.unique_slots(state.stats[c.name])) for c in model.components}
        self._build_units()

    def _probe(self, component: Component) -> int | None:
        """Elements of one pseudo-observation of ``component``, or ``None`` when it has nothing
        to draw yet (an empty support, e.g. no word known): it is then left out."""
        support = component.enumerate_support(device=self.device, dtype=self.dtype)
        if support is not None:
            return support[0].numel() if support.shape[0] else None
        probe = self.state.select(torch.zeros(1, dtype=torch.long, device=self.device))
        slot = torch.zeros(1, 1, dtype=torch.long, device=self.device)
        generator = torch.Generator(device=self.device).manual_seed(0)  # not the caller's
        try:
            x = component.sample(probe.stats[component.name], slot, generator)
        except (RuntimeError, ValueError, IndexError):
            return None
        return x[0, 0].numel() if x.numel() else None

    # -- units ----------------------------------------------------------------------------------
    def _build_units(self) -> None:
        R, M = self.R, self.M
        if self.units == "none":
            self.unit_inverse = torch.zeros(R, 1, dtype=torch.long, device=self.device)
            self.unit_slot: dict[str, Tensor | None] = {}
            self.U = 1
            return
        keys = []
        for c in self.sampled:
            inverse = self.slots[c.name].inverse  # [R, S]
            if self.units == "Ci":
                inverse = (
                    inverse[:, :, None].expand(R, self.L, self.K)
                    if c.attach == "C"
                    else inverse[:, None, :].expand(R, self.L, self.K)
                )
            keys.append(inverse.reshape(R, M))
        if len(keys) == 1:
            self.unit_inverse = keys[0]
            self.unit_slot = {self.sampled[0].name: None}  # the identity
            self.U = self.slots[self.sampled[0].name].count
            return
        stacked = torch.stack(keys, -1).reshape(R * M, len(keys))
        unit_keys, inverse = torch.unique(stacked, dim=0, return_inverse=True)
        self.unit_inverse = inverse.reshape(R, M)
        self.unit_slot = {c.name: unit_keys[:, i] for i, c in enumerate(self.sampled)}
        self.U = unit_keys.shape[0]

    def to_lk(self, t: Tensor) -> Tensor:
        """A ``[..., R, M]`` unit tensor viewed as ``[..., R, L|1, K|1]``."""
        shape = t.shape[:-1]
        if self.units == "C":
            return t.reshape(*shape, self.L, 1)
        if self.units == "i":
            return t.reshape(*shape, 1, self.K)
        if self.units == "Ci":
            return t.reshape(*shape, self.L, self.K)
        return t.reshape(*shape, 1, 1)

    def unit_to_slot(self, m: Tensor, component: Component) -> Tensor:
        """The slot of ``component`` (``l`` or ``k``) of unit index ``m``."""
        if self.units == "Ci":
            return m // self.K if component.attach == "C" else m % self.K
        return m

    # -- given modalities -------------------------------------------------------------------------
    def given_terms(self, candidates: dict[str, Tensor]) -> tuple[Tensor | None, Tensor | None]:
        """Σ of the given log predictives on ``C`` ``[A, R, L]`` and on ``i`` ``[A, R, K]``."""
        on_c = on_i = None
        for c in self.given:
            slots = self.slots[c.name]
            lp = c.log_predictive(slots.unique, _event_batch(candidates[c.name], c))[..., 0]
            lp = lp[:, slots.inverse]  # [A, U_c] -> [A, R, S]
            if c.attach == "C":
                on_c = lp if on_c is None else on_c + lp
            else:
                on_i = lp if on_i is None else on_i + lp
        return on_c, on_i

    def log_terms(self, on_c: Tensor | None, on_i: Tensor | None, size: int) -> Tensor:
        """``log p(C=l, i=k | Z^r) + Σ_given log p(x_a | ·)``: ``[A, R, L, K]``."""
        total = self.log_prior.expand(size, *self.log_prior.shape)
        if on_c is not None:
            total = total + on_c.unsqueeze(-1)
        if on_i is not None:
            total = total + on_i.unsqueeze(-2)
        return total

    def mixture_logits(self, on_c: Tensor | None, on_i: Tensor | None, size: int) -> Tensor:
        """``b[a, r, m]``: the log weight of unit ``m`` in ``p(x_a, S | Z^r)``, ``[A, R, M]``.

        ``Σ_m exp(b) = p(x_a | Z^r)``; ``softmax_m(b) = p(unit | x_a, Z^r)``.
        """
        prior = self.log_prior
        if self.units == "Ci":
            return self.log_terms(on_c, on_i, size).flatten(-2)
        if self.units == "none":
            return torch.logsumexp(self.log_terms(on_c, on_i, size).flatten(-2), -1, keepdim=True)
        if self.units == "C":
            kept, other = on_c, on_i
        else:
            prior, kept, other = prior.transpose(-1, -2), on_i, on_c  # [R, K, L]
        if other is None:
            reduced = torch.logsumexp(prior, -1).expand(size, -1, -1)
        else:  # log Σ_o exp(prior[r, m, o] + other[a, r, o]) as a batched matrix product
            p_max = prior.amax(-1, keepdim=True)
            o_max = other.amax(-1, keepdim=True)
            product = torch.einsum("rmo,aro->arm", (prior - p_max).exp(), (other - o_max).exp())
            reduced = product.log() + p_max.squeeze(-1) + o_max
        return reduced if kept is None else reduced + kept

    # -- sampled modalities ---------------------------------------------------------------------
    def unit_log_likelihood(self, values: dict[str, Tensor], size: int) -> Tensor:
        """``log p(S_n | u)`` of ``size`` pseudo-observations ``values[name] [N, *event]``:
        ``[N, U]``."""
        if self.units == "none":
            return torch.zeros(size, 1, device=self.device, dtype=self.dtype)
        per_component = {}
        for c in self.sampled:
            x = _event_batch(values[c.name], c)
            per_component[c.name] = c.log_predictive(self.slots[c.name].unique, x)[..., 0]
        return self.unit_sum(per_component, size)

    def unit_sum(self, per_component: dict[str, Tensor], size: int) -> Tensor:
        """Σ over the sampled components of ``per_component[name] [N, U_c]``, per unit."""
        if self.units == "none":
            return torch.zeros(size, 1, device=self.device, dtype=self.dtype)
        total = None
        for c in self.sampled:
            t = per_component[c.name]
            index = self.unit_slot[c.name]
            if index is not None:
                t = t[:, index]
            total = t if total is None else total + t
        assert total is not None
        return total

    def entropy_change(self, component: Component, x: Tensor) -> Tensor:
        """``H[Θ_c | slot + x] − H[Θ_c | slot]`` for every distinct slot of ``component``:
        ``x [N, *event]`` -> ``[N, U_c]`` (through ``update`` and ``entropy``)."""
        unique = self.slots[component.name].unique
        U = self.slots[component.name].count
        slot = torch.zeros(x.shape[0], U, dtype=torch.long, device=self.device)
        after = component.entropy(component.update(unique, _event_batch(x, component), slot))
        return after[..., 0] - component.entropy(unique)[..., 0]

    # -- units against the other latent index ---------------------------------------------------
    @property
    def num_other(self) -> int:
        """Size of the latent index the units do not cover (``K`` for units on ``C``)."""
        return {"C": self.K, "i": self.L, "Ci": 1, "none": self.L * self.K}[self.units]

    def split_units(self, t: Tensor) -> Tensor:
        """``[..., R, L, K]`` -> ``[..., R, M, O]``: the unit axis, then the other index."""
        if self.units == "C":
            return t
        if self.units == "i":
            return t.transpose(-1, -2)
        if self.units == "Ci":
            return t.flatten(-2).unsqueeze(-1)
        return t.flatten(-2).unsqueeze(-2)

    def lk_index(self, m: Tensor, o: Tensor) -> Tensor:
        """The flat ``l K + k`` of unit ``m`` and other index ``o``."""
        if self.units == "C":
            return m * self.K + o
        if self.units == "i":
            return o * self.K + m
        if self.units == "Ci":
            return m
        return o

    def support(self, max_size: int) -> tuple[dict[str, Tensor], int] | None:
        """The joint finite support of the sampled modalities, ``[V, *event]`` each, and ``V``.

        ``None`` when a sampled component has no finite support or ``V > max_size``. The joint
        support is the Cartesian product of the components' supports.
        """
        supports = []
        for c in self.sampled:
            s = c.enumerate_support(device=self.device, dtype=self.dtype)
            if s is None:
                return None
            supports.append(s)
        size = math.prod(s.shape[0] for s in supports)
        if size > max_size:
            return None
        if not supports:
            return {}, 1
        grids = torch.meshgrid(
            *[torch.arange(s.shape[0], device=self.device) for s in supports], indexing="ij"
        )
        values = {
            c.name: s[g.reshape(-1)] for c, s, g in zip(self.sampled, supports, grids, strict=True)
        }
        return values, size

    def sample(
        self,
        logits: Tensor,
        rows: Tensor | None,
        num: int,
        generator: torch.Generator,
    ) -> tuple[dict[str, Tensor], Tensor]:
        """Pseudo-observations ``S ~ p(S | x_a, Z^r)``, ``num`` per candidate and particle.

        Args:
            logits: ``b [A, R_b, M]`` of the particles ``rows`` (``None``: all, in order).
            rows: particle indices ``[R_b]`` or ``None``.
            num: pseudo-observations per (candidate, particle).

        Returns:
            ``values[name] [A, num, R_b, *event]`` from the components' ``sample`` and the unit
            ``m [A, num, R_b]`` each was drawn from (``(l, k) ~ p(C, i | x_a, Z^r)``, then
            ``S ~ p(S | l, k, Z^r)``, the draw of Eq. draw_Z_X_a).
        """
        units = draw_categorical(logits, num, generator).permute(0, 2, 1)  # [A, num, R_b]
        stats = self.state.stats if rows is None else self.state.select(rows).stats
        values = {
            c.name: c.sample(stats[c.name], self.unit_to_slot(units, c), generator)
            for c in self.sampled
        }
        return values, units

    @property
    def event_numel(self) -> int:
        """Elements of one pseudo-observation (all sampled modalities, at least 1)."""
        return max(1, self._numel)

    # -- groups of (particle, unit) -------------------------------------------------------------
    def unit_logsumexp(self, values: Tensor) -> Tensor:
        """``log Σ_{(r, m) ↦ u} exp(values[a, r, m])``: ``[A, R, M]`` -> ``[A, U]``."""
        A = values.shape[0]
        flat = values.reshape(A, -1)
        index = self.unit_inverse.reshape(1, -1).expand(A, -1)
        neg_inf = torch.full((A, self.U), -torch.inf, device=self.device, dtype=self.dtype)
        peak = neg_inf.scatter_reduce(1, index, flat, reduce="amax")
        peak = torch.where(torch.isfinite(peak), peak, torch.zeros_like(peak))
        total = torch.zeros_like(peak).scatter_add_(1, index, (flat - peak.gather(1, index)).exp())
        return total.log() + peak


def _shifted_exp(logits: Tensor) -> Tensor:
    """``exp(logits − max)`` along the last dim (rows of ``-inf`` give zeros)."""
    peak = logits.amax(-1, keepdim=True)
    peak = torch.where(torch.isfinite(peak), peak, torch.zeros_like(peak))
    return (logits - peak).exp_()


def softmax(logits: Tensor) -> Tensor:
    """``softmax`` over the last dim; several times faster than ``torch.softmax`` on the CPU
    for short float64 rows."""
    e = _shifted_exp(logits)
    return e / e.sum(-1, keepdim=True)


def draw_categorical(logits: Tensor, num: int, generator: torch.Generator) -> Tensor:
    """``num`` independent draws per row of ``softmax(logits [*B, M])``: ``[*B, num]``
    (inverse CDF of the unnormalised weights)."""
    cdf = _shifted_exp(logits).cumsum_(-1)
    u = torch.rand(
        (*logits.shape[:-1], num), generator=generator, device=logits.device, dtype=logits.dtype
    )
    index = torch.searchsorted(cdf.contiguous(), (u * cdf[..., -1:]).contiguous())
    return index.clamp_(max=logits.shape[-1] - 1)


def draw_from_cdf(cdf: Tensor, generator: torch.Generator) -> Tensor:
    """One draw per row of the unnormalised cumulative weights ``cdf [*B, M]``: ``[*B]``."""
    u = torch.rand((*cdf.shape[:-1], 1), generator=generator, device=cdf.device, dtype=cdf.dtype)
    index = torch.searchsorted(cdf.contiguous(), u * cdf[..., -1:]).squeeze(-1)
    return index.clamp_(max=cdf.shape[-1] - 1)


def log_matvec(log_a: Tensor, log_c: Tensor) -> Tensor:
    """``log Σ_u exp(log_a[b, n, u] + log_c[b, u])``: ``[B, N, U]``, ``[B, U]`` -> ``[B, N]``.

    Done as a shifted batched matrix-vector product (one ``exp`` per element of ``log_a``); the
    rows where that underflows (terms more than ~700 nats apart in both factors) are redone
    with ``logsumexp``.
    """
    a_max = log_a.amax(-1, keepdim=True)
    a_max = torch.where(torch.isfinite(a_max), a_max, torch.zeros_like(a_max))
    c_max = log_c.amax(-1, keepdim=True)
    c_max = torch.where(torch.isfinite(c_max), c_max, torch.zeros_like(c_max))
    product = torch.bmm((log_a - a_max).exp_(), (log_c - c_max).exp().unsqueeze(-1)).squeeze(-1)
    out = product.log_() + a_max.squeeze(-1) + c_max
    bad = ~torch.isfinite(out)
    if bool(bad.any()):
        exact = torch.logsumexp(log_a + log_c.unsqueeze(1), -1)
        out = torch.where(bad, exact, out)
    return out


def log_matmat(log_a: Tensor, log_c: Tensor) -> Tensor:
    """``log Σ_u exp(log_a[n, u] + log_c[b, u])``: ``[N, U]``, ``[B, U]`` -> ``[B, N]``.

    :func:`log_matvec` for one ``log_a`` shared by every row of ``log_c``: one shifted matrix
    product, without a ``[B, N, U]`` copy; entries that underflow are redone with
    ``logsumexp``.
    """
    a_max = log_a.amax(-1, keepdim=True)
    a_max = torch.where(torch.isfinite(a_max), a_max, torch.zeros_like(a_max))
    c_max = log_c.amax(-1, keepdim=True)
    c_max = torch.where(torch.isfinite(c_max), c_max, torch.zeros_like(c_max))
    product = (log_c - c_max).exp() @ (log_a - a_max).exp().T  # [B, N]
    out = product.log_() + a_max.squeeze(-1) + c_max
    bad = (~torch.isfinite(out)).nonzero(as_tuple=True)
    if bad[0].numel():
        out[bad] = torch.logsumexp(log_a[bad[1]] + log_c[bad[0]], -1)
    return out
