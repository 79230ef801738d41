"""The component interface: one modality attached to one latent index (C or i).

A component owns its prior hyperparameters and answers, in batch over particles, the few
questions the engine and the planners ask. It is *functional*: the sufficient statistics of
every particle live in the particle state as a dict of tensors shaped ``[R, S, ...]`` (``S`` is
the number of slots: ``L`` concepts for a component attached to ``C``, ``K`` position
distributions for one attached to ``i``), so that resampling is ``t[ancestors]`` on every
tensor with no per-component code. Non-particle state (a growing vocabulary, say) lives in the
component and travels through :meth:`Component.state_dict`.

Shape conventions (``*B`` is any batch shape, ``R|1`` is ``R`` or a broadcast ``1``):

- an observation value, once encoded, is a tensor with :attr:`Component.event_dim` event dims;
- ``log_predictive(stats, x)``: ``x [*B, R|1, *event]`` -> ``[*B, R, S]``;
- ``update(stats, x, slot)``: ``x [*B, R|1, *event]``, ``slot [*B, R]``
  -> stats ``[*B, R, S, ...]``;
- ``remove(stats, x, slot)``: the same shapes; the downdate, ``remove(update(s, x, k), x, k)``
  is ``s`` (to rounding), so that a sampler can take an observation out of its slot, draw
  its slot again and put it back (the batch posterior, :mod:`spcoae_torch.engine.gibbs`, and
  the filter's rejuvenation, :mod:`spcoae_torch.engine.rejuvenation`);
- ``sample(stats, slot, generator)``: ``slot [*B, R]`` -> ``x [*B, R, *event]``;
- ``entropy(stats)``: ``[..., R, S]``.
"""

from __future__ import annotations

import functools
from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import Any, Literal

import torch
from torch import Tensor

Stats = dict[str, Tensor]
Attachment = Literal["C", "i"]


