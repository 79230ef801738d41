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

The units. Every latent pair ``(l, k)`` is one ``(m, o)``: the unit ``m`` and the *other* index
``o`` that the units do not cover. :class:`Units` is one small class per kind (on ``C``, on
``i``, on both, on nothing), so that each operation on the units is written once per kind.
:func:`log_einsum` is the log-space matrix product all the planners' mixtures go through.
"""

from __future__ import annotations

import functools
import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import ClassVar

import torch
from torch import Tensor

from spcoae_torch.engine.model import SpatialConceptModel
from spcoae_torch.engine.particles import ParticleState
from spcoae_torch.models.base import Component, Stats, at_columns, first_rows
from spcoae_torch.rng import categorical, finite_or_zero, shifted_exp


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


# -- the units ------------------------------------------------------------------------------------
def log_terms(log_prior: Tensor, on_c: Tensor | None, on_i: Tensor | None, size: int) -> Tensor:
    """``log p(C=l, i=k | Z^r) + Σ_given log p(x_a | ·)``: ``[R, L, K]``, ``[A, R, L]``,
    ``[A, R, K]`` -> ``[A, R, L, K]`` (``size = A``)."""
    total = log_prior.expand(size, *log_prior.shape)
    if on_c is not None:
        total = total + on_c.unsqueeze(-1)
    if on_i is not None:
        total = total + on_i.unsqueeze(-2)
    return total


def _sum_other(log_prior: Tensor, kept: Tensor | None, other: Tensor | None, size: int) -> Tensor:
    """``log Σ_o exp(prior[r, m, o] + other[a, r, o]) + kept[a, r, m]``: the prior ``[R, M, O]``
    summed over the index the units do not cover, ``[A, R, M]``."""
    if other is None:
        reduced = torch.logsumexp(log_prior, -1).expand(size, -1, -1)
    else:
        reduced = log_einsum("rmo,aro->arm", log_prior, other)
    return reduced if kept is None else reduced + kept


class Units(ABC):
    """The slots that the sampled modalities hang from, as one unit index ``m`` of size ``M``,
    and the other latent index ``o`` of size ``O``: every ``(l, k)`` is one ``(m, o)``.

    Args:
        L, K: the numbers of concepts and of position distributions.
    """

    #: ``"C"``, ``"i"``, ``"Ci"`` (both) or ``"none"`` (nothing sampled).
    name: ClassVar[str]

    def __init__(self, L: int, K: int) -> None:
        self.L, self.K = L, K

    def __repr__(self) -> str:
        return f"{type(self).__name__}(L={self.L}, K={self.K})"

    #: The number of units ``M`` and of values ``O`` of the other index (``M O = L K``).
    M: int
    O: int

    @property
    def logit_width(self) -> int:
        """Elements per (candidate, particle) of the largest intermediate of
        :meth:`mixture_logits` (for chunking)."""
        return self.L * self.K

    @abstractmethod
    def split(self, t: Tensor) -> Tensor:
        """``[..., L, K]`` -> ``[..., M, O]``: the unit axis, then the other index."""

    @abstractmethod
    def lk_index(self, m: Tensor, o: Tensor) -> Tensor:
        """The flat ``l K + k`` of unit ``m`` and other index ``o``."""

    @abstractmethod
    def slot(self, m: Tensor, attach: str) -> Tensor:
        """The slot (``l`` or ``k``) of unit ``m`` of a component attached to ``attach``."""

    @abstractmethod
    def keys(self, inverse: Tensor, attach: str) -> Tensor:
        """A component's distinct-slot ids ``inverse [R, S]`` per unit: ``[R, M]``."""

    @abstractmethod
    def mixture_logits(
        self, log_prior: Tensor, on_c: Tensor | None, on_i: Tensor | None, size: int
    ) -> Tensor:
        """``b[a, r, m]`` from the prior ``[R, L, K]`` and the given modalities' terms on ``C``
        ``[A, R, L]`` and on ``i`` ``[A, R, K]``: ``[A, R, M]``."""


