"""The batch posterior: collapsed Gibbs sampling of (C_n, i_n) for a whole data set.

The filter's target at step N is p(C_1:N, i_1:N | X_1:N) with Θ integrated out. This module
samples the same distribution with every observation known at once, built on the same pieces
as the filter (the components and :class:`~spcoae_torch.engine.concept_prior.ConceptPrior`),
tensorised over ``B`` independent chains (the chain dimension leads, like the particles):

- **the log joint** (:func:`log_joint`): collapsed, p(C, i, X) = Π_n q̃_n(C_n, i_n), the
  product of the terms of Eq. (qn) of each observation given the ones before it. For an
  exchangeable predictive (every conjugate component; the paper's word predictive only with one
  word per bag, :meth:`~spcoae_torch.models.base.Component.exchangeable`) the product is the
  same in every order: its prior part is :meth:`ConceptPrior.log_marginal` and its component
  part the marginal likelihood of the data in each slot;
- **single-site Gibbs** (:func:`gibbs_site`): the joint (C_n, i_n) of one observation drawn
  from its full conditional given all the others, which is the filter's q_n with the
  observation taken out of its slot (``model.remove``), Eq. (qn):

      p(C_n = l, i_n = k | rest) ∝ p(x_n | k, x_-n) p(S_n | l, S_-n)
                                   (t_lk^-n + γ/K)/(t_l^-n + γ) · (t_l^-n + α/L)/(t^-n + α);

- **split-merge moves** (:meth:`GibbsSampler.split_merge`), in turn on the concepts C (their
  components: the words), on the position distributions i (the positions) and on places
  (exclusive (C, i) cells, both at once): single sites cannot empty a slot into another or
  fill a new one with a group, which is how the chains get stuck (a new slot costs α/L or
  γ/K and a broad prior predictive at once). The
  proposal is Dahl's sequentially-allocated merge-split (SAMS; Dahl 2003, "An improved
  merge-split sampler for conjugate Dirichlet process mixture models"), a one-pass variant of
  Jain & Neal's (2004) restricted Gibbs launch: pick an ordered pair of observations (a, b)
  (a uniformly, b half uniformly and half by the similarity of its data to a's,
  :meth:`GibbsSampler._pair_logits`: a state-independent choice, so it cancels in the ratio);
  if they share slot s, propose a split: a stays in s, b moves to an empty slot s'
  drawn uniformly among the E empty ones, and the other members of s are allocated one by
  one, in a uniformly random order, to a's or b's group with their conditional probability
  given the ones allocated so far; otherwise propose to merge b's slot into a's. The
  Metropolis-Hastings ratio is

      split: p(z') / p(z) · E / q(z' | z),      merge: p(z') / p(z) · q(z | z') / E',

  with q the product of the allocation probabilities (for a merge, of the allocation that
  would give back the current split, in a random order: the order is an auxiliary variable
  drawn the same way in both directions) and E' the empty slots after the merge. One pass
  (no launch scans) makes it much cheaper than the restricted Gibbs launch at the same
  acceptance; both leave the posterior invariant. The labels are those of the weak-limit
  model (L and K finite, slots distinguishable), which is why the label of the new slot and
  the direction of a merge (into a's slot) are part of the proposal.

The log joint of every chain is kept up to date as it moves (a Gibbs draw changes it by
log q̃(new) − log q̃(old), a split or merge by the ratio above), so a trace costs nothing.
:func:`convergence` compares chains: those started at the truth and at random must agree.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import torch
from torch import Tensor

from spcoae_torch.engine.model import Encoded, SpatialConceptModel
from spcoae_torch.engine.observation_log import ObservationLog
from spcoae_torch.models.base import Stats
from spcoae_torch.rng import categorical

Kind = Literal["C", "i", "Ci"]
#: The split-merge kinds a sweep cycles through (:meth:`GibbsSampler.split_merge`).
KINDS: tuple[Kind, ...] = ("C", "i", "Ci")


def where_rows(mask: Tensor, new: Stats, old: Stats) -> Stats:
    """``new`` where ``mask [B]`` holds, else ``old``: every tensor ``[B, ...]``."""
    out = {}
    for key, t in new.items():
        m = mask.reshape(mask.shape + (1,) * (t.dim() - mask.dim()))
        out[key] = torch.where(m, t, old[key])
    return out


def check_exchangeable(model: SpatialConceptModel, log: ObservationLog) -> None:
    """Raise ``ValueError`` when a component's sequential predictive of the logged values is
    not exchangeable (the log joint would depend on the order, and Gibbs moves would not
    target it): the paper's word predictive with bags of several words; use ``"polya"``."""
    values, _ = log.stacked()
    for c in model.components:
        if c.name in values and not c.exchangeable(values[c.name]):
            raise ValueError(
                f"component {c.name!r}: its predictive is not exchangeable for these data (the "
                "paper's word predictive with bags of several words), so no order-free joint "
                "exists; use the exact Pólya predictive (predictive='polya') for the batch "
                "posterior"
            )