class Component(ABC):
    """A modality of the spatial concept model.

    Attributes:
        name: the key of this modality in an :class:`~spcoae_torch.observation.Observation`.
        attach: the latent index it hangs from: ``"C"`` (concept) or ``"i"`` (position
            distribution).
        event_dim: the number of trailing dims of one encoded observation.
    """

    name: str
    attach: Attachment
    event_dim: int

    def __init__(self, name: str, attach: Attachment) -> None:
        if attach not in ("C", "i"):
            raise ValueError(f"component {name!r}: attach must be 'C' or 'i', got {attach!r}")
        self.name = name
        self.attach = attach

    # -- observations -------------------------------------------------------------------------
    @abstractmethod
    def validate(self, value: Any) -> None:
        """Raise ``ValueError`` naming what is wrong with a raw value; change nothing."""

    @abstractmethod
    def encode(self, value: Any, *, device: torch.device, dtype: torch.dtype) -> Tensor:
        """Turn a validated raw value into its event tensor (may grow non-particle state)."""

    def observed(self, x: Tensor) -> None:  # noqa: B027 - optional hook, empty by default
        """Called once a real (not pseudo) observation ``x [*event]`` has been learned."""

    # -- statistics ---------------------------------------------------------------------------
    @abstractmethod
    def init_stats(
        self, num_particles: int, num_slots: int, *, device: torch.device, dtype: torch.dtype
    ) -> Stats:
        """Statistics of empty slots: tensors ``[R, S, ...]``."""

    @abstractmethod
    def log_predictive(self, stats: Stats, x: Tensor) -> Tensor:
        """Log posterior predictive of ``x [*B, R|1, *event]`` under every slot: ``[*B, R, S]``."""

    @abstractmethod
    def update(self, stats: Stats, x: Tensor, slot: Tensor) -> Stats:
        """Add ``x [*B, R|1, *event]`` to slot ``slot [*B, R]`` of each particle."""

    def log_predictive_after(self, stats: Stats, rows: Tensor, added: Tensor, x: Tensor) -> Tensor:
        """``log p(x[n] | slot rows[n, q] ∪ added[n])``: the log predictive of ``x [N, *event]``
        under the one-slot particles ``stats [P, 1, ...]`` picked by ``rows [N, Q]`` (long,
        in ``[0, P)``) once ``added [N, *event]`` is in them: ``[N, Q]``. The planners'
        one-step look-ahead (EPIG's second answer). The default gathers the ``N Q`` rows and
        calls :meth:`update` and :meth:`log_predictive`; a component may compute it without
        those copies (a bag of words: only the words of ``x``)."""
        N, Q = rows.shape
        picked = select_rows(stats, rows.flatten())  # [N Q, 1, ...]
        zeros = torch.zeros(N * Q, dtype=torch.long, device=rows.device)
        updated = self.update(picked, added.repeat_interleave(Q, 0), zeros)
        return self.log_predictive(updated, x.repeat_interleave(Q, 0))[:, 0].reshape(N, Q)

    def remove(self, stats: Stats, x: Tensor, slot: Tensor) -> Stats:
        """Take ``x [*B, R|1, *event]`` out of slot ``slot [*B, R]`` of each particle: the
        exact inverse of :meth:`update` for the same value and slot (the downdate of the
        sufficient statistics), so that the predictive afterwards is the one before the
        update. Only the samplers that move past assignments need it (the batch posterior and
        the filter's rejuvenation); the paper's filter never calls it.

        Raises:
            NotImplementedError: the component has no downdate (the default).
        """
        raise NotImplementedError(
            f"component {self.name!r} ({type(self).__name__}) has no remove(): the batch "
            "posterior and the filter's rejuvenation need the downdate of its statistics"
        )

    def exchangeable(self, x: Tensor) -> bool:
        """Whether the product of the sequential predictives of the encoded values
        ``x [N, *event]`` is the same in every order, i.e. a joint marginal likelihood (true of
        every conjugate predictive, the default). The batch posterior's log joint and the
        invariance of its moves rely on it."""
        return True

    @abstractmethod
    def posterior_mean(self, stats: Stats) -> dict[str, Tensor]:
        """Posterior means of this modality's parameters per particle and slot."""

    @abstractmethod
    def sample(self, stats: Stats, slot: Tensor, generator: torch.Generator) -> Tensor:
        """Pseudo-observations from the posterior predictive of ``slot [*B, R]``."""

    def sample_log_predictive(
        self, unique: Stats, slot: Tensor, generator: torch.Generator
    ) -> Tensor:
        """Draw one pseudo-observation ``x_n`` from slot ``slot[n]`` (long ``[N]``, ``< U``) of
        ``unique`` (``U`` one-slot particles ``[U, 1, ...]``, :meth:`unique_slots`' form) and
        score it under every one of them: ``log p(x_n | unique u)``, ``[N, U]``.

        The planners' pseudo-observations of Eq. draw_Z_X_a against the distinct slots. The
        default is exactly :meth:`sample` on one particle whose slots are the ``U`` rows,
        then :meth:`log_predictive`; a component may override it to score its draws without
        their dense events (the bag of words: the words drawn, not their counts), drawing the
        same values from the same generator."""
        drawing = {key: t.transpose(0, 1) for key, t in unique.items()}  # [1, U, ...]
        x = self.sample(drawing, slot.unsqueeze(-1), generator)  # [N, 1, *event]
        return self.log_predictive(unique, x)[..., 0]

    def sample_scorer(
        self, unique: Stats, columns: Tensor | None = None
    ) -> Callable[[Tensor, torch.Generator], Tensor]:
        """:meth:`sample_log_predictive` on the distinct slots ``unique`` for many calls (a
        planner's decision draws in chunks; the planners call this, not
        ``sample_log_predictive``): ``scorer(slot, generator)`` is
        ``sample_log_predictive(unique, slot, generator)[:, columns]``, ``[N, C]`` for
        ``columns [C]`` (long, rows of ``unique``, repeats allowed: a planner's distinct units,
        several of which may share this component's slot; ``None``: every slot, ``[N, U]``).
        The default binds ``unique`` and gathers the columns (:func:`select_columns`). A
        component may have its own (:meth:`_own_scorer`), which computes once what depends on
        the slots only and scores at the columns directly (the Gaussian's factors and
        quadratic forms, :class:`~spcoae_torch.models.gaussian_position.StudentTDraws`, the
        bag of words' table), given at most :data:`COLUMNS_PER_SLOT` columns a slot (more are
        scored at the slots and gathered); it is used unless ``sample_log_predictive`` is
        replaced below the class that defines it (a subclass's or an instance's own), which is
        then used as it is."""
        owner = next(k for k in type(self).__mro__ if "_own_scorer" in vars(k))
        if owner is Component or self._replaces("sample_log_predictive", owner):
            return select_columns(functools.partial(self.sample_log_predictive, unique), columns)
        slots = next(iter(unique.values())).shape[0]
        if columns is None or columns.shape[0] <= COLUMNS_PER_SLOT * slots:
            return self._own_scorer(unique, columns)
        return select_columns(self._own_scorer(unique, None), columns)

    def _own_scorer(
        self, unique: Stats, columns: Tensor | None
    ) -> Callable[[Tensor, torch.Generator], Tensor]:
        """A component's own :meth:`sample_scorer` at ``columns`` (``None``: every slot; the
        class that defines it makes its ``sample_log_predictive`` this scorer at every slot);
        the default has none."""
        raise NotImplementedError(f"{type(self).__name__} has no scorer of its own")

    def _replaces(self, name: str, owner: type) -> bool:
        """Whether this component's method ``name`` is another than ``owner``'s (a subclass's
        override or an instance's own, e.g. a test's patch)."""
        return getattr(getattr(self, name), "__func__", None) is not getattr(owner, name)

    def _sampled_then_scored(
        self, unique: Stats, columns: Tensor | None
    ) -> Callable[[Tensor, torch.Generator], Tensor]:
        """The default path of :meth:`sample_log_predictive` (:meth:`sample` then
        :meth:`log_predictive`, whatever the class overrides) as a scorer at ``columns``:
        where a component's own scorer does not apply."""
        default = functools.partial(Component.sample_log_predictive, self, unique)
        return select_columns(default, columns)

    @abstractmethod
    def entropy(self, stats: Stats) -> Tensor:
        """Entropy of the posterior of this modality's parameters per slot: ``[..., R, S]``."""

    def enumerate_support(self, *, device: torch.device, dtype: torch.dtype) -> Tensor | None:
        """Every pseudo-observation :meth:`sample` can return, ``[V, *event]``, or ``None``."""
        return None

    def unique_slots(self, stats: Stats) -> tuple[Stats, Tensor]:
        """The distinct slot statistics across particles, for exact deduplicated evaluation.

        Returns ``(unique, inverse)``: ``unique`` holds the ``U`` distinct slots as ``U``
        one-slot particles (every tensor ``[U, 1, ...]``, a valid ``stats`` argument of every
        method here), and ``inverse [R, S]`` (long) maps slot ``s`` of particle ``r`` to its
        row, so that ``log_predictive(unique, x)[..., inverse[r, s], 0]`` equals
        ``log_predictive(stats, x)[..., r, s]`` (to rounding). Identical slots are frequent
        (copies after resampling, label-permuted particles, empty slots), so ``U`` is often far
        below ``R·S``. Two slots merge only when every statistic is equal; the default flattens
        each tensor per slot and deduplicates the rows (:func:`unique_rows`).
        """
        tensors = list(stats.values())
        R, S = tensors[0].shape[:2]
        keys = torch.cat([t.reshape(R * S, -1).to(torch.float64) for t in tensors], dim=-1)
        inverse, first = unique_rows(keys)
        unique = {
            key: t.reshape(R * S, *t.shape[2:])[first].unsqueeze(1) for key, t in stats.items()
        }
        return unique, inverse.reshape(R, S)

    # -- non-particle state -------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        """Non-particle state (e.g. a vocabulary) needed to resume a run."""
        return {}

    def load_state_dict(self, state: dict[str, Any]) -> None:  # noqa: B027 - nothing by default
        """Restore what :meth:`state_dict` returned."""


