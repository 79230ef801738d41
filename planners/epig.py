"""``epig``: the expected predictive information gain (Bickford Smith, Kirsch, Farquhar, Gal,
Foster and Rainforth, "Prediction-oriented Bayesian active learning", AISTATS 2023).

For candidate ``a`` (given modalities ``x_a``, the position) and a target ``t`` (``x_t``),
the sampled modalities heard there (the words, ``S_a`` and ``S_t``) have under the particles
(weights ``w_r``) the joint predictive

    P(S_a, S_t) = Σ_r w_r p_r(S_a | x_a) p_r(S_t | x_t; x_a, S_a),

where ``p_r(S_a | x_a)`` is particle ``r``'s predictive at ``x_a`` (the line after Eq. p_Xa)
and ``p_r(S_t | x_t; x_a, S_a)`` its predictive at ``x_t`` after the one-step
Rao-Blackwellised update with ``(x_a, S_a)``: the new observation goes to every cell ``(l, k)``
with its posterior ``p_r(l, k | x_a, S_a)`` (Eq. qn) and the target's predictive is taken under
each updated state,

    p_r(S_t | x_t; x_a, S_a) = Σ_{l,k} p_r(l, k | x_a, S_a) p(S_t | x_t, Z^r + (x_a, S_a) at l, k).

So within one particle, two candidates of one unvisited room share the new concept: the answer
at one tells the other, even when every particle predicts the room alike (where the mutual
information between the particle and the words, the IG's ``conditional`` form, is near 0).
The utility is the mutual information of the words, averaged over the targets ``t ∈ T``:

    EPIG(a) = (1/|T|) Σ_t I(S_a; S_t) = (1/|T|) Σ_t Σ_{s_a,s_t} P log [P(s_a, s_t) / P(s_a) P(s_t)]

in nats. The words are invariant to relabelling the concepts, so EPIG is too. Targets
(``targets=``): every unvisited candidate (default; all of them when every candidate has been
visited or the caller does not say), ``"all"`` candidates, or a user-given mapping of the given
modalities to ``[T, *event]``; ``max_targets`` keeps a fixed random subset (seeded by
``target_seed``, the same for every decision with the same targets).

How it is computed. Particles with equal states up to relabelling (copies after resampling,
label-permuted particles: :func:`distinct_particles`) are merged, their weights summed:
``D <= R`` distinct particles. In the units of
:mod:`spcoae_torch.planners.tables` (``m`` the slot the sampled modalities hang from, ``o`` the
other index: ``(m, o) = (l, k)`` for words on ``C``), the update at cell ``(m*, o*)`` changes
only row ``m*`` and column ``o*`` of the target's terms (the prior over ``(C, i)`` up to a
constant, the given modalities' slot ``m*`` or ``o*``, the sampled modalities' slot ``m*``).
With ``Λ_t[m, o] = log p(C, i | Z^r) + log p(x_t | ·)`` before the update, ``κ`` the prior's
change, ``ΔU``/``ΔO`` the change of the given log predictives at ``x_t`` of slot ``m*``/``o*``
once ``x_a`` is added, the target's log weight of unit ``m`` is

    G[m] = logaddexp(LSE_{o≠o*} Λ_t[m, o],  Λ_t[m, o*] + κ[m, o*] + ΔO)            (m ≠ m*)
    G[m*] = ΔU + logaddexp(LSE_{o≠o*} (Λ_t[m*, o] + κ[m*, o]),  Λ_t[m*, o*] + κ[m*, o*] + ΔO)

(in log space, nothing subtracted), ``π'_t = softmax(G)`` does not depend on ``S_a``, and

    p_r(s_t | x_t; cell, s_a) = Σ_{m≠m*} π'_t[m] p(s_t | m, Z^r) + π'_t[m*] p(s_t | m* ∪ s_a, Z^r).

A *triple* ``n = (a, r, cell)`` has mass ``μ_n = w_r p_r(cell | x_a)`` (``Σ_n μ_n = 1`` per
candidate). ``prune`` is a mass budget: each candidate's lightest triples whose masses sum to
at most ``prune`` are left out and the rest renormalised, so every ``P(s_a, s_t)`` moves by at
most ``prune`` in total variation (``prune=0`` keeps all). Alike cells (rows or columns that a
symmetry of the particle swaps: the empty slots) are merged first. At Experiment I scale
(benchmarks/decision.py's state, 33 distinct particles) the default ``1e-3`` keeps 257 of the
3300 (particle, cell) pairs per candidate.

- ``mode="exact"`` (a finite support of ``V`` values for the sampled modalities: the
  vocabulary, ``V = G``, for one-word utterances) sums over ``s_a`` and ``s_t``:
  ``P[a, t, s_a, s_t] = Σ_n μ_n p(s_a | m*_n) [Q_n(t, s_t) + π'_{n,t}[m*] p(s_t | m*_n ∪ s_a)]``
  with ``Q_n(t, s_t) = Σ_{m≠m*} π'_{n,t}[m] p(s_t | m)``. ``G[m]`` for ``m ≠ m*`` (the first
  line above) depends on a triple only through its *key* ``(a, d, o*)``, since the prior's
  change in the column ``o*`` off the row ``m*`` is the same for every ``m*`` (checked), so
  the weights ``exp(G[m ≠ m*])`` and their sums over the units, ``Σ_m`` and ``Σ_m ·
  p(s_t | m)``, are taken once per key; each triple puts ``G[m*]`` in the normaliser, its
  key's ``Σ_m`` are summed per candidate and own unit with the triple's ``μ_n / Z_n``, and the
  own unit's share of them is taken out once per such group (absolute rounding about 1e-16
  times the ratio of the key's sum to the triple's normaliser; where that ratio exceeds
  ε^-¼ (about 10⁴ in float64), or ``G[m*]`` exceeds the key's weights by more than ``exp``
  can hold, the triple's softmax is used, :meth:`EPIGProblem._own_unit_sums`). A key's
  ``G[m ≠ m*] = logaddexp(LSE_{o≠o*} Λ_t[m, o], Λ_t[m, o*] + κ + ΔO)`` (the first line
  above) differs from its column ``(d, o*)``'s only by ``ΔO``, one number per target, so the
  sums are built in linear space from the columns' (:class:`ColumnSums`, once per
  decision): ``α Σ_m e^{rest − ρ} p(s_t | m) + β Σ_m e^{col − χ} p(s_t | m)``, two scalars
  per key and target, with no log, ``exp`` or product over the units per key; the own unit's
  ``exp(G[m*] − peak)`` likewise from its (particle, cell) pair's two exponentials (once per
  decision, :meth:`EPIGProblem._pair_exps`), with no ``exp`` per triple.
  Cost ``O(D (L K)² + A D L K + D O T M V + N_k T V + N T V + A U T V²)``
  for ``N <= A D L K`` kept triples with ``N_k <= N`` keys (13 400 keys for 38 927 triples on
  benchmarks/decision.py's state, twelfth session), ``T`` targets and ``U`` distinct units (the cell
  posteriors and the prior's change per cell, the columns' sums, the sums of every key,
  every triple's share of its key's sums added to its group (candidate, own unit: 4 685
  groups there), then the joint from the groups, since ``p(s_a | m*)`` and the updated pair
  depend on a triple only through ``m*``); memory ``O(N_c T max(M,
  V) + A_c U T V + A_c T V²)`` per chunk of candidates, chunked to ``max_elements`` (the
  target tables ``[T, D, L, K]`` and the columns' sums, ``2 D O T (M + V + 2)`` values, are
  held whole).
- ``mode="sample"`` (multiword sentences, no finite support). The kept triples of a
  candidate are first summed into coefficients of its distinct units (:class:`UnitMixture`):
  for each *own unit* ``u*`` (a triple's own unit) ``c(u*) = Σ_{n: u*_n = u*} μ_n`` and
  ``C_t(u*) = Σ_{n: u*_n = u*} μ_n π'_{n,t}[m*]``, for each *pair* ``(u*, u)`` (the own unit
  and a unit of the triple's particle) ``B_t(u*, u) = Σ_{n: u*_n = u*} μ_n Σ_{m ≠ m*: u_m =
  u} π'_{n,t}[m]``.
  Then ``P(s_a) = Σ c(u*) p(s_a | u*)``, ``P(s_t) = Σ B_t(u*, u) p(s_t | u) + Σ C_t(u*)
  p(s_t | u*)`` (the second answer's marginal is the slot's predictive, by exchangeability)
  and ``P(s_a, s_t) = Σ B_t(u*, u) p(s_a | u*) p(s_t | u) + Σ C_t(u*) p(s_a | u*) p(s_t | u* ∪
  s_a)``, exactly. The answers are drawn from the same tables: for every own unit, ``J`` draws
  (weight ``c(u*) / J``, stratified by own unit) of ``S_a ~ p(· | u*)``, a target ``t``
  uniform, the target's unit (``u`` with weight ``B_t(u*, u)``, or ``u* ∪ S_a`` with
  ``C_t(u*)``; they sum to ``c(u*)``) and ``S_t`` from it (``Component.sample`` of the unit's
  slot, after ``Component.update`` for ``u* ∪ S_a``). Each draw adds ``log P(s_a, s_t) −
  log P(s_a) − log P(s_t)``: the law of ``(s_a, t, s_t)`` is that of drawing a particle, its
  cell, ``S_a`` and ``S_t`` (the term depends on nothing else), with ``J Q_a`` draws per
  candidate (``Q_a <= U`` own units) rather than ``J D``. The estimate is unbiased given the
  kept triples when the sampled predictive is exchangeable (the Pólya word predictive, the
  paper's with one word per bag, continuous components). The paper's plug-in predictive with
  bags of several words (Experiment II's default) is not, so ``Σ C_t(u*) p(s_t | u*)`` is not
  the marginal of the ``S_t`` drawn from ``u* ∪ S_a``, and the estimate is of the mutual
  information plus a Kullback-Leibler term: on a toy state (12 particles, three words, bags
  of five) the exact mutual information is 0.2802 and the term 0.0175 (their sum 0.2977),
  and 8 seeds at J = 3000 give 0.2985 ± 0.003 (the per-particle draws before: 0.2999 ±
  0.003); with bags of two the term is 0.0016-0.0021, with the Pólya predictive 0. Cost
  ``O(N T (L + K + M) + A J U (P_a + U E))`` with ``N_a`` kept triples per candidate, ``P_a <=
  min(U², N_a M)`` pairs, ``U`` distinct units, ``E`` the elements of one pseudo-observation
  (``G`` for a bag of words).
- ``mode="auto"`` (default): exact when there is a finite support of at most ``max_support``
  values, else sample.

``A`` candidates, ``T`` targets, ``R`` particles (``D`` distinct), ``J`` draws per own unit
(sample mode), ``L``/``K`` slots (``M`` units), ``G`` vocabulary. The sampled modalities must
all hang from one index (``C``, as the words, or ``i``): ``ValueError`` otherwise.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields

import torch
from torch import Tensor

from spcoae_torch.models.base import Component, Stats, first_rows, select_rows
from spcoae_torch.planners.base import (
    MAX_ELEMENTS,
    Planner,
    Scores,
    ScoringInputs,
    check_num_pseudo,
)
from spcoae_torch.planners.distinct import distinct_particles
from spcoae_torch.planners.registry import option, register_planner
from spcoae_torch.planners.tables import PseudoObservationTables, log_einsum, softmax
from spcoae_torch.planners.travel_cost import WithTravelCost, check_eta
from spcoae_torch.rng import finite_or_zero

MODES: tuple[str, ...] = ("auto", "exact", "sample")
TARGETS: tuple[str, ...] = ("unvisited", "all")
#: ``epig-cost``'s default η per cell (docs/planners.md, "EPIG's η").
EPIG_ETA = 0.0001


def _flat_batch(stats: Stats, batch: int) -> Stats:
    """Statistics ``[*B, R, S, ...]`` (``update``'s output, ``batch = len(B) + 1`` leading
    dims) as ``prod(B) R`` particles ``[N, S, ...]``."""
    return {key: t.flatten(0, batch - 1) for key, t in stats.items()}


def _updated_log_predictive(
    component: Component, unique: Stats, x_new: Tensor, x_at: Tensor
) -> Tensor:
    """``log p(x_at[t] | slot u ∪ x_new[a]) − log p(x_at[t] | slot u)`` for every distinct slot
    ``u`` (``unique``: ``U`` one-slot particles): ``x_new [A, *event]``, ``x_at [T, *event]``
    -> ``[T, A, U]``."""
    U = next(iter(unique.values())).shape[0]
    A = x_new.shape[0]
    zeros = torch.zeros(A, U, dtype=torch.long, device=x_new.device)
    updated = component.update(unique, x_new.unsqueeze(1), zeros)  # [A, U, 1, ...]
    event = x_at.shape[1:]
    after = component.log_predictive(_flat_batch(updated, 2), x_at.reshape(-1, 1, *event))
    before = component.log_predictive(unique, x_at.reshape(-1, 1, *event))  # [T, U, 1]
    return after[..., 0].reshape(-1, A, U) - before[..., 0].unsqueeze(1)


class ExpectedPredictiveInformationGain(Planner):
    """EPIG of each candidate (module docstring), nats averaged over the targets.

    Args:
        mode: ``"auto"`` (default: exact when the sampled modalities have a finite support of
            at most ``max_support`` values), ``"exact"`` or ``"sample"``.
        num_pseudo: ``J``, draws per candidate and distinct own unit (sample mode).
        targets: ``"unvisited"`` (default: the candidates not visited, ``inputs.visited``),
            ``"all"`` candidates, or a mapping of the given modalities' names to ``[T,
            *event]`` target values.
        max_targets: score against a fixed random subset of this many targets (``None``: all).
        target_seed: the seed of that subset.
        prune: leave out each candidate's lightest (particle, cell) triples of total mass at
            most this (module docstring).
        max_support: the largest joint support enumerated.
        max_elements: bound on the elements of the chunked intermediate tensors.
    """

    name = "epig"

    def __init__(
        self,
        mode: str = "auto",
        num_pseudo: int = 10,
        *,
        targets: str | Mapping[str, Tensor] = "unvisited",
        max_targets: int | None = None,
        target_seed: int = 0,
        prune: float = 1e-3,
        max_support: int = 4096,
        max_elements: int = MAX_ELEMENTS,
    ) -> None:
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
        check_num_pseudo(num_pseudo)
        if isinstance(targets, str):
            if targets not in TARGETS:
                raise ValueError(
                    f"targets must be one of {TARGETS} or a mapping of the given modalities "
                    f"to [T, *event] values, got {targets!r}"
                )
        elif not isinstance(targets, Mapping) or not targets:
            raise ValueError(f"targets must be one of {TARGETS} or a non-empty mapping")
        if max_targets is not None:
            _check_int(max_targets, "max_targets", 1)
        _check_int(target_seed, "target_seed", 0)
        if not (isinstance(prune, int | float) and 0 <= prune < 1):
            raise ValueError(f"prune must be a number in [0, 1), got {prune!r}")
        _check_int(max_support, "max_support", 1)
        _check_int(max_elements, "max_elements", 1)
        self.mode, self.num_pseudo, self.targets = mode, num_pseudo, targets
        self.max_targets, self.target_seed, self.prune = max_targets, target_seed, float(prune)
        self.max_support, self.max_elements = max_support, max_elements

    def __repr__(self) -> str:
        targets = self.targets if isinstance(self.targets, str) else "given"
        return (
            f"ExpectedPredictiveInformationGain(mode={self.mode!r}, num_pseudo="
            f"{self.num_pseudo}, targets={targets!r}, max_targets={self.max_targets})"
        )

    def target_values(self, inputs: ScoringInputs) -> dict[str, Tensor]:
        """The targets' given values ``[T, *event]`` (the subset, if ``max_targets``)."""
        if isinstance(self.targets, str):
            chosen = torch.ones(inputs.num_candidates, dtype=torch.bool)
            if self.targets == "unvisited" and inputs.visited is not None:
                unvisited = ~inputs.visited.cpu()
                chosen = unvisited if bool(unvisited.any()) else chosen
            index = chosen.nonzero().flatten().to(inputs.weights.device)
            values = {name: x[index] for name, x in inputs.candidates.items()}
        else:
            values = _check_targets(self.targets, inputs)
        T = next(iter(values.values())).shape[0]
        if self.max_targets is not None and T > self.max_targets:
            generator = torch.Generator().manual_seed(self.target_seed)
            keep = torch.randperm(T, generator=generator)[: self.max_targets].sort().values
            keep = keep.to(inputs.weights.device)
            values = {name: x[keep] for name, x in values.items()}
        return values

    def evaluate(self, inputs: ScoringInputs) -> Scores:
        """``EPIG(a)`` as both the utilities and the information gain: ``[A]``."""
        problem = EPIGProblem(inputs, self.target_values(inputs), self)
        if not problem.tables.sampled:  # nothing to hear yet (no word known): nothing to learn
            zero = torch.zeros_like(inputs.weights[:1]).expand(inputs.num_candidates).clone()
            return Scores(zero, zero)
        support = problem.tables.support(self.max_support)
        if self.mode == "exact" or (self.mode == "auto" and support is not None):
            if support is None:
                names = [c.name for c in problem.tables.sampled]
                raise ValueError(
                    f"exact mode needs a finite support of at most {self.max_support} values "
                    f"for the sampled modalities {names} (a bag of words has one for "
                    "one-word pseudo-utterances); use mode='sample'"
                )
            out = problem.exact(*support)
        else:
            out = problem.sample(inputs.require_generator("sampling EPIG"), self.num_pseudo)
        return Scores(out, out)