# -- the log joint -------------------------------------------------------------------------------
def build_statistics(
    model: SpatialConceptModel,
    log: ObservationLog,
    concepts: Tensor,
    positions: Tensor,
    order: Sequence[int] | None = None,
) -> tuple[Tensor, dict[str, Stats], Tensor]:
    """The counts and statistics of assignments ``concepts, positions [B, N]`` and their log
    joint ``[B]``, adding the observations one by one in ``order`` (default ``0 .. N-1``):

        log p(C, i, X) = Σ_n log q̃_n(C_n, i_n),   q̃_n the terms of Eq. (qn) given the
        observations added before n.

    Returns ``(n_ci [B, L, K], stats {name: [B, S, ...]}, log_joint [B])``.
    """
    B, N = concepts.shape
    if len(log) != N:
        raise ValueError(f"{N} assignments for {len(log)} observations")
    device = concepts.device
    dtype = _dtype_of(log)
    state = model.init_state(B, device=device, dtype=dtype)
    n_ci, stats = state.n_ci, state.stats
    total = torch.zeros(B, device=device, dtype=dtype)
    rows = torch.arange(B, device=device)
    for n in range(N) if order is None else order:
        x = log.at(n)
        c, i = concepts[:, n], positions[:, n]
        total = total + model.log_joint(n_ci, stats, x)[rows, c, i]
        n_ci, stats = model.assign(n_ci, stats, x, c, i)
    return n_ci, stats, total


def log_joint(
    model: SpatialConceptModel,
    log: ObservationLog,
    concepts: Tensor,
    positions: Tensor,
    order: Sequence[int] | None = None,
) -> Tensor:
    """``log p(C, i, X)`` of each row of ``concepts, positions [B, N]``: ``[B]`` (collapsed:
    the product of the sequential predictives in ``order``; see :func:`build_statistics`)."""
    return build_statistics(model, log, concepts, positions, order)[2]


def _dtype_of(log: ObservationLog) -> torch.dtype:
    for entry in log.entries:
        for x in entry.values():
            if x.is_floating_point():
                return x.dtype
    return torch.float64


# -- single-site Gibbs ---------------------------------------------------------------------------
def gibbs_site(
    model: SpatialConceptModel,
    n_ci: Tensor,
    stats: Mapping[str, Stats],
    x: Encoded,
    concept: Tensor,
    position: Tensor,
    generator: torch.Generator,
) -> tuple[Tensor, dict[str, Stats], Tensor, Tensor, Tensor]:
    """One Gibbs draw of an observation's ``(C_n, i_n)`` in every row at once.

    Args:
        n_ci, stats: ``[B, L, K]`` and ``{name: [B, S, ...]}`` with the observation in.
        x: its encoded values ``{name: [1|B, *event]}``.
        concept, position: ``[B]`` its current assignment in each row.

    The observation is taken out (``model.remove``), ``(C_n, i_n)`` drawn from the filter's
    q_n of the rest, Eq. (qn), and put back. A row that draws its old cell keeps its
    statistics exactly (not ``(s − x) + x``), so untouched slots stay bit-identical.

    Returns ``(n_ci, stats, concept, position, delta)``: the new state, the new assignment
    ``[B]`` and ``delta [B]`` = log p(new) − log p(old) of the joint (= log q̃(new) − log
    q̃(old)).
    """
    out_ci, out_stats = model.remove(n_ci, stats, x, concept, position)
    logits = model.log_joint(out_ci, out_stats, x).flatten(-2)  # [B, L K]
    choice = categorical(logits, generator)
    new_c, new_i = choice // model.K, choice % model.K
    new_ci, new_stats = model.assign(out_ci, out_stats, x, new_c, new_i)
    for c in model.components:
        if c.name in x:
            same = new_c == concept if c.attach == "C" else new_i == position
            new_stats[c.name] = where_rows(same, dict(stats[c.name]), new_stats[c.name])
    old = concept * model.K + position
    delta = logits.gather(-1, choice.unsqueeze(-1)) - logits.gather(-1, old.unsqueeze(-1))
    return new_ci, new_stats, new_c, new_i, delta.squeeze(-1)