class _OnOneIndex(Units):
    """Every sampled modality is on the same index (``C`` or ``i``): a unit is a slot of that
    index, so a component's slot is the unit and its distinct-slot ids are the unit keys."""

    @property
    def logit_width(self) -> int:
        return max(self.L, self.K)

    def slot(self, m: Tensor, attach: str) -> Tensor:
        return m

    def keys(self, inverse: Tensor, attach: str) -> Tensor:
        return inverse


class OnConcepts(_OnOneIndex):
    """Every sampled modality is on ``C`` (the paper's words): ``m = l``, ``o = k``."""

    name = "C"

    def __init__(self, L: int, K: int) -> None:
        super().__init__(L, K)
        self.M, self.O = L, K

    def split(self, t: Tensor) -> Tensor:
        return t

    def lk_index(self, m: Tensor, o: Tensor) -> Tensor:
        return m * self.K + o

    def mixture_logits(
        self, log_prior: Tensor, on_c: Tensor | None, on_i: Tensor | None, size: int
    ) -> Tensor:
        return _sum_other(log_prior, on_c, on_i, size)


class OnPositions(_OnOneIndex):
    """Every sampled modality is on ``i``: ``m = k``, ``o = l``."""

    name = "i"

    def __init__(self, L: int, K: int) -> None:
        super().__init__(L, K)
        self.M, self.O = K, L

    def split(self, t: Tensor) -> Tensor:
        return t.transpose(-1, -2)

    def lk_index(self, m: Tensor, o: Tensor) -> Tensor:
        return o * self.K + m

    def mixture_logits(
        self, log_prior: Tensor, on_c: Tensor | None, on_i: Tensor | None, size: int
    ) -> Tensor:
        return _sum_other(log_prior.transpose(-1, -2), on_i, on_c, size)


class OnPairs(Units):
    """Sampled modalities on both indices: ``m = l K + k`` (``M = L K``), no other index."""

    name = "Ci"

    def __init__(self, L: int, K: int) -> None:
        super().__init__(L, K)
        self.M, self.O = L * K, 1

    def split(self, t: Tensor) -> Tensor:
        return t.flatten(-2).unsqueeze(-1)

    def lk_index(self, m: Tensor, o: Tensor) -> Tensor:
        return m

    def slot(self, m: Tensor, attach: str) -> Tensor:
        return m // self.K if attach == "C" else m % self.K

    def keys(self, inverse: Tensor, attach: str) -> Tensor:
        R = inverse.shape[0]
        spread = inverse[:, :, None] if attach == "C" else inverse[:, None, :]
        return spread.expand(R, self.L, self.K).reshape(R, self.M)

    def mixture_logits(
        self, log_prior: Tensor, on_c: Tensor | None, on_i: Tensor | None, size: int
    ) -> Tensor:
        return log_terms(log_prior, on_c, on_i, size).flatten(-2)


class NoUnits(Units):
    """Nothing is sampled (every modality given, or none observable yet): one unit, ``o = (l,
    k)``."""

    name = "none"

    def __init__(self, L: int, K: int) -> None:
        super().__init__(L, K)
        self.M, self.O = 1, L * K

    def split(self, t: Tensor) -> Tensor:
        return t.flatten(-2).unsqueeze(-2)

    def lk_index(self, m: Tensor, o: Tensor) -> Tensor:
        return o

    def slot(self, m: Tensor, attach: str) -> Tensor:
        raise RuntimeError("no modality is sampled: there is no slot to draw from")

    def keys(self, inverse: Tensor, attach: str) -> Tensor:
        raise RuntimeError("no modality is sampled: there are no unit keys")

    def mixture_logits(
        self, log_prior: Tensor, on_c: Tensor | None, on_i: Tensor | None, size: int
    ) -> Tensor:
        terms = log_terms(log_prior, on_c, on_i, size).flatten(-2)
        return torch.logsumexp(terms, -1, keepdim=True)


def units_of(sampled: Sequence[Component], L: int, K: int) -> Units:
    """The :class:`Units` of the sampled components' attachments."""
    on_c = any(c.attach == "C" for c in sampled)
    on_i = any(c.attach == "i" for c in sampled)
    kind = {
        (True, True): OnPairs,
        (True, False): OnConcepts,
        (False, True): OnPositions,
        (False, False): NoUnits,
    }
    return kind[on_c, on_i](L, K)