def select_rows(stats: Stats, rows: Tensor) -> Stats:
    """One component's statistics at rows ``rows [M]`` of their leading dim: ``{key: [M,
    ...]}``."""
    return {key: t.index_select(0, rows) for key, t in stats.items()}


def add_to_slot(t: Tensor, slot: Tensor, value: Tensor | float, *, event_dims: int = 0) -> Tensor:
    """``t`` with ``value`` added in slot ``slot`` of every particle (a new tensor).

    Args:
        t: statistics ``[*B', R, S, *E]`` (``event_dims = len(E)``), whose leading dims
            broadcast against ``slot``'s.
        slot: ``[*B, R]`` long, the slot of each (batch element, particle).
        value: broadcastable to ``[*B, R, *E]`` (``−x`` takes ``x`` away).

    Returns ``[*B, R, S, *E]``: the same floats as ``t + one_hot(slot) · value`` (adding 0 is
    exact) for finite values, by one out-of-place ``scatter_add`` (1.7-3.9x faster than the
    ``[*B, R, S, *E]`` product at R = 1000, S = 10, E of 0 to 100 values: measured).
    """
    inner = t.shape[t.dim() - event_dims - 1 :]  # [S, *E]
    event = inner[1:]
    index = slot.reshape(*slot.shape, 1, *(1,) * event_dims)
    if event:
        index = index.expand(*slot.shape, 1, *event)
    out = t  # t's leading dims broadcast against slot's: a view where they differ
    if t.shape[: t.dim() - len(inner)] != slot.shape:
        out = t.expand(*slot.shape, *inner)
    if isinstance(value, int | float):  # the scalar's scatter: no tensor made for it
        return out.scatter(slot.dim(), index, value, reduce="add")
    src = torch.as_tensor(value, dtype=t.dtype, device=t.device)
    if src.dim():
        src = src.unsqueeze(src.dim() - event_dims)  # [*B, R|1, 1, *E]
    return out.scatter_add(slot.dim(), index, src.expand(*slot.shape, 1, *event))