# -- the sampler ---------------------------------------------------------------------------------
@dataclass
class Samples:
    """What :meth:`GibbsSampler.run` kept: ``T`` draws of ``B`` chains.

    Attributes:
        log_joint: ``[T, B]`` log p(C, i, X) of each kept state.
        concepts, positions: ``[T, B, N]`` the kept assignments.
        accepted: per move kind (``"C"``, ``"i"``), the fraction of split-merge proposals
            accepted over the whole run (burn-in included).
    """

    log_joint: Tensor
    concepts: Tensor
    positions: Tensor
    accepted: dict[str, float]

    def co_assignment(self, kind: Kind = "C") -> Tensor:
        """``[N, N]`` P(z_n = z_m | X) over every kept draw of every chain (label-free)."""
        z = self.concepts if kind == "C" else self.positions
        flat = z.reshape(-1, z.shape[-1])
        return (flat.unsqueeze(-1) == flat.unsqueeze(-2)).to(torch.float64).mean(0)


class GibbsSampler:
    """Collapsed Gibbs sampling with split-merge moves over ``B`` chains (see the module).

    Args:
        model: the model (its components need :meth:`~.Component.remove`).
        log: the data set's encoded observations (:func:`~.observation_log.encode_observations`).
        num_chains: B.
        seed: seeds the sampler's own generator.
        split_merge: split-merge proposals per sweep (each of C and of i, alternately);
            default ``max(2, N // 5)``: on 3LDK_01 at 0.4 m (188 observations) chains from
            random labels stayed 9 nats below the truth-started ones after 150 sweeps with
            N // 20 (R-hat 1.75) and agreed after 80 with N // 5 (spread 4 nats, R-hat 1.05).
        single_site: whether a sweep starts with a Gibbs scan (``False``: split-merge moves
            only, which are irreducible by themselves; the tests check them alone).
        kinds: the split-merge kinds a sweep cycles through (default :data:`KINDS`).
        init: the starting assignments ``(concepts, positions)``, each ``[B, N]`` or ``[N]``
            (every chain), or ``None``: uniformly random labels per chain.
    """

    def __init__(
        self,
        model: SpatialConceptModel,
        log: ObservationLog,
        num_chains: int = 4,
        *,
        seed: int = 0,
        split_merge: int | None = None,
        single_site: bool = True,
        kinds: Sequence[Kind] = KINDS,
        init: tuple[Tensor, Tensor] | None = None,
    ) -> None:
        if len(log) < 1:
            raise ValueError("the batch posterior needs at least one observation")
        if not isinstance(num_chains, int) or num_chains < 1:
            raise ValueError(f"num_chains must be a positive int, got {num_chains!r}")
        check_exchangeable(model, log)
        self.model, self.log = model, log
        self.N = len(log)
        self.B = num_chains
        values, present = log.stacked()
        self.values, self.present = values, present
        first = next(iter(values.values()))
        self.device, self.dtype = first.device, _dtype_of(log)
        self.generator = torch.Generator(device=self.device).manual_seed(seed)
        self.split_merge_per_sweep = max(2, self.N // 5) if split_merge is None else split_merge
        self.single_site = single_site
        unknown = sorted(set(kinds) - set(KINDS))
        if unknown or not kinds:
            raise ValueError(f"kinds must be some of {KINDS}, got {tuple(kinds)}")
        self.kinds = tuple(kinds)
        self._next_kind = 0
        self.proposed = {"C": 0, "i": 0, "Ci": 0}
        self.accepted = {"C": 0, "i": 0, "Ci": 0}
        if init is None:
            concepts = torch.randint(
                model.L, (self.B, self.N), generator=self.generator, device=self.device
            )
            positions = torch.randint(
                model.K, (self.B, self.N), generator=self.generator, device=self.device
            )
        else:
            concepts, positions = (
                torch.as_tensor(t, device=self.device).long().expand(self.B, self.N).clone()
                for t in init
            )
            if int(concepts.max()) >= model.L or int(positions.max()) >= model.K:
                raise ValueError(f"initial labels must be < L = {model.L} and < K = {model.K}")
        self.pair_logits = {kind: self._pair_logits(kind) for kind in ("C", "i")}
        self.set_state(concepts, positions)

    @classmethod
    def on_rows(
        cls,
        model: SpatialConceptModel,
        log: ObservationLog,
        concepts: Tensor,
        positions: Tensor,
        n_ci: Tensor,
        stats: Mapping[str, Stats],
        generator: torch.Generator,
    ) -> GibbsSampler:
        """A sampler over existing rows (the filter's particles or their distinct histories,
        :mod:`~spcoae_torch.engine.rejuvenation`): assignments ``[B, N]``, their counts and
        statistics as they are, the caller's generator. Its :attr:`log_joint` starts at 0
        and tracks the changes only."""
        self = cls.__new__(cls)
        self.model, self.log = model, log
        self.B, self.N = concepts.shape
        self.values, self.present = log.stacked()
        self.device, self.dtype = n_ci.device, n_ci.dtype
        self.generator = generator
        self.split_merge_per_sweep, self.single_site, self.kinds = 0, False, KINDS
        self._next_kind = 0
        self.proposed = dict.fromkeys(KINDS, 0)
        self.accepted = dict.fromkeys(KINDS, 0)
        self.pair_logits = {kind: self._pair_logits(kind) for kind in ("C", "i")}
        self.concepts, self.positions = concepts.clone(), positions.clone()
        self.n_ci, self.stats = n_ci, {name: dict(s) for name, s in stats.items()}
        self.log_joint = torch.zeros(self.B, device=self.device, dtype=self.dtype)
        return self

    def _pair_logits(self, kind: Kind) -> Tensor:
        """``log P(b | a) [N, N]`` of the split-merge pairs on the slots of ``kind``.

        Half uniform over ``b != a``, half in proportion to the predictive of b's values in a
        slot holding a alone, p(x_b | x_a), for the components on ``kind`` (near positions for
        the i moves, the same words for the C moves): a merge needs a and b in the two slots to
        merge, and with about ten slots in use a uniform pair hits two given ones once in a
        hundred proposals. The probabilities depend on the data only, so they are the same in
        the state before and after a move and cancel in the Metropolis-Hastings ratio.
        """
        N, dev, dtype = self.N, self.device, self.dtype
        similarity = torch.zeros(N, N, device=dev, dtype=dtype)  # [a, b]
        for c in self.model.components:
            if c.attach != kind or c.name not in self.values:
                continue
            x, present = self.values[c.name], self.present[c.name]
            alone = c.init_stats(N, 1, device=dev, dtype=dtype)
            zero = torch.zeros(N, dtype=torch.long, device=dev)
            alone = where_rows(present, c.update(alone, x, zero), alone)  # one slot per a
            lp = c.log_predictive(alone, x.unsqueeze(1))[..., 0]  # [b, a]
            similarity = similarity + torch.where(present.unsqueeze(-1), lp, 0.0).T
        eye = torch.eye(N, dtype=torch.bool, device=dev)
        near = torch.softmax(similarity.masked_fill(eye, -torch.inf), -1)
        uniform = (~eye).to(dtype) / max(N - 1, 1)
        return torch.log(0.5 * uniform + 0.5 * near).masked_fill(eye, -torch.inf)

    def set_state(self, concepts: Tensor, positions: Tensor) -> None:
        """Start (again) from ``concepts, positions [B, N]``."""
        self.concepts, self.positions = concepts.clone(), positions.clone()
        self.n_ci, self.stats, self.log_joint = build_statistics(
            self.model, self.log, self.concepts, self.positions
        )

    # -- moves ---------------------------------------------------------------------------------
    def gibbs_sweep(self) -> None:
        """Every observation's (C_n, i_n) drawn once from its full conditional, in a random
        order (shared by the chains; the order does not depend on the state)."""
        order = torch.randperm(self.N, generator=self.generator, device=self.device).tolist()
        for n in order:
            self.n_ci, self.stats, c, i, delta = gibbs_site(
                self.model,
                self.n_ci,
                self.stats,
                self.log.at(n),
                self.concepts[:, n],
                self.positions[:, n],
                self.generator,
            )
            self.concepts[:, n], self.positions[:, n] = c, i
            self.log_joint = self.log_joint + delta

    def split_merge(self, kind: Kind) -> Tensor:
        """One sequentially-allocated split-merge proposal per chain, accepted by
        Metropolis-Hastings; ``kind`` says which slots it splits or merges:

        - ``"C"``: concepts (the components on C move; i stays);
        - ``"i"``: position distributions (the components on i move; C stays);
        - ``"Ci"``: places, i.e. *exclusive* cells (l, k), a concept whose every observation
          is in position distribution k and a position distribution holding only concept l's:
          a split makes a new concept and a new position distribution at once, a merge joins
          two exclusive cells into a's. Splitting such a cell one index at a time goes
          through a state far below both ends (two words in one concept with two Gaussians,
          or two concepts sharing one Gaussian), which is where chains started at random
          stay. Only exclusive cells take part, so the reverse of every move is a move of
          the same kind and every scratch slot starts empty.

        Returns ``accepted [B]`` bool.
        """
        model, B, N, dev, g = self.model, self.B, self.N, self.device, self.generator
        if N < 2:
            return torch.zeros(B, dtype=torch.bool, device=dev)
        L, K, dtype = model.L, model.K, self.dtype
        rows = torch.arange(B, device=dev)
        if kind == "Ci":
            comps = [c for c in model.components if c.name in self.values]
            z = self.concepts * K + self.positions  # the cell of every observation
            other = torch.zeros_like(z)
            S_other = 1
        else:
            comps = [c for c in model.components if c.attach == kind and c.name in self.values]
            z = self.concepts if kind == "C" else self.positions
            other = self.positions if kind == "C" else self.concepts
            S_other = K if kind == "C" else L

        a = torch.randint(N, (B,), generator=g, device=dev)
        b = categorical(self.pair_logits["C" if kind == "Ci" else kind][a], g)  # data only
        za, zb = z[rows, a], z[rows, b]
        split = za == zb
        t_l, t_k = self.n_ci.sum(-1), self.n_ci.sum(-2)  # [B, L], [B, K]
        empty_l, empty_k = t_l == 0, t_k == 0

        def fresh(empty: Tensor) -> tuple[Tensor, Tensor]:
            """A slot drawn uniformly among the empty ones ``[B]``, and how many there are."""
            count = empty.sum(-1)
            pick = (torch.rand(B, generator=g, device=dev, dtype=dtype) * count).long()
            rank = empty.long().cumsum(-1) - 1
            return ((rank == pick.unsqueeze(-1)) & empty).long().argmax(-1), count

        if kind == "Ci":
            new_l, num_l = fresh(empty_l)
            new_k, num_k = fresh(empty_k)
            cell = self.n_ci.flatten(1)  # [B, L K]

            def exclusive(ids: Tensor) -> Tensor:
                l, k = ids // K, ids % K
                n = cell[rows, ids]
                return (n == t_l[rows, l]) & (n == t_k[rows, k])

            ca, ia, cb, ib = za // K, za % K, zb // K, zb % K
            possible = torch.where(
                split,
                exclusive(za) & (num_l > 0) & (num_k > 0),
                exclusive(za) & exclusive(zb) & (ca != cb) & (ia != ib),
            )
            target = torch.where(split, new_l * K + new_k, zb)
            log_e = torch.log((num_l * num_k).to(dtype).clamp(min=1))
            log_e_merged = torch.log(((num_l + 1) * (num_k + 1)).to(dtype))
        else:
            occupancy = t_l if kind == "C" else t_k
            new_slot, num_empty = fresh(occupancy == 0)
            possible = ~split | (num_empty > 0)
            target = torch.where(split, new_slot, zb)  # b's group's label
            log_e = torch.log(num_empty.to(dtype).clamp(min=1))
            log_e_merged = torch.log((num_empty + 1).to(dtype))

        member = (z == za.unsqueeze(-1)) | (~split.unsqueeze(-1) & (z == zb.unsqueeze(-1)))
        member &= possible.unsqueeze(-1)
        member[rows, a] = False
        member[rows, b] = False
        keys = torch.rand(B, N, generator=g, device=dev, dtype=dtype)
        keys = torch.where(member, keys, torch.full_like(keys, 2.0))
        order = keys.argsort(-1)
        count = member.sum(-1)
        width = int(count.max())

        # scratch statistics per chain: slot 0 = a's group, 1 = b's group, 2 = the merged one
        scratch = {c.name: c.init_stats(B, 3, device=dev, dtype=dtype) for c in comps}
        marginal = torch.zeros(B, 3, device=dev, dtype=dtype)
        # allocation counts per group and label of the other index: [B, 2, S_other]
        alloc = torch.zeros(B, 2, S_other, device=dev, dtype=dtype)
        log_q = torch.zeros(B, device=dev, dtype=dtype)
        groups = torch.zeros(B, N, dtype=torch.long, device=dev)  # 0: a's group, 1: b's

        def predict(n: Tensor, ok: Mapping[str, Tensor]) -> Tensor:
            """Log predictive ``[B, 3]`` of observation ``n [B]`` under the three groups
            (0 where ``ok[name] [B]`` is false: not valid, or the modality absent)."""
            lp = torch.zeros(B, 3, device=dev, dtype=dtype)
            for c in comps:
                pred = c.log_predictive(scratch[c.name], self.values[c.name].index_select(0, n))
                lp = lp + torch.where(ok[c.name].unsqueeze(-1), pred, 0.0)
            return lp

        def insert(
            n: Tensor, group: Tensor, ok: Mapping[str, Tensor], other_n: Tensor, valid: Tensor
        ) -> None:
            """Add observation ``n [B]`` (other index ``other_n [B]``) to ``group [B]`` and to
            the merged group."""
            nonlocal alloc
            merged = torch.full_like(group, 2)
            for c in comps:
                x = self.values[c.name].index_select(0, n)
                s = scratch[c.name]
                updated = c.update(c.update(s, x, group), x, merged)
                scratch[c.name] = where_rows(ok[c.name], updated, s)
            index = group * S_other + other_n
            onehot = torch.nn.functional.one_hot(index, 2 * S_other).to(dtype)
            alloc = alloc + (onehot * valid.unsqueeze(-1)).view(B, 2, S_other)

        def observed(n: Tensor, valid: Tensor) -> dict[str, Tensor]:
            return {c.name: valid & self.present[c.name][n] for c in comps}

        everyone = possible
        lp = predict(a, observed(a, everyone))
        marginal = marginal + lp * lp.new_tensor([1.0, 0.0, 1.0])
        insert(a, torch.zeros_like(a), observed(a, everyone), other[rows, a], everyone)
        lp = predict(b, observed(b, everyone))
        marginal = marginal + lp * lp.new_tensor([0.0, 1.0, 1.0])
        insert(b, torch.ones_like(b), observed(b, everyone), other[rows, b], everyone)
        groups[rows, b] = 1
        a_over_L, g_over_K = model.prior.alpha / L, model.prior.gamma / K
        # the members in their allocation order, gathered once: [B, width] each
        ordered = order[:, :width]
        valid_all = torch.arange(width, device=dev) < count.unsqueeze(-1)
        z_all, other_all = z.gather(1, ordered), other.gather(1, ordered)
        present_all = {c.name: self.present[c.name][ordered] for c in comps}
        groups_all = groups.gather(1, ordered)  # kept where a column is past a chain's count
        for j in range(width):
            n, valid, other_n = ordered[:, j], valid_all[:, j], other_all[:, j]
            ok = {name: valid & present[:, j] for name, present in present_all.items()}
            lp = predict(n, ok)
            # allocated so far with the same other label: [B, 2]
            same = alloc.gather(2, other_n.view(B, 1, 1).expand(B, 2, 1)).squeeze(-1)
            T = alloc.sum(-1)
            if kind == "i":  # (t_{C_n, k} + γ/K); the denominators are equal
                prior = torch.log(same + g_over_K)
            else:  # (T_g + α/L) (t_{g, i_n} + γ/K) / (T_g + γ); for "Ci" t_{g, i_n} = T_g
                prior = (
                    torch.log(T + a_over_L)
                    + torch.log(same + g_over_K)
                    - torch.log(T + model.prior.gamma)
                )
            log_p = torch.log_softmax(prior + lp[:, :2], -1)
            u = torch.rand(B, generator=g, device=dev, dtype=dtype)
            drawn = (u >= log_p[:, 0].exp()).long()
            actual = (z_all[:, j] == target).long()
            group = torch.where(split, drawn, actual)
            log_q = log_q + torch.where(valid, log_p.gather(-1, group.unsqueeze(-1))[:, 0], 0.0)
            chosen = lp.gather(-1, group.unsqueeze(-1))[:, 0]
            marginal[:, 0] += torch.where(valid & (group == 0), chosen, 0.0)
            marginal[:, 1] += torch.where(valid & (group == 1), chosen, 0.0)
            marginal[:, 2] += lp[:, 2]
            insert(n, group, ok, other_n, valid)
            groups_all[:, j] = torch.where(valid, group, groups_all[:, j])
        groups.scatter_(1, ordered, groups_all)

        # the proposed labels: split: b's group to the fresh slot; merge: everything to za
        involved = member.clone()
        involved[rows, a] = True
        involved[rows, b] = True
        new_label = torch.where(
            split.unsqueeze(-1),
            torch.where(groups == 1, target.unsqueeze(-1), za.unsqueeze(-1)),
            za.unsqueeze(-1).expand(B, N),
        )
        z_new = torch.where(involved, new_label, z)
        if kind == "Ci":
            c_new, i_new = z_new // K, z_new % K
        elif kind == "C":
            c_new, i_new = z_new, self.positions
        else:
            c_new, i_new = self.concepts, z_new
        n_ci_new = self._counts(c_new, i_new)
        d_prior = model.prior.log_marginal(n_ci_new) - model.prior.log_marginal(self.n_ci)
        d_split = marginal[:, 0] + marginal[:, 1] - marginal[:, 2]  # split minus merged
        d_joint = d_prior + torch.where(split, d_split, -d_split)
        log_ratio = torch.where(split, d_joint + log_e - log_q, d_joint - log_e_merged + log_q)
        u = torch.rand(B, generator=g, device=dev, dtype=dtype)
        accept = possible & (torch.log(u) < log_ratio)

        self.proposed[kind] += B
        self.accepted[kind] += int(accept.sum())
        if not bool(accept.any()):
            return accept
        self.concepts = torch.where(accept.unsqueeze(-1), c_new, self.concepts)
        self.positions = torch.where(accept.unsqueeze(-1), i_new, self.positions)
        self.n_ci = torch.where(accept[:, None, None], n_ci_new, self.n_ci)
        self.log_joint = self.log_joint + torch.where(accept, d_joint, 0.0)
        do_split, do_merge = accept & split, accept & ~split
        for c in comps:
            if kind == "Ci":  # the slot labels of this component's index
                sa, sb, st = (t // K if c.attach == "C" else t % K for t in (za, zb, target))
            else:
                sa, sb, st = za, zb, target
            stats = {key: t.clone() for key, t in self.stats[c.name].items()}
            s = scratch[c.name]
            empty_stats = c.init_stats(B, 1, device=dev, dtype=dtype)
            for key, t in stats.items():
                r = rows[do_split]
                t[r, sa[r]] = s[key][r, 0]
                t[r, st[r]] = s[key][r, 1]
                r = rows[do_merge]
                t[r, sa[r]] = s[key][r, 2]
                t[r, sb[r]] = empty_stats[key][r, 0]
            self.stats[c.name] = stats
        return accept

    def _counts(self, concepts: Tensor, positions: Tensor) -> Tensor:
        """``n_ci [B, L, K]`` of assignments ``[B, N]``: one ``scatter_add`` of ones (whole
        numbers, so the same floats as summing one-hot rows, without the ``[B, N, L K]``
        one-hot tensor)."""
        L, K = self.model.L, self.model.K
        cells = concepts * K + positions
        ones = torch.ones((), dtype=self.dtype, device=cells.device).expand(cells.shape)
        flat = torch.zeros(cells.shape[0], L * K, dtype=self.dtype, device=cells.device)
        return flat.scatter_add_(1, cells, ones).view(-1, L, K)

    def sweep(self) -> None:
        """One Gibbs sweep, then :attr:`split_merge_per_sweep` split-merge proposals per chain,
        cycling through the kinds (concepts, position distributions, places)."""
        if self.single_site:
            self.gibbs_sweep()
        for _ in range(self.split_merge_per_sweep):
            self.split_merge(self.kinds[self._next_kind % len(self.kinds)])
            self._next_kind += 1

    def run(self, sweeps: int, *, burn_in: int | None = None, thin: int = 1) -> Samples:
        """``sweeps`` sweeps; the state after each sweep past ``burn_in`` (default: half)
        that ``thin`` divides is kept."""
        if not isinstance(sweeps, int) or sweeps < 1:
            raise ValueError(f"sweeps must be a positive int, got {sweeps!r}")
        burn_in = sweeps // 2 if burn_in is None else burn_in
        kept_lj, kept_c, kept_i = [], [], []
        for t in range(sweeps):
            self.sweep()
            if t >= burn_in and (t - burn_in) % thin == 0:
                kept_lj.append(self.log_joint.clone())
                kept_c.append(self.concepts.clone())
                kept_i.append(self.positions.clone())
        if not kept_lj:
            kept_lj.append(self.log_joint.clone())
            kept_c.append(self.concepts.clone())
            kept_i.append(self.positions.clone())
        rate = {k: self.accepted[k] / max(1, self.proposed[k]) for k in self.accepted}
        return Samples(torch.stack(kept_lj), torch.stack(kept_c), torch.stack(kept_i), rate)


# -- convergence ---------------------------------------------------------------------------------
def split_rhat(trace: Tensor) -> float:
    """Gelman-Rubin's potential scale reduction of ``trace [T, B]``, each chain split in
    two halves (Gelman et al., BDA3 §11.4); about 1 when the chains agree, NaN for T < 4."""
    T = trace.shape[0]
    if T < 4:
        return float("nan")
    half = T // 2
    chains = torch.cat([trace[:half], trace[half : 2 * half]], dim=1).to(torch.float64)
    n = chains.shape[0]
    means = chains.mean(0)
    within = chains.var(0, unbiased=True).mean()
    between = n * means.var(unbiased=True)
    if float(within) == 0.0:
        return 1.0 if float(between) == 0.0 else float("inf")
    var_plus = (n - 1) / n * within + between / n
    return float(torch.sqrt(var_plus / within))


def convergence(
    samples: Samples,
    scores: Mapping[str, Tensor] | None = None,
    starts: Sequence[str] | None = None,
) -> dict[str, Any]:
    """Do the chains agree? Per chain the mean and best log joint of the kept draws and the
    mean of every score (``scores``: name -> ``[T, B]`` per kept draw, e.g. the ARI of C
    against the ground truth); across chains the spread (largest minus
    smallest chain mean) of each, the split R-hat of the log joint, and each score's mean
    over every draw (``expected_NAME``). ``starts`` names each chain's start (``"truth"``,
    ``"random"``), reported with it.
    """
    lj = samples.log_joint.to(torch.float64)
    B = lj.shape[1]
    scores = dict(scores or {})
    chains: list[dict[str, Any]] = []
    for b in range(B):
        entry: dict[str, Any] = {
            "mean_log_joint": float(lj[:, b].mean()),
            "best_log_joint": float(lj[:, b].max()),
        }
        if starts is not None:
            entry["start"] = starts[b]
        for name, values in scores.items():
            entry[name] = float(values[:, b].to(torch.float64).mean())
        chains.append(entry)

    def spread(key: str) -> float:
        values = [c[key] for c in chains]
        return max(values) - min(values)

    report: dict[str, Any] = {
        "chains": chains,
        "spread_log_joint": spread("mean_log_joint"),
        "rhat_log_joint": split_rhat(lj),
        "best_log_joint": float(lj.max()),
        "accepted": dict(samples.accepted),
    }
    for name, values in scores.items():
        report[f"expected_{name}"] = float(values.to(torch.float64).mean())
        report[f"spread_{name}"] = spread(name)
    return report


def truth_start(truth: Tensor, L: int, K: int) -> tuple[Tensor, Tensor]:
    """A start at the ground truth ``truth [N]`` (place ids): the places relabelled
    ``0, 1, ..`` in order of first appearance, as both C and i (the ideal concept and position
    distribution of every place); places beyond L (or K) share the last label."""
    _, first_seen = torch.unique(truth, return_inverse=True)
    order: dict[int, int] = {}
    labels = []
    for p in first_seen.tolist():
        labels.append(order.setdefault(p, len(order)))
    ids = torch.tensor(labels, device=truth.device)
    return ids.clamp(max=L - 1), ids.clamp(max=K - 1)


__all__ = [
    "GibbsSampler",
    "Samples",
    "build_statistics",
    "check_exchangeable",
    "convergence",
    "gibbs_site",
    "log_joint",
    "split_rhat",
    "truth_start",
    "where_rows",
]