class PseudoObservationTables:
    """Per-decision tables shared by
    :class:`~spcoae_torch.planners.information_gain.InformationGain` and
    :class:`~spcoae_torch.planners.entropy.EntropyPlanner`.

    Args:
        model: the composed model.
        state: the particles.
        given: names of the given modalities (the candidates' keys); the rest are sampled.

    Attributes:
        units: the :class:`Units` of the sampled modalities (``M = units.M`` of them).
        unit_inverse: ``[R, M]`` the distinct unit ``u < U`` of each (particle, unit).
        U: the number of distinct units.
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
        self.units = units_of(self.sampled, self.L, self.K)
        self.M = self.units.M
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
        """The distinct units: a unit's key is the distinct slot of every sampled component."""
        keys = [self.units.keys(self.slots[c.name].inverse, c.attach) for c in self.sampled]
        if not keys:  # nothing sampled: one unit
            self.unit_inverse = torch.zeros(self.R, 1, dtype=torch.long, device=self.device)
            self.unit_slot: dict[str, Tensor | None] = {}
            self.U = 1
        elif len(keys) == 1:
            self.unit_inverse = keys[0]
            self.unit_slot = {self.sampled[0].name: None}  # the identity
            self.U = self.slots[self.sampled[0].name].count
        else:  # the distinct (slot, slot, ..) tuples in lexicographic order, ranked pairwise
            inverse = keys[0].reshape(-1)
            for c, k in zip(self.sampled[1:], keys[1:], strict=True):
                pairs = inverse * self.slots[c.name].count + k.reshape(-1)
                _, inverse = torch.unique(pairs, return_inverse=True)  # 1-D: a sort
            first = first_rows(inverse)  # [U]: a (particle, unit) of each distinct unit
            self.unit_inverse = inverse.reshape(self.R, self.M)
            self.unit_slot = {
                c.name: k.reshape(-1)[first] for c, k in zip(self.sampled, keys, strict=True)
            }
            self.U = first.shape[0]

    def component_slots(self, units: Tensor, component: Component) -> Tensor:
        """The distinct slot of sampled ``component`` (a row of ``slots[name].unique``) in each
        distinct unit ``units [..]`` (long, ``< U``): ``[..]``."""
        index = self.unit_slot[component.name]
        return units if index is None else index[units]

    def unit_to_slot(self, m: Tensor, component: Component) -> Tensor:
        """The slot of ``component`` (``l`` or ``k``) of unit index ``m``."""
        return self.units.slot(m, component.attach)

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
        return log_terms(self.log_prior, on_c, on_i, size)

    def mixture_logits(self, on_c: Tensor | None, on_i: Tensor | None, size: int) -> Tensor:
        """``b[a, r, m]``: the log weight of unit ``m`` in ``p(x_a, S | Z^r)``, ``[A, R, M]``.

        ``Σ_m exp(b) = p(x_a | Z^r)``; ``softmax_m(b) = p(unit | x_a, Z^r)``.
        """
        return self.units.mixture_logits(self.log_prior, on_c, on_i, size)

    # -- sampled modalities ---------------------------------------------------------------------
    def unit_log_likelihood(self, values: dict[str, Tensor], size: int) -> Tensor:
        """``log p(S_n | u)`` of ``size`` pseudo-observations ``values[name] [N, *event]``:
        ``[N, U]``."""
        per_component = {}
        for c in self.sampled:
            x = _event_batch(values[c.name], c)
            per_component[c.name] = c.log_predictive(self.slots[c.name].unique, x)[..., 0]
        return self.unit_sum(per_component, size)

    def unit_sum(self, per_component: dict[str, Tensor], size: int) -> Tensor:
        """Σ over the sampled components of ``per_component[name] [N, U_c]``, per unit:
        ``[N, U]`` (zeros when nothing is sampled)."""
        terms = []
        for c in self.sampled:
            t = per_component[c.name]
            index = self.unit_slot[c.name]
            if index is not None:
                t = at_columns(t, index)
            terms.append(t)
        return self._total(terms, size)

    def _total(self, terms: list[Tensor], size: int) -> Tensor:
        """The sum of the components' ``terms [N, U]`` in the sampled components' order
        (zeros ``[size, U]`` when nothing is sampled)."""
        total = None
        for t in terms:
            total = t if total is None else total + t
        if total is None:
            return torch.zeros(size, self.U, device=self.device, dtype=self.dtype)
        return total

    def entropy_change(self, component: Component, x: Tensor) -> Tensor:
        """``H[Θ_c | slot + x] − H[Θ_c | slot]`` for every distinct slot of ``component``:
        ``x [N, *event]`` -> ``[N, U_c]`` (through ``update`` and ``entropy``)."""
        unique = self.slots[component.name].unique
        U = self.slots[component.name].count
        slot = torch.zeros(x.shape[0], U, dtype=torch.long, device=self.device)
        after = component.entropy(component.update(unique, _event_batch(x, component), slot))
        return after[..., 0] - component.entropy(unique)[..., 0]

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

    def _draw_units(
        self, logits: Tensor, rows: Tensor | None, num: int, generator: torch.Generator
    ) -> tuple[Tensor, Tensor]:
        """The unit ``m [A, num, R_b]`` of each pseudo-observation, ``(l, k) ~ p(C, i | x_a,
        Z^r)`` from ``logits`` ``b [A, R_b, M]`` of the particles ``rows``, and its distinct
        unit ``u < U``, ``[A num R_b]``."""
        units = categorical(logits, generator, num).permute(0, 2, 1)  # [A, num, R_b]
        inverse = self.unit_inverse if rows is None else self.unit_inverse[rows]  # [R_b, M]
        distinct = inverse.expand(units.shape[0], num, -1, -1).gather(-1, units.unsqueeze(-1))
        return units, distinct.reshape(-1)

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
        units, distinct = self._draw_units(logits, rows, num, generator)
        values = {}
        for c in self.sampled:  # from one "particle" whose slots are c's distinct slots
            slot = self.component_slots(distinct, c).unsqueeze(-1)  # [A num R_b, 1]
            unique = {key: t.transpose(0, 1) for key, t in self.slots[c.name].unique.items()}
            x = c.sample(unique, slot, generator)  # [A num R_b, 1, *event]
            values[c.name] = x.reshape(*units.shape, *x.shape[2:])
        return values, units

    @functools.cached_property
    def _scorers(self) -> dict[str, Callable[[Tensor, torch.Generator], Tensor]]:
        """Each sampled component's ``sample_scorer`` of its distinct slots at the distinct
        units (its slot in each, ``unit_slot``), made on the first
        :meth:`sample_log_likelihood` and shared by every chunk of the decision."""
        return {
            c.name: c.sample_scorer(self.slots[c.name].unique, self.unit_slot[c.name])
            for c in self.sampled
        }

    def sample_log_likelihood(
        self, logits: Tensor, rows: Tensor | None, num: int, generator: torch.Generator
    ) -> Tensor:
        """``log p(S | u)`` against every distinct unit of the pseudo-observations that
        :meth:`sample` draws with the same arguments and generator state (the same draws), as
        :meth:`unit_log_likelihood` of them, through each component's ``sample_scorer`` at
        its slot of every unit (no dense events where a component scores its draws itself,
        and no gather where it scores at the units): ``[A, num, R_b, U]``."""
        units, distinct = self._draw_units(logits, rows, num, generator)
        terms = [
            self._scorers[c.name](self.component_slots(distinct, c), generator)  # [N, U]
            for c in self.sampled
        ]
        return self._total(terms, distinct.shape[0]).reshape(*units.shape, self.U)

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
        peak = finite_or_zero(peak)
        total = torch.zeros_like(peak).scatter_add_(1, index, (flat - peak.gather(1, index)).exp())
        return total.log() + peak


