"""``VisionFeatures``: image features as class counts with a Dirichlet prior on the concept ``C``.

As in SpCoSLAM, the image seen at a place is a vector ``f`` of ``E`` class weights (GoogLeNet's
ImageNet probabilities, ``E = 1000``) drawn from a multinomial ``θ_l`` of its concept, with
``θ_l ~ Dir(α)``. With ``t_l`` the summed features of the images in concept ``l``, the posterior
is ``Dir(t_l + α)`` and the exact (Pólya, Dirichlet-multinomial) predictive of ``f`` is the
ratio of multivariate beta functions

    p(f | l) = B(t_l + α + f) / B(t_l + α)
             = Γ(Σ_e a_le) / Γ(Σ_e a_le + Σ_e f_e) · Π_e Γ(a_le + f_e) / Γ(a_le),  a_l = t_l + α,

the probability of one ordered sequence of ``Σ_e f_e`` class draws (the multinomial coefficient,
the same under every slot, is left out, as for the words). It is exact for non-integer ``f``
too: the likelihood ``Π_e θ_le^(f_e)`` of fractional counts stays conjugate, so ``f`` may be a
probability vector. Only the classes with ``f_e > 0`` enter the product, so a sparse feature
(27 of 1000 classes on average in the SIGVerse data) costs ``O(nnz)``, not ``O(E)``, per slot.

Weight of an image. The data's ``f`` are probabilities ×100, summing to ~80: taken as counts an
image would weigh as ~80 class draws, i.e. ~80 words, and swamp the words and the position.
``total`` (default 1) rescales every observation to sum to ``total`` first, so an image weighs
as one draw, like one word (SpCoSLAM and SpCoTMHP divide the same files by 100 and renormalise
to 1, with ``χ0 = α = 0.1``). ``total=None`` keeps the raw values.

Pseudo-observations (the planners' ``S``): ``pseudo_draws`` class draws from the
Dirichlet-multinomial posterior predictive (``θ ~ Dir(a_l)``, then draws from ``θ``; drawn by the
Pólya urn in ``O(pseudo_draws)`` per image), rescaled to ``total``.

Statistics per particle and slot: ``counts [R, L, E]`` (``t_l``).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
from torch import Tensor

from spcoae_torch.models.base import Attachment, Component, Stats, add_to_slot

#: Elements of the largest gathered ``[*B, R, S, nnz]`` tensor before ``log_predictive`` chunks.
CHUNK_ELEMENTS = 2**24


class VisionFeatures(Component):
    """Image-feature count vectors ``[E]`` with a Dirichlet(α) prior per slot.

    Args:
        num_classes: ``E``, the length of a feature vector (1000 for GoogLeNet).
        alpha: Dirichlet concentration per class (> 0): a float (symmetric) or ``[E]``.
        total: every observation is rescaled to sum to ``total`` (> 0), its weight in class
            draws (default 1: one image counts as one draw, like one word); ``None`` keeps the
            raw values. An all-zero vector stays zero (it then carries no information).
        pseudo_draws: class draws per pseudo-observation (default 100, the data's 1 % steps),
            rescaled to ``total`` (or left as counts when ``total`` is ``None``).
        name: the observation key (``"vision"``).
        attach: ``"C"`` (default, as in SpCoSLAM) or ``"i"``.

    An observation is a sequence, array or tensor of ``E`` finite values >= 0 (integers or
    not), or the path (``str`` or ``os.PathLike``) of a ``googlenet_prob/<i>.csv``, read by
    :func:`~spcoae_torch.envs.features.load_googlenet_features` when it is validated and
    encoded. A point without features simply lacks the modality in its observation.
    """

    event_dim = 1

    def __init__(
        self,
        num_classes: int = 1000,
        alpha: float | Sequence[float] = 0.1,
        *,
        total: float | None = 1.0,
        pseudo_draws: int = 100,
        name: str = "vision",
        attach: Attachment = "C",
    ) -> None:
        super().__init__(name, attach)
        if isinstance(num_classes, bool) or not isinstance(num_classes, int) or num_classes < 1:
            raise ValueError(f"{name}: num_classes must be an int >= 1, got {num_classes!r}")
        alpha_t = torch.as_tensor(alpha, dtype=torch.float64)
        if alpha_t.dim() == 0:
            alpha_t = alpha_t.expand(num_classes).clone()
        if alpha_t.shape != (num_classes,):
            raise ValueError(
                f"{name}: alpha must be a float or [num_classes] = [{num_classes}], got shape "
                f"{tuple(alpha_t.shape)}"
            )
        if not bool(torch.isfinite(alpha_t).all()) or not bool((alpha_t > 0).all()):
            raise ValueError(f"{name}: alpha must be finite and > 0")
        if total is not None and not (np.isfinite(total) and total > 0):
            raise ValueError(f"{name}: total must be > 0 or None, got {total!r}")
        if isinstance(pseudo_draws, bool) or not isinstance(pseudo_draws, int) or pseudo_draws < 1:
            raise ValueError(f"{name}: pseudo_draws must be an int >= 1, got {pseudo_draws!r}")
        self.num_classes = num_classes
        self.alpha = alpha_t
        self.symmetric = bool((alpha_t == alpha_t[0]).all())
        self.total = None if total is None else float(total)
        self.pseudo_draws = pseudo_draws
        self._alpha_cache: dict[tuple[torch.device, torch.dtype], tuple[Tensor, Tensor]] = {}

    def _prior(self, like: Tensor) -> tuple[Tensor, Tensor]:
        """``α [E]`` and ``Σ_e α_e`` (0-dim) on ``like``'s device and dtype (cached)."""
        key = (like.device, like.dtype)
        if key not in self._alpha_cache:
            alpha = self.alpha.to(like)
            self._alpha_cache[key] = (alpha, alpha.sum())
        return self._alpha_cache[key]

    # -- observations -------------------------------------------------------------------------
    def _raw(self, value: Any) -> np.ndarray:
        """The raw feature vector ``[E]`` float64 (read from the file for a path)."""
        if isinstance(value, str | os.PathLike):
            from spcoae_torch.envs.features import load_googlenet_features

            try:
                return load_googlenet_features(value, self.num_classes)
            except ValueError as error:  # DatasetError: names the file and the problem
                raise type(error)(f"{self.name}: {error}") from None
        try:
            array = np.asarray(
                value.detach().cpu() if isinstance(value, Tensor) else value, dtype=np.float64
            )
        except (TypeError, ValueError) as error:
            raise ValueError(f"{self.name}: not a numeric feature vector: {value!r}") from error
        if array.shape != (self.num_classes,):
            raise ValueError(
                f"{self.name}: expected a feature vector of {self.num_classes} values, got shape "
                f"{array.shape}"
            )
        if not np.isfinite(array).all():
            raise ValueError(f"{self.name}: feature values must be finite")
        if (array < 0).any():
            first = int(np.flatnonzero(array < 0)[0])
            raise ValueError(
                f"{self.name}: feature values must be >= 0, got {array[first]} at class {first}"
            )
        return array

    def validate(self, value: Any) -> None:
        self._raw(value)

    def encode(self, value: Any, *, device: torch.device, dtype: torch.dtype) -> Tensor:
        """The feature vector ``[E]``, rescaled to sum to :attr:`total` (unless ``None``/zero)."""
        array = self._raw(value)
        mass = float(array.sum())
        if self.total is not None and mass > 0:
            array = array * (self.total / mass)
        return torch.as_tensor(array, device=device, dtype=dtype)

    # -- statistics ---------------------------------------------------------------------------
    def init_stats(
        self, num_particles: int, num_slots: int, *, device: torch.device, dtype: torch.dtype
    ) -> Stats:
        shape = (num_particles, num_slots, self.num_classes)
        return {"counts": torch.zeros(shape, device=device, dtype=dtype)}

    def log_predictive(self, stats: Stats, x: Tensor) -> Tensor:
        """``log B(t_l + α + f) − log B(t_l + α)``: ``x [*B, R|1, E]`` -> ``[*B, R, S]``.

        With ``g(a, f) = log Γ(a + f) − log Γ(a)`` the numerator is ``Σ_e g(t_le + α_e, f_e)``.
        Only the classes with ``f_e ≠ 0`` count, and of those, the ones a slot has not seen
        (``t_le = 0``) give ``g(α_e, f_e)`` whatever the slot: that part is computed once per
        feature vector, and ``g`` per slot only where ``t_le > 0``. Dense ``f`` (over half the
        classes) takes the plain sum; large batches are split along their first dim.
        """
        counts = stats["counts"]
        alpha, alpha_sum = self._prior(counts)
        xb = x.unsqueeze(-2)  # [*B, R|1, 1, E]
        shape = torch.broadcast_shapes(counts.shape[:-1], xb.shape[:-1])  # [*B, R, S]
        f, index = nonzero_rows(x)  # [*B, R|1, nnz]; the padding has f = 0
        nnz = f.shape[-1]
        sparse = 2 * nnz < self.num_classes
        if x.dim() > 2 and counts.dim() == 3 and x.shape[0] > 1:
            width = nnz if sparse else self.num_classes
            step = max(1, CHUNK_ELEMENTS // max(1, width * int(np.prod(shape[1:]))))
            if step < x.shape[0]:
                return torch.cat([self.log_predictive(stats, part) for part in x.split(step)])
        if sparse:
            prior = alpha[index]
            unseen = torch.lgamma(prior + f) - torch.lgamma(prior)  # g(α_e, f_e)
            numerator = unseen.sum(-1).unsqueeze(-1).expand(shape).contiguous()
            seen = counts.expand(*shape, self.num_classes).gather(
                -1, index.unsqueeze(-2).expand(*shape, nnz)
            )  # t_le of the classes in f: [*B, R, S, nnz]
            where = ((seen > 0) & (f > 0).unsqueeze(-2)).nonzero(as_tuple=True)
            if where[0].numel():
                a = seen[where] + prior.unsqueeze(-2).expand_as(seen)[where]
                f_seen = f.unsqueeze(-2).expand_as(seen)[where]
                change = torch.lgamma(a + f_seen) - torch.lgamma(a)
                change = change - unseen.unsqueeze(-2).expand_as(seen)[where]
                numerator.index_put_(where[:-1], change, accumulate=True)
        else:
            a = counts + alpha
            numerator = (torch.lgamma(a + xb) - torch.lgamma(a)).sum(-1)
        a_sum = counts.sum(-1) + alpha_sum  # [R, S]
        mass = x.sum(-1).unsqueeze(-1)  # [*B, R|1, 1]
        denominator = torch.lgamma(a_sum + mass) - torch.lgamma(a_sum)
        return (numerator - denominator).expand(shape)

    def update(self, stats: Stats, x: Tensor, slot: Tensor) -> Stats:
        """``t_l += f`` for the slot of each particle: ``x [*B, R|1, E]``, ``slot [*B, R]``."""
        counts = stats["counts"]
        return {"counts": add_to_slot(counts, slot, x, event_dims=1)}

    def remove(self, stats: Stats, x: Tensor, slot: Tensor) -> Stats:
        """The downdate of :meth:`update`: ``t_l -= f`` for the slot of each particle
        (``x [*B, R|1, E]``, ``slot [*B, R]``); exact for integer features, to rounding for
        rescaled ones."""
        counts = stats["counts"]
        return {"counts": add_to_slot(counts, slot, -x, event_dims=1)}

    def posterior_mean(self, stats: Stats) -> dict[str, Tensor]:
        """``theta [.., S, E]``: (t_le + α_e) / Σ_e' (t_le' + α_e')."""
        alpha, _ = self._prior(stats["counts"])
        a = stats["counts"] + alpha
        return {"theta": a / a.sum(-1, keepdim=True)}

    def sample(self, stats: Stats, slot: Tensor, generator: torch.Generator) -> Tensor:
        """Pseudo-images ``[*B, R, E]`` of slot ``slot [*B, R]``: :attr:`pseudo_draws` class
        draws from the Dirichlet-multinomial ``DirMult(t_l + α)``, rescaled to :attr:`total`.

        Drawn by the Pólya urn, which never builds a dense ``θ``: draw ``j`` (``0 <= j < n``)
        comes from ``α`` with probability ``A / (A + T + j)`` (``A = Σα``, ``T = Σ t_l``), from
        the slot's counts ``t_l`` with probability ``T / (A + T + j)``, and otherwise repeats a
        uniformly chosen earlier draw. One uniform number per draw decides both which part and
        which class; the repeats are resolved by pointer jumping (``log2 n`` gathers). The law
        is exactly that of ``θ ~ Dir(t_l + α)`` followed by ``n`` draws from ``θ``.
        """
        counts = stats["counts"]
        alpha, alpha_sum = self._prior(counts)
        R, S, E = counts.shape
        n = self.pseudo_draws
        device, wide = counts.device, torch.float64
        rows = (torch.arange(R, device=device) * S + slot).reshape(-1)  # flat slot id [N]
        used, which = torch.unique(rows, return_inverse=True)
        table = counts.reshape(R * S, E)[used].to(wide)  # [Q, E], the slots drawn from
        mass = table.sum(-1)[which]  # T [N]
        slot_of, class_of = table.nonzero(as_tuple=True)  # the seen classes, slot by slot
        cdf = table[slot_of, class_of].cumsum(0)  # [nnz]: one CDF for all the used slots
        first = torch.searchsorted(slot_of, torch.arange(len(used), device=device))
        before = torch.cat([cdf.new_zeros(1), cdf])[first][which]  # cdf before each row's slot
        prior_cdf = None if self.symmetric else alpha.to(wide).cumsum(0)
        A = float(alpha_sum)
        step = torch.arange(n, device=device, dtype=wide)
        v = torch.rand((rows.shape[0], n), generator=generator, device=device, dtype=wide)
        v = v * (A + mass.unsqueeze(-1) + step)  # uniform on [0, A + T + j)
        from_prior = v < A
        from_data = ~from_prior & (v < A + mass.unsqueeze(-1))
        if self.symmetric:  # α_e = A / E: the class of v < A is v // α_e
            prior_class = (v * (E / A)).long()
        else:
            prior_class = torch.searchsorted(prior_cdf, v.contiguous(), right=True)
        position = (before.unsqueeze(-1) + (v - A)).contiguous()
        if len(cdf):
            found = torch.searchsorted(cdf, position, right=True).clamp_(max=len(cdf) - 1)
            data_class = class_of[found]
        else:  # nothing seen in any slot drawn from: no draw comes from the data
            data_class = torch.zeros_like(prior_class)
        draws = torch.where(from_prior, prior_class.clamp_(max=E - 1), data_class)
        earlier = (v - A - mass.unsqueeze(-1)).long()  # a repeat copies draw `earlier` < j
        earlier = torch.minimum(earlier.clamp_(min=0), (step.long() - 1).clamp_(min=0))
        parent = torch.where(from_prior | from_data, step.long().expand_as(earlier), earlier)
        for _ in range(max(1, (n - 1).bit_length())):
            parent = parent.gather(-1, parent)
        draws = draws.gather(-1, parent)
        f = counts.new_zeros(rows.shape[0], E).scatter_add_(-1, draws, counts.new_ones(draws.shape))
        if self.total is not None:
            f = f * (self.total / n)
        return f.reshape(*slot.shape, E)

    def entropy(self, stats: Stats) -> Tensor:
        """Entropy of Dir(t_l + α) per slot ``[.., R, S]``, in closed form:

        H = log B(a) + (a_0 − E) ψ(a_0) − Σ_e (a_e − 1) ψ(a_e),  a_0 = Σ_e a_e.
        """
        alpha, _ = self._prior(stats["counts"])
        a = stats["counts"] + alpha
        return torch.distributions.Dirichlet(a, validate_args=False).entropy()


def nonzero_rows(x: Tensor) -> tuple[Tensor, Tensor]:
    """The non-zero entries of every row of ``x [*B, E]``, left-aligned and zero-padded:
    ``(values [*B, k], index [*B, k])`` (long), ``k`` the most in any row (0 if none)."""
    flat = x.reshape(-1, x.shape[-1])
    rows, cols = flat.nonzero(as_tuple=True)
    per_row = torch.bincount(rows, minlength=flat.shape[0])
    k = int(per_row.max()) if rows.numel() else 0
    rank = torch.arange(rows.numel(), device=x.device) - (per_row.cumsum(0) - per_row)[rows]
    index = torch.zeros(flat.shape[0], k, dtype=torch.long, device=x.device)
    values = torch.zeros(flat.shape[0], k, dtype=x.dtype, device=x.device)
    index[rows, rank] = cols
    values[rows, rank] = flat[rows, cols]
    return values.reshape(*x.shape[:-1], k), index.reshape(*x.shape[:-1], k)
