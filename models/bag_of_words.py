"""``BagOfWords``: the words of an utterance as a bag of words on the concept ``C``.

Paper, Eq. (S_n) and Appendix A.3: with ``t_lg`` the count of word ``g`` in concept ``l`` and
``G`` the number of word types known so far, the paper's predictive of a bag ``S`` is

    p(S | l) = Π_g ((t_lg + β) / Σ_g' (t_lg' + β)) ** S_g                   (``"paper"``)

which plugs the posterior mean in for every word of the bag. The exact Dirichlet-multinomial
(Pólya) predictive of the word sequence is the ratio of Dirichlet-multinomial evidences

    p(S | l) = B(t_l + β + S) / B(t_l + β)                                   (``"polya"``)

with ``B`` the multivariate beta function. Both agree for a single word. The vocabulary grows
online as new words arrive unless a fixed one is given; an empty bag is a valid observation
(``p = 1``). Statistics per particle and slot: ``counts [R, L, G]``.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any, Literal

import torch
from torch import Tensor

from spcoae_torch.models.base import Attachment, Component, Stats, add_to_slot
from spcoae_torch.rng import stacked_inverse_cdf

Predictive = Literal["paper", "polya"]


class BagOfWords(Component):
    """Bags of words with a symmetric Dirichlet(β) prior per slot.

    Args:
        beta: Dirichlet concentration per word type (> 0).
        vocabulary: a fixed vocabulary; ``None`` (default) lets it grow with the data.
        predictive: ``"paper"`` (Appendix A.3, default) or ``"polya"`` (exact).
        pseudo_length: words per pseudo-utterance drawn by :meth:`sample`: an int (1 in the
            paper's Experiment I) or ``"observed"`` (a length drawn from the utterances seen so
            far, Experiment II).
    """

    event_dim = 1

    def __init__(
        self,
        beta: float = 0.01,
        *,
        vocabulary: Iterable[str] | None = None,
        predictive: Predictive = "paper",
        pseudo_length: int | Literal["observed"] = 1,
        name: str = "words",
        attach: Attachment = "C",
    ) -> None:
        super().__init__(name, attach)
        if not beta > 0:
            raise ValueError(f"{name}: beta must be > 0, got {beta}")
        if predictive not in ("paper", "polya"):
            raise ValueError(f"{name}: predictive must be 'paper' or 'polya', got {predictive!r}")
        if pseudo_length != "observed" and not (
            isinstance(pseudo_length, int) and pseudo_length >= 1
        ):
            raise ValueError(f"{name}: pseudo_length must be an int >= 1 or 'observed'")
        self.beta = float(beta)
        self.predictive = predictive
        self.pseudo_length = pseudo_length
        self.fixed = vocabulary is not None
        self.words: list[str] = []
        self.index: dict[str, int] = {}
        self.lengths: list[int] = []
        for word in vocabulary or []:
            self._add(word)

    @property
    def vocabulary_size(self) -> int:
        """``G``: the number of word types known now."""
        return len(self.words)

    def _add(self, word: str) -> int:
        if word not in self.index:
            self.index[word] = len(self.words)
            self.words.append(word)
        return self.index[word]

    # -- observations -------------------------------------------------------------------------
    def _as_counts(self, value: Any) -> dict[str, int]:
        if isinstance(value, str):
            raise ValueError(
                f"{self.name}: expected a list of words, got the string {value!r} "
                "(pass [word] or a sentence through a preprocessing pipeline)"
            )
        if isinstance(value, Mapping):
            items = list(value.items())
        elif isinstance(value, Sequence | tuple):
            items = [(word, 1) for word in value]
        else:
            raise ValueError(f"{self.name}: expected a list of words, got {value!r}")
        counts: dict[str, int] = {}
        for word, count in items:
            if not isinstance(word, str) or not word or word != word.strip():
                raise ValueError(
                    f"{self.name}: every word must be a non-empty str without spaces around it, "
                    f"got {word!r}"
                )
            if isinstance(count, bool) or not isinstance(count, int) or count < 0:
                raise ValueError(
                    f"{self.name}: the count of {word!r} must be an int >= 0, got {count!r}"
                )
            counts[word] = counts.get(word, 0) + count
        return counts

    def validate(self, value: Any) -> None:
        counts = self._as_counts(value)
        if self.fixed:
            unknown = [word for word in counts if word not in self.index]
            if unknown:
                raise ValueError(f"{self.name}: words outside the fixed vocabulary: {unknown}")

    def encode(self, value: Any, *, device: torch.device, dtype: torch.dtype) -> Tensor:
        counts = self._as_counts(value)
        indices = [self._add(word) for word in counts]
        x = torch.zeros(self.vocabulary_size, device=device, dtype=dtype)
        if indices:
            x[torch.tensor(indices, device=device)] = torch.tensor(
                list(counts.values()), device=device, dtype=dtype
            )
        return x

    def observed(self, x: Tensor) -> None:
        self.lengths.append(int(x.sum().item()))

    # -- statistics ---------------------------------------------------------------------------
    def _pad(self, t: Tensor) -> Tensor:
        """Pad the last dim of ``t`` with zeros up to the current vocabulary size ``G``."""
        missing = self.vocabulary_size - t.shape[-1]
        return torch.nn.functional.pad(t, (0, missing)) if missing > 0 else t

    def init_stats(
        self, num_particles: int, num_slots: int, *, device: torch.device, dtype: torch.dtype
    ) -> Stats:
        shape = (num_particles, num_slots, self.vocabulary_size)
        return {"counts": torch.zeros(shape, device=device, dtype=dtype)}

    def log_predictive(self, stats: Stats, x: Tensor) -> Tensor:
        counts, x = self._pad(stats["counts"]), self._pad(x)
        G = self.vocabulary_size
        total = counts.sum(-1)  # [R, L]
        if self.predictive == "paper":
            if x.dim() == 2 and x.shape[0] == 1:  # one bag for all particles (the filter)
                heard = x[0].nonzero().squeeze(-1)  # only the words of the bag: [G_S]
                dot = torch.log(counts[..., heard] + self.beta) @ x[0, heard]  # [R, L]
                return dot - torch.xlogy(x[0].sum(-1), total + G * self.beta)
            # many bags (the planners' pseudo-utterances): Σ_g S_g log W_lg, one product with
            # the table of log W (the normaliser taken once per slot, not per bag and slot)
            log_w = torch.log(counts + self.beta) - self._log_normaliser(total).unsqueeze(-1)
            if x.shape[-2] == 1:
                return torch.einsum("...g,rlg->...rl", x.squeeze(-2), log_w)
            return torch.einsum("...rg,rlg->...rl", x, log_w)
        words = x.sum(-1)  # [*B, R|1]
        a = counts + self.beta
        xl = x.unsqueeze(-2)  # [*B, R|1, 1, G]
        numerator = (torch.lgamma(a + xl) - torch.lgamma(a)).sum(-1)
        return numerator - self._log_rising(total + G * self.beta, words.unsqueeze(-1))

    def log_predictive_after(self, stats: Stats, rows: Tensor, added: Tensor, x: Tensor) -> Tensor:
        """:meth:`Component.log_predictive_after` on the words of each bag ``x [N, G]`` only
        (``W`` of them at most, not the ``G`` of the vocabulary), with no updated copy of the
        counts: with ``t_ug`` the counts of row ``u``, ``a`` the added bag and ``t_u = Σ_g
        t_ug``, ``Σ_{g ∈ x} x_g log(t_ug + a_g + β) − |x| log(t_u + |a| + G β)`` (``"paper"``)
        or ``Σ_{g ∈ x} [log Γ(t_ug + a_g + β + x_g) − log Γ(t_ug + a_g + β)] − log Γ(t_u + |a| +
        G β + |x|) + log Γ(t_u + |a| + G β)`` (``"polya"``): ``[N, Q]``."""
        counts = self._pad(stats["counts"])[:, 0]  # [P, G]
        added, x = self._pad(added), self._pad(x)
        G = self.vocabulary_size
        width = int((x > 0).sum(-1).max()) if x.numel() else 0
        words = x.topk(width, -1).indices  # [N, W]: each bag's words (then zero counts)
        x_w, a_w = x.gather(1, words), added.gather(1, words)  # [N, W]
        base = counts[rows.unsqueeze(-1), words.unsqueeze(1)] + a_w.unsqueeze(1) + self.beta
        total = counts.sum(-1)[rows] + added.sum(-1, keepdim=True) + G * self.beta  # [N, Q]
        length = x.sum(-1, keepdim=True)  # [N, 1]
        if self.predictive == "paper":
            return (x_w.unsqueeze(1) * base.log()).sum(-1) - torch.xlogy(length, total)
        numerator = (torch.lgamma(base + x_w.unsqueeze(1)) - torch.lgamma(base)).sum(-1)
        return numerator - self._log_rising(total, length)

    def _log_normaliser(self, total: Tensor) -> Tensor:
        """``log(t_l + G β)`` per slot, ``[R, L]``, the normaliser of the plug-in product's
        ``log W_lg = log(t_lg + β) − log(t_l + G β)`` (Appendix A.4), computed per slot rather
        than per (bag, slot), by ``torch.xlogy(1, ·)`` (``xlogy`` is ``x · log(y)`` with the
        scalar ``log``, not the vectorised one of ``torch.log``: the same floats as the
        filter's ``xlogy(|S|, t_l + G β)`` for one word); 0 where the normaliser is 0 (no word
        known yet, ``G = 0``: every bag is empty and contributes 0)."""
        norm = total + self.vocabulary_size * self.beta
        log_norm = torch.xlogy(torch.ones((), dtype=norm.dtype, device=norm.device), norm)
        return torch.where(norm == 0, torch.zeros_like(log_norm), log_norm)

    @staticmethod
    def _log_rising(base: Tensor, length: Tensor) -> Tensor:
        """``log Γ(base + length) - log Γ(base)``, the log rising factorial, and exactly 0
        where ``length`` is 0 (an empty bag), also at ``base = 0`` where both terms are inf."""
        base, length = torch.broadcast_tensors(base, length)
        empty = length == 0
        safe = torch.where(empty, torch.ones_like(base), base)
        value = torch.lgamma(safe + length) - torch.lgamma(safe)
        return torch.where(empty, torch.zeros_like(value), value)

    def update(self, stats: Stats, x: Tensor, slot: Tensor) -> Stats:
        counts, x = self._pad(stats["counts"]), self._pad(x)
        return {"counts": add_to_slot(counts, slot, x, event_dims=1)}

    def remove(self, stats: Stats, x: Tensor, slot: Tensor) -> Stats:
        """The downdate of :meth:`update`: ``t_lg -= S_g`` in slot ``slot [*B, R]``. Both the
        bag and the counts are first padded to the current vocabulary, so a bag encoded before
        the vocabulary grew is removed from counts that grew since (and the other way round).
        Counts are integers, so the downdate is exact."""
        counts, x = self._pad(stats["counts"]), self._pad(x)
        return {"counts": add_to_slot(counts, slot, -x, event_dims=1)}

    def exchangeable(self, x: Tensor) -> bool:
        """The Pólya predictive always is; the paper's plug-in product only when no bag of
        ``x [N, G]`` has more than one word (it then equals the Pólya predictive)."""
        return self.predictive == "polya" or bool((x.sum(-1) <= 1).all())

    def posterior_mean(self, stats: Stats) -> dict[str, Tensor]:
        """``W [.., L, G]``: (t_lg + β) / (t_l + G β) (Appendix A.4)."""
        a = self._pad(stats["counts"]) + self.beta
        return {"W": a / a.sum(-1, keepdim=True)}

    def _lengths(self, count: int, generator: torch.Generator) -> tuple[Tensor, int]:
        """Words per pseudo-utterance ``[count, 1]`` (fixed, or drawn from the lengths seen)
        and the longest of them (0 when there are none)."""
        device = generator.device
        if self.pseudo_length != "observed":
            lengths = torch.full((count,), int(self.pseudo_length), device=device)
        else:
            seen = torch.tensor(self.lengths or [1], device=device)
            lengths = seen[torch.randint(len(seen), (count,), generator=generator, device=device)]
        return lengths.unsqueeze(-1), int(lengths.max()) if lengths.numel() else 0

    def _draw_words(
        self, a: Tensor, rows: Tensor, generator: torch.Generator
    ) -> tuple[Tensor, Tensor]:
        """The words of pseudo-utterances drawn i.i.d. from the posterior means ``a [Q, G]``
        (``t + β``, the paper's predictive) of rows ``rows [N]``: ``words [N, W]`` (long) and
        ``spoken [N, W]`` (bool, a bag's first ``length`` words), ``W`` the longest bag."""
        lengths, longest = self._lengths(rows.shape[0], generator)
        if longest == 1:  # torch's one-sample path (an exponential race): its draws as before
            words = torch.multinomial(a[rows], 1, replacement=True, generator=generator)
        elif longest > 1:
            words = _draw_from_rows(a, rows, longest, generator)
        else:  # no draw asked, or only empty utterances heard: every bag is empty
            words = torch.zeros(rows.shape[0], 0, dtype=torch.long, device=a.device)
        return words, torch.arange(longest, device=a.device) < lengths

    def sample(self, stats: Stats, slot: Tensor, generator: torch.Generator) -> Tensor:
        """Pseudo-utterances ``[*B, R, G]`` (counts) of :attr:`pseudo_length` words."""
        a = self._pad(stats["counts"]) + self.beta  # [R, L, G]
        R, L, G = a.shape
        batch = slot.shape[:-1]
        if G == 0:  # no word known yet: the only utterance is the empty bag
            return a.new_zeros(*batch, R, 0)
        rows = (slot + torch.arange(R, device=a.device) * L).reshape(-1)  # (r, l) of each: [N]
        counts = a.new_zeros(rows.shape[0], G)
        if self.predictive == "paper":  # words i.i.d. from the posterior mean
            words, spoken = self._draw_words(a.reshape(R * L, G), rows, generator)
            counts.scatter_add_(-1, words, spoken.to(counts.dtype))
            return counts.reshape(*batch, R, G)
        lengths, longest = self._lengths(rows.shape[0], generator)
        alpha = a.reshape(R * L, G)[rows]  # [N, G]
        for b in range(longest):  # Polya urn: each word drawn joins the counts
            word = torch.multinomial(alpha + counts, 1, generator=generator)
            counts.scatter_add_(-1, word, (lengths > b).to(counts.dtype))
        return counts.reshape(*batch, R, G)

    def sample_log_predictive(
        self, unique: Stats, slot: Tensor, generator: torch.Generator
    ) -> Tensor:
        """:meth:`Component.sample_log_predictive` for the paper's predictive: the words that
        :meth:`sample` draws (the same, from the same generator), each bag scored as
        ``Σ_{k < |S|} log W_{u w_k}`` (the plug-in product of Eq. S_n, ``log W_ug = log(t_ug +
        β) − log(t_u + G β)``, Appendix A.4) by gathering rows of the ``[G, U]`` table, with no
        ``[N, G]`` counts nor their dense product (:meth:`_own_scorer`). Equal to
        :meth:`sample` then :meth:`log_predictive` to rounding (the order of the sum). The
        Pólya predictive, and a vocabulary still empty, take the default."""
        return self._own_scorer(unique, None)(slot, generator)

    def _own_scorer(
        self, unique: Stats, columns: Tensor | None
    ) -> Callable[[Tensor, torch.Generator], Tensor]:
        """:meth:`Component.sample_scorer`: for the paper's predictive the table ``log W``
        taken once per decision, with its columns already those of ``columns`` (so the bags'
        sums come out at the columns, with no gather) and its row of zeros for the unspoken
        words; the default otherwise."""
        counts = self._pad(unique["counts"])[:, 0]  # [U, G]
        G = counts.shape[-1]
        if self.predictive != "paper" or G == 0:
            return self._sampled_then_scored(unique, columns)
        a = counts + self.beta  # [U, G]
        log_w = a.log() - self._log_normaliser(counts.sum(-1)).unsqueeze(-1)
        table = log_w if columns is None else log_w.index_select(0, columns)  # [C or U, G]
        padded = torch.cat([table.T, table.new_zeros(1, table.shape[0])]).contiguous()

        def scored(slot: Tensor, generator: torch.Generator) -> Tensor:
            words, spoken = self._draw_words(a, slot, generator)
            return _sum_of_rows(padded, torch.where(spoken, words, G))

        return scored

    def entropy(self, stats: Stats) -> Tensor:
        """Entropy of Dir(t_l + β) over the current vocabulary, per slot ``[.., R, L]``.

        Before any word is known (``G = 0``) there is no parameter: the entropy is 0.
        """
        a = self._pad(stats["counts"]) + self.beta
        if a.shape[-1] == 0:
            return a.sum(-1)
        return torch.distributions.Dirichlet(a, validate_args=False).entropy()

    def enumerate_support(self, *, device: torch.device, dtype: torch.dtype) -> Tensor | None:
        """The ``G`` one-word utterances when pseudo-utterances have one word, else ``None``."""
        if self.pseudo_length != 1:
            return None
        return torch.eye(self.vocabulary_size, device=device, dtype=dtype)

    # -- non-particle state -------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        return {"words": list(self.words), "lengths": list(self.lengths)}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.words = list(state["words"])
        self.index = {word: g for g, word in enumerate(self.words)}
        self.lengths = list(state["lengths"])


def _draw_from_rows(weights: Tensor, rows: Tensor, num: int, generator: torch.Generator) -> Tensor:
    """``num`` independent draws from row ``rows[n]`` of ``weights [Q, G]`` (positive), for
    each ``n``: ``[N, num]`` long, without a ``[N, G]`` copy of the rows.

    The inverse CDF of every row used, normalised to end at 1 and shifted by the row's rank
    ``q`` among the rows used, is one non-decreasing sequence (row ``q`` spans ``(q, q + 1]``),
    so one ``searchsorted`` of ``q + u`` (``u`` uniform in [0, 1)) draws every word: the law of
    ``torch.multinomial`` with replacement, up to rounding at the bin edges
    (:func:`~spcoae_torch.rng.stacked_inverse_cdf` finds that search's indices, most of them
    from a guide table). The search runs in
    float64 whatever the weights' dtype (``q + F`` is rounded on a grid of ``(q + 1) · 2⁻⁵²``;
    in float32 that grid, ``(q + 1) · 2⁻²³``, would be coarser than the bins of 10⁴ rows).
    """
    present = torch.bincount(rows, minlength=weights.shape[0]) > 0  # torch.unique, no sort
    used = present.nonzero().squeeze(-1)
    rank = (present.cumsum(0) - 1).index_select(0, rows)  # the place of each row among used
    cdf = weights[used].to(torch.float64).cumsum(-1)
    cdf = cdf / cdf[:, -1:]
    uniforms = torch.rand(
        rows.shape[0], num, generator=generator, device=cdf.device, dtype=cdf.dtype
    )
    return stacked_inverse_cdf(cdf, rank, uniforms)


#: Bags per block of :func:`_sum_of_rows` (its ``[block, U]`` partial sums stay in the cache).
BLOCK = 4096


def _sum_of_rows(padded: Tensor, index: Tensor) -> Tensor:
    """``out[n] = Σ_k padded[index[n, k]]``: ``padded [G + 1, U]`` (contiguous, its last row
    zeros, so that ``index == G`` adds nothing), ``index [N, W]`` long in ``[0, G]`` -> ``[N,
    U]``. One ``index_select`` (into one reused buffer) and add per ``k`` into a block of
    ``BLOCK`` rows (no ``[N, W, U]`` intermediate)."""
    U = padded.shape[1]
    N, W = index.shape
    out = padded.new_empty(N, U) if W else padded.new_zeros(N, U)  # every block is written
    columns = index.T.contiguous()  # [W, N]
    scratch = padded.new_empty(min(N, BLOCK), U)  # each word's rows, reused
    for n0 in range(0, N if W else 0, BLOCK):
        block = out[n0 : n0 + BLOCK]
        rows = scratch[: block.shape[0]]
        torch.index_select(padded, 0, columns[0, n0 : n0 + BLOCK], out=block)
        for k in range(1, W):
            block += torch.index_select(padded, 0, columns[k, n0 : n0 + BLOCK], out=rows)
    return out