def softmax(logits: Tensor) -> Tensor:
    """``softmax`` over the last dim; several times faster than ``torch.softmax`` on the CPU
    for short float64 rows."""
    e = shifted_exp(logits)
    return e / e.sum(-1, keepdim=True)


def _finite_max(t: Tensor, dim: int) -> Tensor:
    """``amax`` along ``dim`` (kept), 0 where it is not finite (a row of ``-inf``)."""
    return t.amax(dim, keepdim=True).nan_to_num_(nan=0.0, posinf=0.0, neginf=0.0)


def _aligned(t: Tensor, letters: str, target: str) -> Tensor:
    """``t`` (dims named by ``letters``) as a view broadcastable to ``target``'s dims."""
    order = [letters.index(c) for c in target if c in letters]
    view = t.permute(order)
    shape = [view.shape[order.index(letters.index(c))] if c in letters else 1 for c in target]
    return view.reshape(shape)


def _is_matmul(a: str, b: str, out: str) -> bool:
    """Whether ``a,b->out`` is a (batched) matrix product ``...nk,...kp->...np``."""
    return (
        len(a) == len(b) == len(out) >= 2
        and a[:-2] == b[:-2] == out[:-2]
        and a[-1] == b[-2]
        and out[-2:] == a[-2] + b[-1]
    )