def unique_rows(keys: Tensor) -> tuple[Tensor, Tensor]:
    """Exact deduplication of the rows of ``keys [N, F]``: ``(inverse [N], first [U])``.

    ``inverse[n]`` is the group of row ``n`` and ``first[u]`` the first row of group ``u``, so
    ``keys[first[inverse]]`` equals ``keys``. Rows are grouped by a random projection (a 1-D
    sort, much faster than ``torch.unique(dim=0)``), the grouping is then checked row by row,
    and ``torch.unique(dim=0)`` is the fallback if two distinct rows ever share a projection.
    The projection is an elementwise product summed per row, the same operations in the same
    order for every row on the CPU (torch splits a reduction's threads over the output rows
    and sums each row by its index, whatever its alignment), so there equal rows project to
    equal floats: a matrix-vector product does not promise that (MKL's, on this project's AMD
    machine, rounded two equal rows of 15 integers 1 ulp apart, which left equal particles
    apart and made EPIG's pruning depend on the particles' order). CUDA's vectorised
    reductions start each row by its address's alignment, so there equal rows of 128 values
    or more may still round apart: groups are then finer than they could be, never wrong.
    """
    N, F = keys.shape
    device = keys.device
    if N == 0:
        empty = torch.zeros(0, dtype=torch.long, device=device)
        return empty, empty
    generator = torch.Generator(device=device).manual_seed(20240607)
    direction = torch.randn(F, generator=generator, device=device, dtype=keys.dtype)
    _, inverse = torch.unique((keys * direction).sum(-1), return_inverse=True)
    first = first_rows(inverse)
    if not torch.equal(keys[first[inverse]], keys):
        _, inverse = torch.unique(keys, dim=0, return_inverse=True)
        first = first_rows(inverse)
    return inverse, first


#: A component's own scorer takes its per-slot terms at a planner's columns (its scores then
#: come out there, with no gather) while there are at most this many columns per slot, since
#: each extra column costs a slot's scores: on synthetic tables of an Experiment II call
#: (19 740 draws, 46 slots, this 2-core machine, a test run sharing it) the Student-t scores
#: at the columns broke even with the gathered ones at 1.25 columns a slot (8.43 against 8.49
#: ms) and were 1.8x slower at 2.
COLUMNS_PER_SLOT = 1.25


def select_columns(
    scorer: Callable[[Tensor, torch.Generator], Tensor], columns: Tensor | None
) -> Callable[[Tensor, torch.Generator], Tensor]:
    """``scorer``'s scores ``[N, U]`` at ``columns [C]`` (long, in ``[0, U)``): a scorer of
    ``[N, C]`` (``scorer`` itself when ``columns`` is ``None``)."""
    if columns is None:
        return scorer

    def scored(slot: Tensor, generator: torch.Generator) -> Tensor:
        return at_columns(scorer(slot, generator), columns)

    return scored


def at_columns(scores: Tensor, columns: Tensor) -> Tensor:
    """``scores[:, columns]`` of ``scores [N, U]`` and ``columns [C]`` (long): ``[N, C]``, by a
    gather of the expanded index (3x faster than advanced indexing on the CPU)."""
    return scores.gather(1, columns.expand(scores.shape[0], -1))


def first_rows(inverse: Tensor) -> Tensor:
    """``[U]`` the first index ``n`` with ``inverse[n] == u`` for groups ``inverse [N]`` in
    ``[0, U)``, each group non-empty."""
    U = int(inverse.max()) + 1
    positions = torch.arange(inverse.shape[0], device=inverse.device)
    first = torch.full((U,), inverse.shape[0], device=inverse.device, dtype=torch.long)
    return first.scatter_reduce(0, inverse, positions, reduce="amin")
