"""Resample-move rejuvenation of the filter's particles (Gilks & Berzuini 2001).

The paper's filter never revisits an assignment once drawn, so after many resamplings only a
few distinct histories of the early observations survive (path degeneracy; Chopin 2002,
Fearnhead 2004 for mixtures): more particles do not help. Resample-move cures it: after the
resampling of step n, every particle takes ``sweeps`` collapsed Gibbs moves over the (C_m, i_m)
of a window of past observations m, each drawn from its full conditional under the filter's
target p(C_1:n, i_1:n | X_1:n) given the particle's other assignments:

    p(C_m = l, i_m = k | rest) ∝ q̃_m(l, k) computed with observation m taken out of its slot
    (``model.remove``), the terms of Eq. (qn),

the batch posterior's move (:func:`spcoae_torch.engine.gibbs.gibbs_site`), for all particles
at once (computed once per distinct history, see :func:`rejuvenate`). A Gibbs kernel leaves
the target invariant, so a particle system properly weighted for it stays so after the move:
the weights and the running log evidence are unchanged (also when the ESS rule skipped the
resampling and the weights are not uniform), and the evidence estimate stays unbiased (Gilks
& Berzuini 2001, §3).

**The window** (``window = W`` sites per sweep): the last ⌈W/2⌉ observations and ⌊W/2⌋ drawn
uniformly, without replacement, from the older ones, a fresh draw at each rejuvenation; each
sweep visits them in a random order. Why both halves:

- the recent observations were assigned by q_n from the data seen *before* them only, with the
  least information, and they are where the particles still differ; moving them first
  corrects the new observation's assignment and its neighbours';
- path degeneracy is a property of the *old* observations: their assignments are shared by
  almost every particle. A uniform draw of them reaches every past observation (an old one is
  visited at rate ⌊W/2⌋ / (n − ⌈W/2⌉) per rejuvenation, about (W/2) log(N) times over a run
  of N steps when every step rejuvenates), at a cost fixed by W rather than growing with n;
- the schedule (which sites, in which order) is drawn from the filter's generator
  independently of the particles' states and shared by all of them, which keeps every site
  update an exact Gibbs step and lets the observation's value broadcast over the particles
  (``x [1, *event]``); computed once per distinct history (:func:`rejuvenate`), a site costs
  about 0.9 ms on benchmarks/rejuvenation.py's state (R = 1000, 31 groups, one thread), 0.6
  of the paper filter's step there: about 300 small tensor operations, whatever the number
  of groups.

The defaults (one sweep over W = 20 sites every 5 steps) come from the accuracy sweep of
benchmarks/rejuvenation.py (see :data:`DEFAULT_WINDOW`). ``split_merge`` adds, after the
sweeps, Metropolis-Hastings split-merge proposals over the whole history (the batch
posterior's, :meth:`~spcoae_torch.engine.gibbs.GibbsSampler.split_merge`, each particle its
own), for the modes single sites cannot leave (two places in one concept and one position
distribution); a proposal of every particle costs about 50 filter updates at the
benchmark's scale (about 8 whole steps of Experiment I at 0.4 m), so they are off by default.

Each particle keeps its own history (:class:`~spcoae_torch.engine.particles.History`; the
genealogy cannot represent moved histories) and the filter keeps the observations' encoded
values once (:class:`~spcoae_torch.engine.observation_log.ObservationLog`) for the downdates.

Exactness. The move is an exact Gibbs step when every component's predictive is exchangeable
(:meth:`~spcoae_torch.models.base.Component.exchangeable`: positions, vision, the Pólya word
predictive, and the paper's word predictive with one word per bag, Experiment I) and the
vocabulary is fixed. With the paper's plug-in predictive and bags of several words the filter's
target depends on the order of the data and the move is not exactly invariant for it; with a
growing vocabulary the filter scored each observation over the words known then, the move over
the words known now.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import torch

from spcoae_torch.engine.gibbs import KINDS, GibbsSampler, where_rows
from spcoae_torch.engine.model import SpatialConceptModel
from spcoae_torch.engine.observation_log import ObservationLog
from spcoae_torch.engine.particles import History, Lineages, ParticleState, stats_rows
from spcoae_torch.models.base import first_rows, select_rows, unique_rows
from spcoae_torch.rng import categorical_cdf_rows, shifted_exp

#: The defaults of ``--rejuvenate-window``, ``--rejuvenate-every`` and
#: ``--rejuvenate-split-merge``, chosen from benchmarks/rejuvenation.py: at 0.4 m on two
#: generated homes (211 and 256 observations, 3 orders each, R = 1000) one sweep over 20 sites
#: every 5 steps (4 sites per step) lifts the final ARI of C from 0.91 / 0.93 (the paper's
#: filter) to 0.999 / 0.977 and the particles' mean log joint by 42 / 36 nats, as much as 40
#: sites per step do. In Experiment I at 0.4 m (``ig-cost``, five homes x 10 trials) it ends at
#: ARI C / i 0.965 / 0.941 (the paper's filter 0.945 / 0.919, one site per step 0.949 / 0.930);
#: one split-merge proposal per particle and rejuvenation reaches 0.975 / 0.963, within 0.01
#: of the batch posterior. A whole step of those runs (10 of them per setting, one worker)
#: takes 2.4x the paper's filter's with the default and 3.9x with split-merge, which is off by
#: default (docs/results/experiment1.md).
DEFAULT_WINDOW = 20
DEFAULT_EVERY = 5
DEFAULT_SPLIT_MERGE = 0


@dataclass(frozen=True)
class Rejuvenation:
    """When and how much the filter rejuvenates.

    Attributes:
        sweeps: Gibbs sweeps over the window per rejuvenation; 0 is the paper's filter.
        window: W, the observations moved per sweep (see the module).
        every: rejuvenate after every ``every``-th step (when n is a multiple of it).
        split_merge: split-merge proposals per rejuvenation after the sweeps, over the whole
            history, cycling through the kinds of :meth:`GibbsSampler.split_merge` (concepts,
            position distributions, places).
    """

    sweeps: int = 0
    window: int = DEFAULT_WINDOW
    every: int = DEFAULT_EVERY
    split_merge: int = DEFAULT_SPLIT_MERGE

    def __post_init__(self) -> None:
        for name, low in (("sweeps", 0), ("window", 1), ("every", 1), ("split_merge", 0)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise ValueError(f"rejuvenation {name} must be an int >= {low}, got {value!r}")

    @property
    def active(self) -> bool:
        return self.sweeps > 0 or self.split_merge > 0

    def due(self, num_observations: int) -> bool:
        """Whether the step that brought the count to ``num_observations`` rejuvenates."""
        return self.active and num_observations % self.every == 0


def window_sites(num_observations: int, window: int, generator: torch.Generator) -> list[int]:
    """The observations one rejuvenation moves: the last ⌈W/2⌉ and ⌊W/2⌋ older ones drawn
    uniformly without replacement (all of them when ``num_observations <= W``)."""
    n = num_observations
    if n <= window:
        return list(range(n))
    recent = (window + 1) // 2
    older = n - recent
    drawn = torch.randperm(older, generator=generator, device=generator.device)
    return sorted(drawn[: window - recent].tolist()) + list(range(older, n))


def rejuvenate(
    model: SpatialConceptModel,
    state: ParticleState,
    log: ObservationLog,
    generator: torch.Generator,
    *,
    sweeps: int,
    window: int,
    split_merge: int = 0,
    first_kind: int = 0,
) -> ParticleState:
    """``sweeps`` Gibbs sweeps of every particle over a window of past observations, then
    ``split_merge`` split-merge proposals.

    Args:
        state: particles with their own :class:`History` (its rows ``[U, n]`` and the row of
            each particle ``[R]``) and ``n`` observations.
        log: the ``n`` observations' encoded values.
        split_merge: Metropolis-Hastings split-merge proposals (:meth:`GibbsSampler.split_merge`,
            each invariant for the target), the kinds cycling from ``KINDS[first_kind]``; every
            particle makes its own proposal (a proposal per distinct history would move copies
            together and keep them copies).

    Returns the moved state: counts ``n_ci [R, L, K]``, statistics and histories changed, the
    log weights ``[R]`` and the log evidence unchanged; without split-merge proposals its final
    groups (equal histories, equal statistics) are recorded as its lineages.

    Computed on the distinct histories only. Right after resampling most particles are copies
    (path degeneracy: tens of distinct histories among R = 1000), and particles with the same
    history have the same statistics, hence the same full conditional at a site. So the
    particles are grouped by history (the state's lineages when it has them), each group's
    conditional q̃ [U, L, K] is computed once (``model.remove``, ``model.log_joint``), every
    particle draws its own cell from its group's row with its own uniform (the same draws as
    the per-particle :func:`gibbs_site`), and the new groups are the distinct (group, cell)
    pairs; every new group is its parent with the observation moved to the drawn cell
    (``model.assign``), except that one which draws its old cell (a component whose slot is
    the old one) keeps its parent's statistics exactly; the draws test each particle's
    uniform against its group's current cell first
    (:func:`~spcoae_torch.rng.inverse_cdf_rows`), and a site at which every particle keeps its
    cell changes nothing (nothing is regrouped or rebuilt).
    The groups grow as copies part, at most to R; the R particles' counts and statistics are
    gathered once at the end, and the histories stay one row per group.
    """
    if state.history is None:
        raise ValueError("rejuvenation needs every particle's own history (History)")
    n = state.num_observations
    if len(log) != n:
        raise ValueError(f"{n} observations learned but {len(log)} logged")
    if n == 0 or (sweeps == 0 and split_merge == 0):
        return state
    sites = torch.tensor(window_sites(n, window, generator), dtype=torch.long)
    if state.lineages is not None:  # the filter's record: the same groups, no comparison
        group, first = state.lineages.inverse, state.lineages.first
    else:  # the distinct histories among the rows the particles read
        own = state.history
        rows = torch.cat([own.concept_rows, own.position_rows], 1).to(torch.float64)
        distinct = unique_rows(rows)[0].index_select(0, own.row)  # [R], with gaps where no
        group = torch.unique(distinct, return_inverse=True)[1]  # particle reads a row (select)
        first = first_rows(group)  # [U] a representative of each
    concepts, positions = state.history.of(first)  # [U, n] each
    n_ci, stats = state.n_ci.index_select(0, first), stats_rows(state.stats, first)
    cells = model.L * model.K
    for _ in range(sweeps):
        shuffle = torch.randperm(len(sites), generator=generator, device=generator.device)
        for m in sites[shuffle.cpu()].tolist():
            x = log.at(m)
            old_c, old_i = concepts[:, m], positions[:, m]
            out_ci, out_stats = model.remove(n_ci, stats, x, old_c, old_i)
            logits = model.log_joint(out_ci, out_stats, x).flatten(-2)  # [U, L K]
            cdf = shifted_exp(logits).cumsum_(-1)
            old = old_c * model.K + old_i  # [U]
            choice = categorical_cdf_rows(cdf, group, old, generator)  # [R]: a uniform each
            if torch.equal(choice, old.index_select(0, group)):
                continue  # every particle drew its old cell (no group split): nothing changes
            pairs, group = torch.unique(group * cells + choice, return_inverse=True)
            parent, cell = pairs // cells, pairs % cells
            new_c, new_i = cell // model.K, cell % model.K
            concepts, positions = (
                concepts.index_select(0, parent),
                positions.index_select(0, parent),
            )
            concepts[:, m], positions[:, m] = new_c, new_i
            # every new group is its parent with x moved to the drawn cell, except that a group
            # whose cell (a component whose slot) is the old one keeps its parent's exactly
            # (not (s − x) + x)
            kept = {
                "C": new_c == old_c.index_select(0, parent),
                "i": new_i == old_i.index_select(0, parent),
            }
            moved_ci, moved = model.assign(
                out_ci.index_select(0, parent), stats_rows(out_stats, parent), x, new_c, new_i
            )
            stayed = (kept["C"] & kept["i"]).reshape(-1, 1, 1)
            n_ci = torch.where(stayed, n_ci.index_select(0, parent), moved_ci)
            stats = {
                c.name: (
                    where_rows(kept[c.attach], select_rows(stats[c.name], parent), moved[c.name])
                    if c.name in x
                    else select_rows(stats[c.name], parent)  # unobserved here: unchanged
                )
                for c in model.components
            }
    history = History(concepts, positions, group)  # a row per group
    n_ci, stats = n_ci.index_select(0, group), stats_rows(stats, group)
    lineages: Lineages | None = None  # after split-merge: copies may have parted
    if split_merge and n >= 2:  # per particle: copies of a history propose independently
        sampler = GibbsSampler.on_rows(
            model, log, history.concepts, history.positions, n_ci, stats, generator
        )
        for j in range(split_merge):
            sampler.split_merge(KINDS[(first_kind + j) % len(KINDS)])
        history = History.of_particles(sampler.concepts, sampler.positions)
        n_ci, stats = sampler.n_ci, sampler.stats
    else:
        lineages = Lineages(group, first_rows(group))  # the groups: still exact
    result = ParticleState(
        n_ci=n_ci,
        stats=stats,
        log_weights=state.log_weights,
        log_evidence=state.log_evidence,
        genealogy=state.genealogy,
        history=history,
    )
    if lineages is None:
        return result
    return replace(result, lineage_record=lineages.describing(result))