def log_einsum(
    equation: str, log_a: Tensor, log_b: Tensor, *, shift_b_first: bool = False
) -> Tensor:
    """``log einsum(equation, exp(log_a), exp(log_b))`` for one contracted index ``k``, e.g.
    ``"rmo,aro->arm"``: ``log Σ_o exp(log_a[r, m, o] + log_b[a, r, o])``.

    The planners' one log-space matrix product (the mixtures of Eq. p_Xa over the slots, the
    numerators and denominators of Eq. draw_Z_X_a over the particles and distinct units).
    Each factor is shifted by its maximum over ``k``, so it costs one ``exp`` per element of
    each factor and one product, with no copy holding every term; the shifts are added back
    afterwards (``log_b``'s first with ``shift_b_first``: the order changes the last bit, and
    each caller keeps the one its recorded results were computed with). Entries whose
    product falls below the dtype's smallest normal number (every term more than ~708 nats
    below the factors' maxima in float64, ~87 in float32: 0, or subnormal with digits lost)
    are redone with ``logsumexp``, those entries only. A plain (batched) matrix product
    ``"...nk,...kp->...np"`` goes to ``torch.matmul`` (``mm`` in 2-D), any other contraction
    to ``torch.einsum`` (a permuted ``bmm``).

    Args:
        equation: ``"A,B->O"`` with single-letter dims, exactly one letter ``k`` in ``A`` and
            ``B`` but not in ``O``; every other letter of ``A`` and ``B`` in ``O``.
        log_a, log_b: the log factors, dims named by ``A`` and ``B``.

    Returns:
        the log contraction, dims named by ``O``.
    """
    inputs, out_letters = equation.replace(" ", "").split("->")
    a_letters, b_letters = inputs.split(",")
    (k,) = set(a_letters) & set(b_letters) - set(out_letters)
    a_max = _finite_max(log_a, a_letters.index(k))
    b_max = _finite_max(log_b, b_letters.index(k))
    ea, eb = (log_a - a_max).exp(), (log_b - b_max).exp()
    if _is_matmul(a_letters, b_letters, out_letters):
        product = torch.matmul(ea, eb)
    else:
        product = torch.einsum(equation, ea, eb)
    full = out_letters + k
    a_shift = _aligned(a_max, a_letters, full)[..., 0]
    b_shift = _aligned(b_max, b_letters, full)[..., 0]
    tiny = torch.finfo(product.dtype).tiny
    # one pass: every factor is at most 1, so only a product below ``tiny`` (or NaN) is lost
    lost = product.numel() > 0 and not bool(product.amin() >= tiny)
    where = (product < tiny).nonzero(as_tuple=True) if lost else None
    if shift_b_first:
        out = product.log_() + b_shift + a_shift
    else:
        out = product.log_() + a_shift + b_shift
    if where is not None and where[0].numel():
        shape = (*out.shape, log_a.shape[a_letters.index(k)])
        terms = (
            _aligned(log_a, a_letters, full).expand(shape)[where]
            + _aligned(log_b, b_letters, full).expand(shape)[where]
        )  # [n_bad, K]
        out[where] = torch.logsumexp(terms, -1)
    return out