def _check_int(value: object, name: str, low: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise ValueError(f"{name} must be an int >= {low}, got {value!r}")


def _check_targets(targets: Mapping[str, Tensor], inputs: ScoringInputs) -> dict[str, Tensor]:
    """User-given targets as the candidates' dtype and device (``ValueError`` naming a bad
    name, shape or value)."""
    if set(targets) != set(inputs.candidates):
        raise ValueError(
            f"targets name {sorted(targets)}, the candidates {sorted(inputs.candidates)}: "
            "give every given modality and nothing else"
        )
    values, size = {}, None
    for name, value in targets.items():
        like = inputs.candidates[name]
        x = torch.as_tensor(value, device=like.device, dtype=like.dtype)
        if x.dim() != like.dim() or x.shape[1:] != like.shape[1:] or x.shape[0] == 0:
            raise ValueError(
                f"targets[{name!r}] must be [T, {', '.join(map(str, like.shape[1:]))}] with "
                f"T >= 1, got {tuple(x.shape)}"
            )
        if not bool(torch.isfinite(x).all()):
            raise ValueError(f"targets[{name!r}] has non-finite values")
        if size is not None and x.shape[0] != size:
            raise ValueError(f"target batches differ in size: {size} and {x.shape[0]}")
        values[name], size = x, x.shape[0]
    return values


@dataclass(frozen=True)
class Triples:
    """The kept (candidate, particle, cell) triples of a chunk of candidates, grouped by
    candidate.

    The target's log unit weights after the update, ``G[m]`` (module docstring), depend on the
    triple through its candidate, particle and other index ``(a, d, o*)`` for every unit but
    the own one ``m*``: ``G[m ≠ m*] = logaddexp(rest[c, t, m], col[c, t, m] + delta[k, t])``
    with the *column* ``c = (d, o*)``'s tables (``rest = LSE_{o≠o*} Λ_t[m, o]``, ``col =
    Λ_t[m, o*] + κ``, shared by every candidate) and the *key* ``k = (a, d, o*)``'s change of
    the given modalities ``delta`` (``ΔO``); the own unit's weight per triple, ``G[m*] =
    logaddexp(pair_row, pair_star + ΔO) + ΔU`` from the tables of its (particle, cell)
    *pair* (shared by every candidate) and the change ``ΔU`` of the given modalities on the
    units' index (:meth:`own_logits`). :meth:`logits` puts them together.

    Attributes:
        a, d, m, o: ``[N]`` the candidate (within the chunk), particle, unit and other index.
        log_mass: ``[N]`` ``log μ_n``, renormalised over each candidate's kept triples.
        key: ``[N]`` the key ``(a, d, o*)`` of each triple, in ``[0, K)``.
        column: ``[K]`` the column ``d O + o*`` of each key, in ``[0, D O)``.
        delta: ``[K, T]`` ``ΔO`` of every key.
        rest, col: ``[D O, T, M]`` the columns' tables (the problem's, not copied).
        units: ``[N, M]`` the distinct unit of each of the particle's units.
        pair: ``[N]`` the (particle, cell) pair of each triple, in ``[0, P)``.
        pair_row, pair_star: ``[P, T]`` the pairs' ``LSE_{o≠o*} (Λ_t[m*, o] + κ[m*, o])`` and
            ``Λ_t[m*, o*] + κ[m*, o*]`` (the problem's).
        unit_change: ``[N, T]`` ``ΔU`` of every triple, ``None`` where no given modality
            hangs from the units' index.
    """

    a: Tensor
    d: Tensor
    m: Tensor
    o: Tensor
    log_mass: Tensor
    key: Tensor
    column: Tensor
    delta: Tensor
    rest: Tensor
    col: Tensor
    units: Tensor
    pair: Tensor
    pair_row: Tensor
    pair_star: Tensor
    unit_change: Tensor | None

    def own_logits(self, n: Tensor) -> Tensor:
        """``G[m*]`` of triples ``n [N_b]`` at every target: ``[N_b, T]``."""
        p = self.pair.index_select(0, n)
        after = self.pair_star.index_select(0, p) + self.delta.index_select(0, self.key[n])
        own = torch.logaddexp(self.pair_row.index_select(0, p), after)
        return own if self.unit_change is None else own + self.unit_change.index_select(0, n)

    def key_logits(self, k: Tensor) -> Tensor:
        """``G[m ≠ m*]`` of keys ``k [K_b]`` at every target and unit: ``[K_b, T, M]``."""
        c = self.column.index_select(0, k)
        delta = self.delta.index_select(0, k).unsqueeze(-1)
        return torch.logaddexp(self.rest.index_select(0, c), self.col.index_select(0, c) + delta)

    def logits(self, n: Tensor) -> Tensor:
        """``G`` of triples ``n [N_b]``, the target's log unit weights after the update, at
        every target and unit: ``[N_b, T, M]``."""
        return self._with_own(self.key_logits(self.key.index_select(0, n)), n)

    def all_logits(self) -> Tensor:
        """``G`` of every triple at every target, ``[N, T, M]``: each key's once (``[K, T,
        M]``), then each triple's own unit."""
        keys = torch.arange(self.delta.shape[0], device=self.delta.device)
        n = torch.arange(self.key.shape[0], device=self.key.device)
        return self._with_own(self.key_logits(keys).index_select(0, self.key), n)

    def _with_own(self, G: Tensor, n: Tensor) -> Tensor:
        """``G [N_b, T, M]`` of triples ``n [N_b]`` with each one's own unit ``m*`` set to
        its ``G[m*]``."""
        at = self.m.index_select(0, n)[:, None, None].expand(-1, G.shape[1], 1)
        return G.scatter(-1, at, self.own_logits(n).unsqueeze(-1))


@dataclass(frozen=True)
class ColumnSums:
    """The columns' tables of :class:`Triples` in linear space, for the exact mode's sums over
    the units: with ``ρ = max_m rest`` and ``χ = max_m col`` (per column and target),
    ``E_rest = exp(rest − ρ)``, ``E_col = exp(col − χ)`` (kept as ``[D O M, T]``, a row per
    column and unit, so a triple's own unit is one row), their sums over the units ``[D O,
    T]`` and ``Σ_m E p(v | m)`` ``[D O, T, V]``. A key's weights
    ``exp(G[m ≠ m*] − peak)``, with ``peak = max(ρ, χ + ΔO)``, are then ``α E_rest + β E_col``
    with ``α = exp(ρ − peak)``, ``β = exp(χ + ΔO − peak)`` (one of them 1), and their sums
    ``α Σ E_rest + β Σ E_col``: two numbers per key and target instead of the ``M`` logs,
    ``exp`` and the product over the units of every key. Held whole, ``2 D O T (M + V + 2)``
    values, outside ``max_elements`` (like the target tables).

    Attributes:
        rest_peak, col_peak: ``[D O, T]`` ``ρ`` and ``χ`` (``-inf`` where every unit is).
        rest_exp, col_exp: ``[D O M, T]`` ``E_rest`` and ``E_col``, row ``c M + m``.
        rest_sum, col_sum: ``[D O, T]`` their sums over the units.
        rest_lik, col_lik: ``[D O, T, V]`` ``Σ_m E p(v | m)``.
    """

    rest_peak: Tensor
    col_peak: Tensor
    rest_exp: Tensor
    col_exp: Tensor
    rest_sum: Tensor
    col_sum: Tensor
    rest_lik: Tensor
    col_lik: Tensor

    @classmethod
    def of(cls, rest: Tensor, col: Tensor, units: Tensor, lik: Tensor) -> ColumnSums:
        """From the tables ``[D O, T, M]``, the distinct unit of each column's units ``[D O,
        M]`` and the probabilities ``lik [U, V]`` of every value under every unit."""
        by_unit = lik[units]  # [D O, M, V]

        def linear(x: Tensor) -> tuple[Tensor, Tensor, Tensor, Tensor]:
            peak = x.amax(-1)  # -inf where every unit is (no other column)
            e = (x - finite_or_zero(peak).unsqueeze(-1)).exp()
            return peak, e.transpose(1, 2).flatten(0, 1), e.sum(-1), torch.bmm(e, by_unit)

        (rp, re, rs, rl), (cp, ce, cs, cl) = linear(rest), linear(col)
        return cls(rp, cp, re, ce, rs, cs, rl, cl)


class EPIGProblem:
    """One decision of :class:`ExpectedPredictiveInformationGain`: the particles merged, the
    tables of the candidates and targets that every mode shares."""

    def __init__(
        self,
        inputs: ScoringInputs,
        targets: dict[str, Tensor],
        planner: ExpectedPredictiveInformationGain,
    ) -> None:
        self.inputs, self.targets, self.planner = inputs, targets, planner
        model = inputs.model
        distinct = distinct_particles(model, inputs.state, inputs.weights)
        self.state, self.weights = distinct.state, distinct.weights
        tables = PseudoObservationTables(model, self.state, list(inputs.candidates))
        self.tables, self.units = tables, tables.units
        if not tables.sampled:
            return  # nothing to hear: evaluate() scores 0 without the tables below
        if self.units.name not in ("C", "i"):
            raise ValueError(
                "EPIG needs the sampled modalities on one latent index; "
                f"{[(c.name, c.attach) for c in tables.sampled]} are on {self.units.name!r}"
            )
        self.D, self.M, self.O = self.state.num_particles, self.units.M, self.units.O
        self.T = next(iter(targets.values())).shape[0]
        self.kappa = self._prior_change()  # [D, M O, M, O]
        self.kappa_column = self._column_change()  # [D, O, M]
        lam_t = self._log_terms(targets)  # Λ_t: [T, D, M, O]
        self.lam_by_o = lam_t.permute(1, 3, 0, 2).contiguous()  # [D, O, T, M]
        self.lam_by_m = lam_t.permute(1, 2, 0, 3).contiguous()  # [D, M, T, O]
        # the columns' tables of Triples: LSE_{o ≠ o*} Λ_t[m, o] and Λ_t[m, o*] + κ, [D O*, T, M]
        self.rest = self._leave_one_out(lam_t).permute(1, 3, 0, 2).flatten(0, 1).contiguous()
        self.col = (self.lam_by_o + self.kappa_column.unsqueeze(2)).flatten(0, 1)
        self.column_units = tables.unit_inverse.repeat_interleave(self.O, 0)  # [D O, M]
        self._changes: dict[str, Tensor] = {}  # _given_change's whole tables, by component

    # -- shared tables ----------------------------------------------------------------------------
    def _log_terms(self, values: dict[str, Tensor]) -> Tensor:
        """``Λ[x, d, m, o] = log p(C, i | Z^d) + Σ_given log p(x | ·)``: ``[X, D, M, O]``."""
        X = next(iter(values.values())).shape[0]
        on_c, on_i = self.tables.given_terms(values)
        return self.units.split(self.tables.log_terms(on_c, on_i, X))

    def _prior_change(self) -> Tensor:
        """``κ[d, c, m, o]``: the change of ``log p(C=m, i=o | Z^d)`` once an observation is in
        cell ``c = m* O + o*``, less its value off row ``m*`` and column ``o*`` (a constant,
        which cancels in the target's softmax): ``[D, M O, M, O]``, zero off the cross."""
        M, O, prior = self.M, self.O, self.inputs.model.prior
        cell = torch.arange(M * O, device=self.tables.device)
        m_star, o_star = cell // O, cell % O
        lk = self.units.lk_index(m_star, o_star)
        n_ci = self.state.n_ci
        added = prior.cells(lk // self.tables.K, lk % self.tables.K, n_ci.dtype)  # [C, L, K]
        change = prior.log_prob(n_ci[:, None] + added) - prior.log_prob(n_ci)[:, None]
        change = self.units.split(change)  # [D, C, M, O]
        m_grid = torch.arange(M, device=cell.device)
        o_grid = torch.arange(O, device=cell.device)
        cross = (m_grid[None, :, None] == m_star[:, None, None]) | (
            o_grid[None, None, :] == o_star[:, None, None]
        )  # [C, M, O]
        if bool((~cross).any()):
            off = torch.where(cross, torch.nan, change)
            constant = off.flatten(2).nanmean(-1)  # [D, C]
            spread = (off - constant[..., None, None]).abs().nan_to_num(nan=0.0).amax()
            if float(spread) > _tolerance(change) * (1 + float(constant.abs().max())):
                raise ValueError(
                    "EPIG's update assumes the prior over (C, i) changes only in the row and "
                    "column of the new cell (up to a constant); this prior does not"
                )
            change = change - constant[..., None, None]
        return torch.where(cross, change, torch.zeros_like(change))

    def _column_change(self) -> Tensor:
        """``κ[d, (m*, o*), m, o*]`` for ``m ≠ m*``: the prior's change in the new cell's
        column off its row, ``[D, O*, M]``. It must not depend on ``m*`` (true of the paper's
        prior, where the new cell changes the counts of its concept: on the units of ``C`` the
        column off the row does not change, on those of ``i`` it changes by the concept's
        normaliser alike for every ``k``), so that ``G[m]``, ``m ≠ m*``, is the same for every
        ``m*`` (:class:`Triples`); ``ValueError`` otherwise."""
        M, O = self.M, self.O
        m = torch.arange(M, device=self.kappa.device)
        o = torch.arange(O, device=self.kappa.device)
        column = self.kappa[:, ((m + 1) % M)[None, :] * O + o[:, None], m[None, :], o[:, None]]
        every = self.kappa[:, m[:, None, None] * O + o[None, :, None], m, o[None, :, None]]
        other = m[:, None, None] != m[None, None, :]  # [M*, 1, M]: the unit is not m*
        spread = torch.where(other, (every - column[:, None]).abs(), 0.0).amax() if M > 1 else 0
        if float(spread) > _tolerance(self.kappa) * (1 + float(self.kappa.abs().max())):
            raise ValueError(
                "EPIG's update assumes the prior's change in the new cell's column, off its "
                "row, is the same for every unit of the cell; this prior's is not"
            )
        return column

    @staticmethod
    def _leave_one_out(lam: Tensor) -> Tensor:
        """``LSE_{o ≠ o*} lam[..., m, o]`` for every ``o*``: ``[..., M, O]`` -> ``[..., M, O]``,
        the log-space product with ``log(1 − I)`` (:func:`log_einsum`: linear space, shifted
        by each row's maximum, the entries that underflow redone by ``logsumexp``)."""
        O = lam.shape[-1]
        others = torch.zeros(O, O, dtype=lam.dtype, device=lam.device).fill_diagonal_(-torch.inf)
        return log_einsum("xo,op->xp", lam.reshape(-1, O), others).reshape(lam.shape)

    def _given_change(self, a0: int, a1: int, side: str) -> list[tuple[Tensor, Tensor]]:
        """For each given component on ``side`` (``"m"``: the units' index, ``"o"``: the
        other): its change at the targets once candidate ``a`` in ``a0:a1`` is added to each
        of its ``U_g`` distinct slots, ``[T, A_c, U_g]``, and the slots ``[D, S]``. Computed
        for every candidate at once, and kept for the other chunks, when that table (``T A
        U_g`` values) fits ``max_elements``; else for these candidates."""
        out = []
        for c in self.tables.given:
            on_m = c.attach == self.units.name
            if on_m != (side == "m"):
                continue
            slots = self.tables.slots[c.name]
            x, at = self.inputs.candidates[c.name], self.targets[c.name]
            size = self.T * x.shape[0] * slots.count
            if c.name not in self._changes and size <= self.planner.max_elements:
                self._changes[c.name] = _updated_log_predictive(c, slots.unique, x, at)
            if c.name in self._changes:
                change = self._changes[c.name][:, a0:a1]
            else:
                change = _updated_log_predictive(c, slots.unique, x[a0:a1], at)
            out.append((change, slots.inverse))
        return out

    # -- triples -----------------------------------------------------------------------------------
    def chunks(self, extra: int = 0, fixed: int = 0) -> list[tuple[int, int, Tensor, Tensor]]:
        """``(a0, a1, log p_d(cell | x_a) [A_c, D, M O], kept [A_c, D, M O])`` per chunk of
        candidates whose kept triples (all but the lightest, of mass ``<= prune``) fit
        ``max_elements`` at ``T max(M, O) + extra`` elements a triple and ``fixed`` a
        candidate, at least one candidate a chunk."""
        A, budget = self.inputs.num_candidates, self.planner.max_elements
        log_w = self.weights.log()[:, None]
        step = max(1, min(A, budget // max(1, self.D * self.units.logit_width)))
        logs = []
        for a0 in range(0, A, step):
            chunk = {name: x[a0 : a0 + step] for name, x in self.inputs.candidates.items()}
            lam = self._log_terms(chunk).flatten(-2)  # [A_c, D, C]
            logs.append(lam - torch.logsumexp(lam, -1, keepdim=True))
        log_post = self._merge_alike(torch.cat(logs))
        kept = _heaviest(log_post + log_w, self.planner.prune) & (log_post > -torch.inf)
        width = self.T * max(self.M, self.O) + extra
        sizes = [n * width + fixed for n in kept.flatten(1).sum(-1).tolist()]
        out, a0 = [], 0
        while a0 < A:
            a1, total = a0 + 1, sizes[a0]
            while a1 < A and total + sizes[a1] <= budget:
                total += sizes[a1]
                a1 += 1
            out.append((a0, a1, log_post[a0:a1], kept[a0:a1]))
            a0 = a1
        self._prepare_pairs(kept.any(0))
        return out

    def _prepare_pairs(self, used: Tensor) -> None:
        """The target terms of every (particle, cell) pair that some candidate keeps (``used
        [D, M O]``), which do not depend on the candidate: ``pair_star [P, T]`` =
        ``Λ_t[m*, o*] + κ[m*, o*]`` and ``pair_row [P, T]`` = ``LSE_{o≠o*} (Λ_t[m*, o] +
        κ[m*, o])``; ``pair_index [D, M O]`` (−1 where unused)."""
        d, c = used.nonzero(as_tuple=True)
        P = d.shape[0]
        self.pair_index = torch.full(used.shape, -1, dtype=torch.long, device=used.device)
        self.pair_index[d, c] = torch.arange(P, device=used.device)
        m, o = c // self.O, c % self.O
        kappa = self.kappa[d, c]  # [P, M, O]
        rows = torch.arange(P, device=used.device)
        self.pair_star = self.lam_by_o[d, o, :, m] + kappa[rows, m, o][:, None]
        row = self.lam_by_m[d, m] + kappa[rows, m][:, None]  # [P, T, O]
        other = torch.arange(self.O, device=used.device)[None, None, :] != o[:, None, None]
        self.pair_row = torch.logsumexp(row.masked_fill(~other, -torch.inf), -1)
        self.pair_column = d * self.O + o

    @staticmethod
    def _pair_exps(
        sums: ColumnSums, pair_row: Tensor, pair_star: Tensor, pair_column: Tensor
    ) -> tuple[Tensor, Tensor]:
        """``e_row = exp(pair_row − ρ)`` and ``e_cell = exp(pair_star − χ)`` of every pair (the
        ``[P, T]`` tables of :meth:`_prepare_pairs`) against the peaks of its column (``pair_column
        [P]``; :class:`ColumnSums`, 0 in place of ``-inf``): ``[P, T]`` each, so that a
        triple's ``exp(G[m*] − peak) = (α e_row + β e_cell) e^{ΔU}`` with its key's ``α``,
        ``β`` (no ``exp`` per triple). Neither comes near ``exp``'s range: ``pair_row`` is the
        own row's ``rest`` plus the prior's change on that row (so ``e_row <= e^{max κ}``),
        ``pair_star`` its ``col`` with the change at the cell itself in place of the column's
        (``e_cell <= e^{κ[m*, o*] − κ_col[m*]}``, up to e^4.6 measured); a triple beyond it
        falls back to its softmax all the same (:meth:`_own_unit_sums`)."""
        row = (pair_row - finite_or_zero(sums.rest_peak.index_select(0, pair_column))).exp()
        cell = (pair_star - finite_or_zero(sums.col_peak.index_select(0, pair_column))).exp()
        return row, cell

    def _merge_alike(self, log_post: Tensor) -> Tensor:
        """``log p_d(cell | x_a)`` ``[A, D, M O]`` with each class of alike cells merged into
        its first cell (the others ``-inf``).

        Two rows (units) of a particle are alike when their counts and the distinct slots of
        every component on the units' index are; two columns likewise on the other index
        (the empty slots, typically). Swapping alike rows (or columns) leaves the particle
        as it is, so the observation in either cell gives the same updated predictives: the
        cells' masses add up in one triple."""
        n = self.units.split(self.state.n_ci)  # [D, M, O]
        ids = {c.name: self.tables.slots[c.name].inverse for c in self.inputs.model.components}
        on_m = [ids[c.name] for c in self.inputs.model.components if c.attach == self.units.name]
        on_o = [ids[c.name] for c in self.inputs.model.components if c.attach != self.units.name]
        rows = _first_alike(torch.cat([n, *[i.unsqueeze(-1).to(n.dtype) for i in on_m]], -1))
        cols = _first_alike(
            torch.cat([n.transpose(1, 2), *[i.unsqueeze(-1).to(n.dtype) for i in on_o]], -1)
        )
        first = (rows[:, :, None] * self.O + cols[:, None, :]).flatten(1)  # [D, M O]
        mass = log_post.exp()
        merged = torch.zeros_like(mass).scatter_add_(2, first.expand_as(mass), mass)
        return merged.log()

    def triples(self, a0: int, a1: int, log_post: Tensor, kept: Tensor) -> Triples:
        """The kept triples of candidates ``a0:a1`` with their target unit weights (``G`` per
        key and the own unit's per triple, :class:`Triples`)."""
        O = self.O
        a, d, c = kept.nonzero(as_tuple=True)
        mass = log_post[a, d, c] + self.weights.log()[d]
        log_total = torch.full((a1 - a0,), -torch.inf, dtype=mass.dtype, device=mass.device)
        log_total = log_total.scatter_reduce(0, a, mass, reduce="amax")
        shift = log_total[a]
        total = torch.zeros_like(log_total).index_add_(0, a, (mass - shift).exp())
        log_mass = mass - (total.log()[a] + shift)
        m, o = c // O, c % O
        # G[m ≠ m*] once per key (a, d, o*): the column o* with the given modalities' ΔO
        _, key = torch.unique((a * self.D + d) * O + o, return_inverse=True)
        first = first_rows(key)
        ka, kd, ko = a[first], d[first], o[first]
        delta_o = torch.zeros(first.shape[0], self.T, dtype=mass.dtype, device=mass.device)
        for change, inverse in self._given_change(a0, a1, "o"):
            delta_o = delta_o + _rows_at(change, ka, inverse[kd, ko])  # ΔO: [K, T]
        delta_u = None
        for change, inverse in self._given_change(a0, a1, "m"):
            change = _rows_at(change, a, inverse[d, m])  # ΔU: [N, T]
            delta_u = change if delta_u is None else delta_u + change
        units = self.tables.unit_inverse[d]  # [N, M]
        column = kd * O + ko
        return Triples(
            a, d, m, o, log_mass, key, column, delta_o, self.rest, self.col, units,
            self.pair_index[d, c], self.pair_row, self.pair_star, delta_u,
        )  # fmt: skip

    # -- the modes ---------------------------------------------------------------------------------
    def exact(self, values: dict[str, Tensor], V: int) -> Tensor:
        """EPIG by the sums over the support ``values [V, *event]`` of ``S_a`` and ``S_t``."""
        tables = self.tables
        log_lik = tables.unit_log_likelihood(values, V)  # log p(v | u): [V, U]
        updated = self._updated_units(values, values)  # log p(v_t | u ∪ v_a): [V_t, V_a, U]
        A, T, U = self.inputs.num_candidates, self.T, tables.U
        first = log_lik.exp()  # p(v_a | u): [V_a, U]
        lik = first.T  # p(v | u): [U, V]
        # per own unit u*, against [S_own, S_star] (:meth:`_own_unit_sums`): p(v_a | u*) times
        # p(v_t | u* ∪ v_a) and −p(v_t | u*) (the own unit taken out of S_Q): [2 U, V_a V_t]
        pair = (first[None] * updated.exp()).permute(2, 1, 0).reshape(U, V * V)
        plain = (lik[:, :, None] * lik[:, None, :]).reshape(U, V * V)
        own_terms = torch.cat([pair, -plain])
        out = torch.empty(A, device=tables.device, dtype=tables.dtype)
        # per triple: its key's Σ_m E p(v | m) [T, V]; per candidate: the sums per own unit
        # [U, T, V] and P [T, V, V]
        sizes = dict(extra=T * V, fixed=U * T * V + T * V * V)
        sums = ColumnSums.of(self.rest, self.col, self.column_units, lik)
        chunks = self.chunks(**sizes)
        pair_exps = self._pair_exps(sums, self.pair_row, self.pair_star, self.pair_column)
        for a0, a1, log_post, kept in chunks:
            t = self.triples(a0, a1, log_post, kept)
            size = a1 - a0
            u_star = t.units.gather(1, t.m[:, None])[:, 0]  # [N]
            # P = Σ_n μ_n p(v_a | m*_n) [Q_n + π'_n[m*] p(v_t | m*_n ∪ v_a)], summed per
            # (candidate, own unit) first: p(v_a | m*) depends on the triple only through m*
            group = t.a * U + u_star
            S_Q, S_star, S_own = self._own_unit_sums(
                t, sums, pair_exps, lik, u_star, t.log_mass.exp(), group, size * U
            )
            joint = torch.matmul(first, S_Q.reshape(size, U, T * V))  # [A_c, V_a, T V_t]
            joint = joint.reshape(size, V, T, V).transpose(1, 2)  # [A_c, T, V_a, V_t]
            weights = torch.cat([S_own.reshape(size, U, T), S_star.reshape(size, U, T)], 1)
            joint = joint + torch.matmul(weights.transpose(1, 2), own_terms).reshape(size, T, V, V)
            out[a0:a1] = _mutual_information(joint.clamp_(min=0)).mean(-1)
        return out

    @staticmethod
    def _own_unit_sums(
        t: Triples,
        sums: ColumnSums,
        pair_exps: tuple[Tensor, Tensor],
        lik: Tensor,
        u_star: Tensor,
        mass: Tensor,
        group: Tensor,
        groups: int,
    ) -> tuple[Tensor, Tensor, Tensor]:
        """The triples' ``μ_n Q_n(t, v) = μ_n Σ_{m ≠ m*} π'_{n,t}[m] p(v | m)`` and ``μ_n
        π'_{n,t}[m*]`` summed per group (``group [N]`` in ``[0, groups)``: the exact mode's
        candidate and own unit), for the triples' masses ``mass [N]``, from the columns'
        linear tables ``sums`` (:class:`ColumnSums`), the pairs' ``pair_exps``
        (:meth:`_pair_exps`) and the probabilities ``lik [U, V]`` of every value under every
        distinct unit. Returns ``S_Q [groups, T, V]``, ``S_star
        [groups, T]`` and ``S_own [groups, T]`` with

            Σ_{n ∈ g} μ_n Q_n(t, v) = S_Q[g, t, v] − S_star[g, t] p(v | u*_g),
            Σ_{n ∈ g} μ_n π'_{n,t}[m*] = S_own[g, t].

        With ``E = exp(G[m ≠ m*] − peak)`` of the triple's key (at every ``m``), ``π' = E``
        with ``E[m*]`` replaced by ``exp(own − peak)``, over ``Z = Σ_m E − E[m*] + exp(own −
        peak)``, so the sums over the units are taken once per key (``Σ_m E`` and ``Σ_m E
        p(v | m)``, two terms of the key's column each, :class:`ColumnSums`): ``S_Q`` sums
        ``μ_n / Z`` times the key's ``Σ_m E p(v | m)`` (every unit, the own one too) and
        ``S_star`` sums ``μ_n E[m*] / Z``, the own unit's share of it, which the caller takes
        out once per group (absolute rounding of about ε times ``Σ_n μ_n Σ_m E / Z``, ε the
        dtype's resolution). Where taking it out loses more than a quarter of the digits
        (``Z < ε^¼ Σ_m E``: four in float64, the own unit held almost all the weight before
        the update and little after) or ``own`` exceeds the other units by more than half the
        dtype's exponent range (``exp`` would overflow), those triples are computed from
        their softmax and added to ``S_Q`` (nothing to ``S_star``)."""
        T = t.delta.shape[1]
        info = torch.finfo(t.delta.dtype)
        digits, reach = info.eps**0.25, 0.5 * math.log(info.max)
        c, key, M = t.column, t.key, t.units.shape[1]
        rho, shifted = sums.rest_peak.index_select(0, c), sums.col_peak.index_select(0, c)
        shifted += t.delta  # χ + ΔO: [K, T]
        peak = finite_or_zero(torch.maximum(rho, shifted))
        alpha, beta = (rho - peak).exp_(), (shifted - peak).exp_()  # [K, T]
        total = sums.rest_sum.index_select(0, c).mul_(alpha)
        total = total.addcmul_(sums.col_sum.index_select(0, c), beta).index_select(0, key)
        # total: Σ_m E, [N, T]
        rest, col = sums.rest_lik.index_select(0, c), sums.col_lik.index_select(0, c)
        weighted = rest.mul_(alpha.unsqueeze(-1)).addcmul_(col, beta.unsqueeze(-1))  # [K, T, V]
        own_row = c.index_select(0, key) * M + t.m  # the own unit's row of E: [N]
        alpha, beta = alpha.index_select(0, key), beta.index_select(0, key)
        e_star = torch.addcmul(
            alpha * sums.rest_exp.index_select(0, own_row),
            beta,
            sums.col_exp.index_select(0, own_row),
        )  # E[m*]: [N, T]
        e_row, e_cell = (x.index_select(0, t.pair) for x in pair_exps)
        e_own = torch.addcmul(e_row.mul_(alpha), e_cell, beta)  # exp(G[m*] − peak): [N, T]
        if t.unit_change is not None:
            e_own.mul_(t.unit_change.exp())  # e^{ΔU}
        Z = total - e_star + e_own
        scale = mass[:, None] / Z  # μ_n / Z: [N, T]
        low = torch.add(Z, total, alpha=-digits).amin(-1)  # < 0 where Z < ε^¼ Σ_m E
        bad = ((low < 0) | ~(e_own.amax(-1) <= math.exp(reach))).nonzero()[:, 0]
        scale[bad], e_own[bad] = 0.0, 0.0  # from the softmax below, not from the key's sums
        S_Q = weighted.new_zeros(groups, T, lik.shape[1])
        S_Q.index_add_(0, group, weighted.index_select(0, key).mul_(scale[:, :, None]))
        S_star = scale.new_zeros(groups, T).index_add_(0, group, e_star.mul_(scale))
        S_own = scale.new_zeros(groups, T).index_add_(0, group, e_own.mul_(scale))
        if bad.numel():  # from the softmax of G, as the module docstring writes it
            pi = softmax(t.logits(bad))  # π' [N_b, T, M]
            own_b = pi.gather(-1, t.m[bad][:, None, None].expand(-1, T, 1))[..., 0]
            q_b = torch.bmm(pi, lik[t.units[bad]])
            q_b = q_b.sub_(own_b[:, :, None] * lik[u_star[bad]][:, None, :]).clamp_(min=0)
            S_Q.index_add_(0, group[bad], q_b.mul_(mass[bad, None, None]))
            S_own.index_add_(0, group[bad], own_b.mul_(mass[bad, None]))
        return S_Q, S_star, S_own

    def _updated_units(self, new: dict[str, Tensor], at: dict[str, Tensor]) -> Tensor:
        """``log p(at[t] | u ∪ new[a])`` for every distinct unit ``u``: ``[T, A, U]``."""
        tables = self.tables
        per_component = {}
        for c in tables.sampled:
            unique = tables.slots[c.name].unique
            change = _updated_log_predictive(c, unique, new[c.name], at[c.name])  # [T, A, U_c]
            base = c.log_predictive(unique, at[c.name].unsqueeze(1))[..., 0]  # [T, U_c]
            per_component[c.name] = (change + base[:, None]).flatten(0, 1)
        T, A = next(iter(at.values())).shape[0], next(iter(new.values())).shape[0]
        return tables.unit_sum(per_component, T * A).reshape(T, A, tables.U)

    def sample(self, generator: torch.Generator, J: int) -> Tensor:
        """EPIG by ``J`` draws of ``(S_a, t, S_t)`` per candidate and distinct own unit."""
        tables = self.tables
        A, U = self.inputs.num_candidates, tables.U
        out = torch.empty(A, device=tables.device, dtype=tables.dtype)
        # per triple: π' and its weights per pair [T, M] thrice; per candidate: its draws (at
        # most J U) with their likelihood tables [U] and pairs (a heuristic: about U a draw)
        sizes = dict(extra=3 * self.T * self.M, fixed=J * U * (5 * U + 8))
        for a0, a1, log_post, kept in self.chunks(**sizes):
            mix = UnitMixture.of(self.triples(a0, a1, log_post, kept), U, a1 - a0)
            out[a0:a1] = self._draw_terms(mix, *self._draws(mix, J, generator))
        return out

    def _draws(
        self, mix: UnitMixture, J: int, generator: torch.Generator
    ) -> tuple[Tensor, Tensor, dict[str, Tensor], dict[str, Tensor], Tensor]:
        """``J`` draws per own unit ``q = (a, u*)`` of the chunk (weight ``c(u*) / J``):
        ``S_a ~ p(· | u*)``, a target ``t`` uniform, the target's unit ``u`` with weight
        ``B_t(u*, u)`` or the updated own unit ``u* ∪ S_a`` with ``C_t(u*)`` (their sum is
        ``c(u*)``), then ``S_t`` from it. Returns ``(a_of, target, s_a, s_t, weight)``, the
        draws ``[N_s]`` (``N_s = J Q``) and their values ``[N_s, *event]``."""
        device = mix.c.device
        q_of = torch.arange(mix.c.shape[0], device=device).repeat_interleave(J)  # [N_s]
        N_s = q_of.shape[0]
        a_of, u_star = mix.own_a[q_of], mix.own_u[q_of]
        target = torch.randint(self.T, (N_s,), generator=generator, device=device)
        s_a = {c.name: self._sample_units(c, u_star, generator) for c in self.tables.sampled}
        # the target's unit: a pair (u*, u) of the draw's own unit, or the own unit updated
        weights = torch.cat([mix.group_B[q_of, target], mix.C[q_of, target, None]], -1)
        choice = torch.multinomial(weights, 1, generator=generator)[:, 0]  # [N_s]
        P_q = mix.group_unit.shape[1]  # >= 1: every triple's own entry is a pair (weight 0)
        updated = choice == P_q
        picked = mix.group_unit[q_of].gather(1, choice.clamp(max=P_q - 1)[:, None])[:, 0]
        unit = torch.where(updated, u_star, picked)
        own_rows, other_rows = updated.nonzero()[:, 0], (~updated).nonzero()[:, 0]
        s_t = {}
        for c in self.tables.sampled:
            value = s_a[c.name].new_empty(s_a[c.name].shape)
            value[other_rows] = self._sample_units(c, unit[other_rows], generator)
            value[own_rows] = self._sample_units(
                c, unit[own_rows], generator, added=s_a[c.name][own_rows]
            )
            s_t[c.name] = value
        return a_of, target, s_a, s_t, mix.c[q_of] / J

    def _sample_units(
        self,
        component: Component,
        units: Tensor,
        generator: torch.Generator,
        added: Tensor | None = None,
    ) -> Tensor:
        """One value of ``component`` from each distinct unit ``units [N]`` (its slot's
        predictive; with ``added [N, *event]`` in the slot first, ``Component.update``):
        ``[N, *event]``."""
        unique = self.tables.slots[component.name].unique  # [U_c, 1, ...]
        stats = select_rows(unique, self.tables.component_slots(units, component))  # [N, 1, ..]
        zeros = torch.zeros(units.shape[0], dtype=torch.long, device=units.device)
        if added is not None:
            stats = component.update(stats, added, zeros)
        return component.sample(stats, zeros, generator)

    def _draw_terms(
        self,
        mix: UnitMixture,
        a_of: Tensor,
        target: Tensor,
        s_a: dict[str, Tensor],
        s_t: dict[str, Tensor],
        weight: Tensor,
    ) -> Tensor:
        """``Σ_draws weight [log P(s_a, s_t) − log P(s_a) − log P(s_t)]`` per candidate
        ``[A_c]``, the three mixtures of the candidate's kept triples summed per distinct unit
        (:class:`UnitMixture`):

            P(s_a) = Σ_{u*} c(u*) p(s_a | u*),
            P(s_t) = Σ_{(u*, u)} B_t(u*, u) p(s_t | u) + Σ_{u*} C_t(u*) p(s_t | u*),
            P(s_a, s_t) = Σ_{(u*, u)} B_t(u*, u) p(s_a | u*) p(s_t | u)
                          + Σ_{u*} C_t(u*) p(s_a | u*) p(s_t | u* ∪ s_a).

        The likelihoods are scaled by each draw's largest (``s_a``: over the candidate's own
        units; ``s_t``: over every unit it weighs), which cancels in the difference of the
        three logarithms."""
        tables = self.tables
        N_s = a_of.shape[0]
        lik_a = tables.unit_log_likelihood(s_a, N_s)  # log p(s_a | u): [N_s, U]
        lik_t = tables.unit_log_likelihood(s_t, N_s)  # log p(s_t | u): [N_s, U]
        own, own_c, own_C = mix.own(a_of, target)  # [N_s, Q_max] each
        present = own_c > 0
        after_own = self._after(own, s_a, s_t)  # log p(s_t | u* ∪ s_a): [N_s, Q_max]
        a_own = lik_a.gather(1, own).masked_fill_(~present, -torch.inf)
        peak_a = finite_or_zero(a_own.amax(-1, keepdim=True))
        peak_t = torch.maximum(
            lik_t.masked_fill(~mix.used[a_of], -torch.inf).amax(-1, keepdim=True),
            after_own.masked_fill(~present, -torch.inf).amax(-1, keepdim=True),
        )
        peak_t = finite_or_zero(peak_t)

        def scaled(log_lik: Tensor, peak: Tensor) -> Tensor:  # e^{log p − peak}, at most 1
            return (log_lik - peak).clamp_(max=0.0).exp_()

        pa, pt = scaled(lik_a, peak_a), scaled(lik_t, peak_t)  # [N_s, U]
        pa_own, pt_own, after = pa.gather(1, own), pt.gather(1, own), scaled(after_own, peak_t)
        joint = mix.pair_sum(a_of, target, pa, pt) + (own_C * pa_own * after).sum(-1)
        first = (own_c * pa_own).sum(-1)
        second = (mix.unit_B[a_of, target] * pt).sum(-1) + (own_C * pt_own).sum(-1)
        term = (joint.log() - first.log() - second.log()) * weight
        total = torch.zeros(mix.size, device=a_of.device, dtype=term.dtype)
        return total.index_add_(0, a_of, term)

    def _after(self, units: Tensor, s_a: dict[str, Tensor], s_t: dict[str, Tensor]) -> Tensor:
        """``log p(s_t[n] | u ∪ s_a[n])`` at the distinct units ``units [N_s, Q]`` (the own
        units of each draw's candidate, not every unit): ``[N_s, Q]``, summed over the sampled
        components (:meth:`~spcoae_torch.models.base.Component.log_predictive_after`)."""
        tables = self.tables
        total = torch.zeros(units.shape, device=units.device, dtype=tables.dtype)
        for c in tables.sampled:
            slots, unique = tables.component_slots(units, c), tables.slots[c.name].unique
            total = total + c.log_predictive_after(unique, slots, s_a[c.name], s_t[c.name])
        return total


@dataclass(frozen=True)
class UnitMixture:
    """The kept triples of a chunk of candidates summed per distinct unit: the coefficients
    of :meth:`EPIGProblem._draw_terms` and the law of :meth:`EPIGProblem._draws`.

    The *own units* ``q = (a, u*)`` (a triple's own unit, per candidate) have ``c [Q]`` =
    ``Σ_{n: u*_n = u*} μ_n`` and ``C [Q, T]`` = ``Σ_{n: u*_n = u*} μ_n π'_{n,t}[m*_n]``; the
    *pairs* ``(a, u*, u)`` (the own unit and each unit of the triple's particle, the own
    entry with weight 0) have ``B [P, T]`` = ``Σ_{n: u*_n = u*} μ_n Σ_{m ≠ m*_n: u_m = u}
    π'_{n,t}[m]``. Per own unit, ``Σ_u B_t(u*, u) + C_t(u*)
    = c(u*)`` (the target weights sum to 1).

    Attributes:
        size: the chunk's candidates ``A_c``.
        own_a, own_u: ``[Q]`` the candidate and unit of each own unit; c, C as above.
        group_unit, group_B: ``[Q, P_q]`` and ``[Q, T, P_q]``, the pairs of each own unit
            (``u`` and ``B``, zero after its last).
        pair_first, pair_second, pair_B: ``[A_c, P_max]`` (twice) and ``[A_c, T, P_max]``, the
            pairs of each candidate.
        own_unit, own_c, own_C: ``[A_c, Q_max]`` (twice) and ``[A_c, T, Q_max]``, the own units
            of each candidate.
        unit_B: ``[A_c, T, U]`` ``Σ_{u*} B_t(u*, u)``, the pairs' weights per other unit.
        used: ``[A_c, U]`` bool, the units a candidate's mixtures weigh (pairs and own).
    """

    size: int
    own_a: Tensor
    own_u: Tensor
    c: Tensor
    C: Tensor
    group_unit: Tensor
    group_B: Tensor
    pair_first: Tensor
    pair_second: Tensor
    pair_B: Tensor
    own_unit: Tensor
    own_c: Tensor
    own_C: Tensor
    unit_B: Tensor
    used: Tensor

    @classmethod
    def of(cls, t: Triples, U: int, size: int) -> UnitMixture:
        N, T = t.key.shape[0], t.delta.shape[1]
        pi = softmax(t.all_logits())  # π'_{n,t}: [N, T, M]
        mass = t.log_mass.exp()  # μ_n
        u_star = t.units.gather(1, t.m[:, None])[:, 0]  # [N]
        at_own = t.m[:, None, None].expand(N, T, 1)
        own_pi = pi.gather(-1, at_own)[..., 0]  # [N, T]
        others = pi.scatter(-1, at_own, 0.0)  # m ≠ m*
        own_keys, own_of = torch.unique(t.a * U + u_star, return_inverse=True)  # (a, u*)
        c = mass.new_zeros(own_keys.shape[0]).index_add_(0, own_of, mass)
        C = mass.new_zeros(own_keys.shape[0], T).index_add_(0, own_of, own_pi * mass[:, None])
        # pairs (a, u*, u): every (triple, unit) entry, the own one with weight 0
        pair_key = ((t.a * U + u_star)[:, None] * U + t.units).flatten()  # [N M]
        pair_keys, pair_of = torch.unique(pair_key, return_inverse=True)
        entries = (others * mass[:, None, None]).transpose(1, 2).flatten(0, 1)  # [N M, T]
        B = entries.new_zeros(pair_keys.shape[0], T).index_add_(0, pair_of, entries)
        pair_a, pair_u = pair_keys // (U * U), pair_keys % U
        group = torch.searchsorted(own_keys, pair_keys // U)  # the pair's own unit
        own_a, own_u = own_keys // U, own_keys % U
        Q = own_keys.shape[0]
        unit_B = B.new_zeros(size * U, T).index_add_(0, pair_a * U + pair_u, B)
        used = torch.zeros(size * U, dtype=torch.bool, device=B.device)
        used[pair_a * U + pair_u] = True
        used[own_keys] = True  # (a, u*) is a U + u*
        return cls(
            size=size,
            own_a=own_a,
            own_u=own_u,
            c=c,
            C=C,
            group_unit=_padded(group, pair_u, Q),
            group_B=_padded(group, B, Q).transpose(1, 2).contiguous(),
            pair_first=_padded(pair_a, (pair_keys // U) % U, size),
            pair_second=_padded(pair_a, pair_u, size),
            pair_B=_padded(pair_a, B, size).transpose(1, 2).contiguous(),
            own_unit=_padded(own_a, own_u, size),
            own_c=_padded(own_a, c, size),
            own_C=_padded(own_a, C, size).transpose(1, 2).contiguous(),
            unit_B=unit_B.reshape(size, U, T).transpose(1, 2).contiguous(),
            used=used.reshape(size, U),
        )

    def pair_sum(self, a: Tensor, target: Tensor, first: Tensor, second: Tensor) -> Tensor:
        """``Σ_{(u*, u)} B_t(u*, u) first[n, u*] second[n, u]`` over the pairs of each draw's
        candidate ``a [N_s]`` (sorted) and target ``target [N_s]``, for values per unit
        ``first, second [N_s, U]``: ``[N_s]``. One candidate at a time (its draws are a
        contiguous block), so the pairs' units are indexed once per candidate, not per draw."""
        out = first.new_zeros(a.shape[0])
        counts = torch.bincount(a, minlength=self.size).tolist()
        start = 0
        for candidate, count in enumerate(counts):
            if count:
                rows = slice(start, start + count)
                B = self.pair_B[candidate].index_select(0, target[rows])  # [n_a, P_max]
                B.mul_(first[rows].index_select(1, self.pair_first[candidate]))
                B.mul_(second[rows].index_select(1, self.pair_second[candidate]))
                out[rows] = B.sum(-1)
            start += count
        return out

    def own(self, a: Tensor, target: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """``(u*, c, C_target)`` of the own units of candidate ``a [N_s]``: ``[N_s, Q_max]``."""
        return self.own_unit[a], self.own_c[a], self.own_C[a, target]


def _padded(groups: Tensor, values: Tensor, size: int) -> Tensor:
    """``values [N, *rest]`` of rows sorted by ``groups [N]`` (in ``[0, size)``) as ``[size,
    n_max, *rest]``, each group's rows first, zeros after."""
    counts = torch.bincount(groups, minlength=size)
    start = torch.cumsum(counts, 0) - counts
    slot = torch.arange(groups.shape[0], device=groups.device) - start[groups]
    n_max = int(counts.max()) if counts.numel() else 0
    out = values.new_zeros(size, n_max, *values.shape[1:])
    out[groups, slot] = values
    return out


def _tolerance(t: Tensor) -> float:
    """The relative tolerance of the prior's structure checks in ``t``'s dtype: 1e-9 in
    float64, a thousand times the resolution in float32 (its log-probabilities round at about
    1e-7 relative, so a float64 tolerance refused every float32 state, the default on CUDA)."""
    return max(1e-9, 1e3 * torch.finfo(t.dtype).eps)


def _rows_at(change: Tensor, a: Tensor, slot: Tensor) -> Tensor:
    """``change[:, a, slot].T`` of a table ``[T, A, S]``: ``[N, T]`` for ``a, slot [N]``."""
    T, A, S = change.shape
    return change.permute(1, 2, 0).reshape(A * S, T).index_select(0, a * S + slot)


def _first_alike(keys: Tensor) -> Tensor:
    """``keys [D, S, F]`` -> ``[D, S]``: the first slot of each particle whose key equals the
    slot's."""
    equal = (keys[:, :, None] == keys[:, None, :]).all(-1)  # [D, S, S]
    return equal.to(torch.uint8).argmax(-1)


def _heaviest(log_mass: Tensor, budget: float) -> Tensor:
    """``[A, D, C]`` bool: each candidate's triples but the lightest, whose masses ``exp(
    log_mass)`` (summing to 1 per candidate) sum to at most ``budget``. The cut is by value
    (every triple as heavy as the lightest one kept is kept), so equal masses are treated
    alike whatever the order of the particles."""
    mass = log_mass.exp().flatten(1)
    ascending = mass.sort(dim=1).values
    cut = (ascending.cumsum(1) <= budget).sum(1, keepdim=True)  # how many may go
    lightest_kept = ascending.gather(1, cut.clamp(max=mass.shape[1] - 1))
    return (mass >= lightest_kept).reshape(log_mass.shape)


def _mutual_information(joint: Tensor) -> Tensor:
    """``I(S_a; S_t)`` of the unnormalised joint ``[*B, V_a, V_t]`` per row: ``[*B]``."""
    joint = joint / joint.sum((-2, -1), keepdim=True)
    first, second = joint.sum(-1), joint.sum(-2)

    def entropy(p: Tensor, dims: tuple[int, ...]) -> Tensor:
        return -torch.xlogy(p, p).sum(dims)

    return entropy(first, (-1,)) + entropy(second, (-1,)) - entropy(joint, (-2, -1))


@dataclass(frozen=True)
class EPIGOptions:
    """The options of ``epig`` (``epig-cost`` adds ``eta``)."""

    epig_mode: str = option(
        "auto",
        "exact (sums over the finite support), sample (J draws per own unit), auto (exact "
        "when there is a support)",
        flag="epig-mode",
        spec="mode",
        choices=MODES,
    )
    num_pseudo: int = option(
        10,
        "draws J per candidate and distinct own unit (the sample mode)",
        flag="pseudo",
        spec="J",
    )
    targets: str = option(
        "unvisited",
        "the targets t: the unvisited candidates or all of them",
        flag="epig-targets",
        spec="targets",
        choices=TARGETS,
    )
    max_targets: int | None = option(
        None,
        "a fixed random subset of this many targets (None: all)",
        flag="epig-max-targets",
        spec="max_targets",
    )
    prune: float = option(
        1e-3,
        "leave out each candidate's lightest (particle, cell) triples of this total mass",
        spec="prune",
        cli=False,
    )

    def __post_init__(self) -> None:
        self.build()  # ValueError for a bad value

    def build(self) -> ExpectedPredictiveInformationGain:
        """The planner of these options (``eta`` aside)."""
        values = {f.name: getattr(self, f.name) for f in fields(EPIGOptions)}
        return ExpectedPredictiveInformationGain(values.pop("epig_mode"), **values)


@register_planner(
    "epig",
    options=EPIGOptions,
    label="EPIG",
    summary="expected predictive information gain about the words at the unvisited candidates",
    order=20,
)
def _epig(options: EPIGOptions) -> ExpectedPredictiveInformationGain:
    return options.build()


@dataclass(frozen=True)
class EPIGCostOptions(EPIGOptions):
    """``epig-cost``: the EPIG options and ``epig_eta`` (``@eta``), the travel-cost weight
    at EPIG's scale (its own field: ``--eta`` is the paper's 0.005 for the IG)."""

    epig_eta: float = option(
        EPIG_ETA,
        "travel-cost weight η per cell at EPIG's scale (docs/planners.md)",
        flag="epig-eta",
        spec="eta",
    )

    def __post_init__(self) -> None:
        EPIGOptions.__post_init__(self)
        check_eta(self.epig_eta, "epig_eta")


@register_planner(
    "epig-cost",
    options=EPIGCostOptions,
    label="EPIG with travel cost",
    summary="EPIG − η · A* cells",
    order=21,
)
def _epig_cost(options: EPIGCostOptions) -> WithTravelCost:
    return WithTravelCost(options.build(), eta=options.epig_eta)
