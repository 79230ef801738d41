"""Reproducible randomness from one ``torch.Generator``: the package's one categorical sampler.

Most draws take the generator directly. Samplers that do not accept one (the gamma draws of
torch.distributions and Pyro) run inside :func:`seeded_from`, which forks torch's global RNG and
seeds it from the generator, so the run stays reproducible and the global RNG is untouched.

Every categorical draw of the package (the filter's ``(C_n, i_n)``, the planners'
pseudo-observations and new assignments, the resampling schemes' ancestors) goes through
:func:`inverse_cdf`: a uniform ``u ∈ [0, 1)`` picks the first category ``m`` whose cumulative
weight exceeds ``u`` times the total, ``F[m] > u F[M-1]`` (the weights need not be normalised).
:func:`categorical` and :func:`categorical_cdf` draw the uniforms for it, one tensor of shape
``[*B, num]`` per call, so each call consumes ``prod(B) · num`` uniforms of the generator in
row-major order; the resampling schemes arrange their own uniforms (sorted, stratified,
systematic) and pass them in. :func:`inverse_cdf_remainder` also returns where the uniform
fell inside its category, so that one uniform draws a pair from a product of categoricals
in two stages (the filter's concept, then its position distribution).
:func:`multinomial_counts` draws only how many of ``n`` independent categorical draws fall in
each category (a chain of binomials), for an estimator that depends on the draws only
through those counts. :func:`stacked_inverse_cdf` is the bag of words' search over many rows'
CDFs at once (its own definition, kept to the bit), most of it read from a guide table.
:func:`standard_normal` is ``normal_``'s draws (to a few ulp, the same stream) with torch's CPU
Box-Muller as tensor operations: the planners' Student-t pseudo-observations.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterator

import torch
from torch import Tensor


@contextlib.contextmanager
def seeded_from(generator: torch.Generator) -> Iterator[None]:
    """Run a block with torch's global RNG seeded from ``generator`` (restored after).

    The seed goes to the generators that the fork restores, the CPU's and, for a CUDA
    ``generator``, its device's: the streams of ``torch.manual_seed`` there, without its
    seeding of every other device (about 1.8 ms a call here, and a change to CUDA's global
    RNG that the fork would not undo)."""
    seed = int(torch.randint(0, 2**62, (1,), generator=generator, device=generator.device))
    cuda = generator.device.type == "cuda"
    index = generator.device.index
    if cuda and index is None:  # a generator of "cuda": the current device, as the fork's
        index = torch.cuda.current_device()
    with torch.random.fork_rng(devices=[index] if cuda else []):
        torch.default_generator.manual_seed(seed)
        if cuda:
            torch.cuda.default_generators[index].manual_seed(seed)
        yield


def standard_normal(shape: tuple[int, ...], *, dtype: torch.dtype, device: torch.device) -> Tensor:
    """Standard normal draws ``[*shape]`` from torch's global RNG: the values of
    ``torch.empty(shape).normal_()`` to a few ulp, from the same uniforms (the generator is
    left where ``normal_`` leaves it), faster in float64 on the CPU: on this project's
    machine 1.5x at one thread and 1.4-2.1x at two for 157 920 values (the sentence
    embedding's 19 740 pseudo-sentences of 8), 1.2x at one and 1.0-1.25x at two for 20 160
    (medians of 40, alternating with ``normal_`` in one process, the freed memory retained
    as the command line does; the two-thread gain at 157 920 read 2.0-2.1x in one session and
    1.4-1.5x in the next).

    torch's CPU ``normal_`` (``normal_fill`` in torch 2.13's
    ATen/native/cpu/DistributionTemplates.h; a contiguous tensor of at least 16 values; if a
    torch of the project's pinned range draws otherwise, tests/test_rng_normal.py fails) fills
    the tensor with uniforms ``u ∈ [0, 1)`` and turns each block of 16 into normals by
    Box-Muller, pairing value ``j`` with ``j + 8`` (``j < 8``),

        z_j = √(−2 log(1 − u_j)) cos(2π u_{j+8}),   z_{j+8} = √(−2 log(1 − u_j)) sin(2π u_{j+8}),

    and, when 16 does not divide the size, draws 16 more uniforms for the last 16 values.
    Its ``log``, ``cos`` and ``sin`` are scalar calls, about 20 ns a value in float64 here
    against 6 ns for the uniforms. Here the same transform is tensor operations (vectorised,
    and split over the threads), so only the functions' last-bit rounding differs
    (tests/test_rng_normal.py). Elsewhere (another dtype or device, fewer than 16 values)
    it is ``normal_`` itself. Call it where ``normal_`` would draw from the global RNG (under
    :func:`seeded_from`).
    """
    size = math.prod(shape)
    if dtype != torch.float64 or torch.device(device).type != "cpu" or size < 16:
        return torch.empty(shape, dtype=dtype, device=device).normal_()
    tail = 16 if size % 16 else 0
    uniforms = torch.empty(size + tail, dtype=dtype).uniform_()
    out = torch.empty(size, dtype=dtype)
    whole = size - size % 16
    _box_muller(uniforms[:whole], out[:whole])
    if tail:
        last = torch.empty(16, dtype=dtype)
        _box_muller(uniforms[size:], last)
        out[size - 16 :] = last
    return out.reshape(shape)


def _box_muller(uniforms: Tensor, out: Tensor) -> None:
    """``normal_fill``'s transform of blocks of 16 uniforms into ``out`` (same length, a
    multiple of 16): :func:`standard_normal`."""
    pairs = uniforms.view(-1, 2, 8)
    radius = torch.log(1 - pairs[:, 0]).mul_(-2.0).sqrt_()
    theta = pairs[:, 1] * (2.0 * math.pi)
    blocks = out.view(-1, 2, 8)
    torch.mul(radius, theta.cos(), out=blocks[:, 0])
    torch.mul(radius, theta.sin_(), out=blocks[:, 1])


def finite_or_zero(peak: Tensor) -> Tensor:
    """``peak`` with its non-finite values (a maximum over ``-inf`` only) replaced by 0, the
    shift of a log-sum-exp that leaves such a row at ``-inf`` (one op, the same floats as
    ``where(isfinite(peak), peak, 0)``)."""
    return torch.nan_to_num(peak, nan=0.0, posinf=0.0, neginf=0.0)


def shifted_exp(logits: Tensor) -> Tensor:
    """``exp(logits − max)`` along the last dim: weights proportional to ``softmax(logits)``
    (a row of ``-inf`` gives zeros)."""
    return (logits - finite_or_zero(logits.amax(-1, keepdim=True))).exp_()


def inverse_cdf(cdf: Tensor, uniforms: Tensor) -> Tensor:
    """The category of each uniform under cumulative (unnormalised) weights.

    Args:
        cdf: ``F [*B, M]``, non-decreasing along the last dim, ``F[M-1] > 0``.
        uniforms: ``u [*B, N]`` in ``[0, 1)`` (a 1-D ``cdf [M]`` takes any ``u`` shape).

    Returns:
        ``[*B, N]`` long: the first ``m`` with ``F[m] > u F[M-1]`` (so a category of weight 0
        is never drawn), clamped to ``M − 1`` against rounding.
    """
    scaled = (uniforms * cdf[..., -1:]).contiguous()
    index = torch.searchsorted(cdf.contiguous(), scaled, right=True)
    return index.clamp_(max=cdf.shape[-1] - 1)


#: The most buckets of :func:`stacked_inverse_cdf`'s guide table over all its rows (``Q B``:
#: 8 MiB of int64 for the table, about three times that at its peak with the counts it is built
#: from). It also keeps ``rank + j / B`` a float for every rank (``Q B <= 2⁵³``).
GUIDE_ENTRIES = 2**20


def guide_buckets(rows: int, categories: int, draws: int) -> int | None:
    """The buckets ``B`` of :func:`stacked_inverse_cdf`'s guide table for ``draws`` uniforms in
    ``rows`` rows of ``categories``: the power of two at or above ``16 G``, at most
    :data:`GUIDE_ENTRIES` over all rows; ``None`` (search every uniform) when that leaves
    fewer buckets than categories or more buckets than uniforms (the table would cost more
    than the searches it saves)."""
    most = 2 ** int(math.log2(max(1, GUIDE_ENTRIES // max(1, rows))))
    buckets = min(2 ** math.ceil(math.log2(16 * max(1, categories))), most)
    return None if buckets < categories or draws < rows * buckets else buckets


def stacked_inverse_cdf(cdf: Tensor, rank: Tensor, uniforms: Tensor) -> Tensor:
    """The category of uniform ``uniforms[n, j]`` (in ``[0, 1)``) in row ``rank[n]`` of
    ``cdf [Q, G]`` (float64, each row non-decreasing from ``>= 0`` to exactly 1): ``[N, num]``
    long, the indices of the one search over the rows stacked and shifted by their rank,

        searchsorted(flatten(cdf + q), rank + u, right=True) − rank G, clamped to [0, G − 1],

    to the bit (the search the bag of words' draws are defined by), found mostly without a
    search.

    Within row ``q`` the search counts the values ``c = (cdf + q) − q`` (exact differences,
    Sterbenz's lemma: every value of row ``q`` lies in ``[q, q + 1]``) that are ``<= (rank +
    u) − rank``; the rows before count ``G`` each, and those after only when ``rank + u``
    rounds up to ``rank + 1``, where every ``c`` of the row counts and the clamp gives ``G −
    1``. A guide table over ``B`` equal buckets of ``[0, 1]`` (``B`` a power of two, so ``c B``
    and ``u B`` are exact and ``c <= j / B`` iff ``ceil(c B) <= j``) holds the count for
    every bucket ``j`` with no ``c`` in ``(j / B, (j + 1) / B]``: a uniform of bucket ``j =
    floor(u B)`` has ``(rank + u) − rank`` in ``[j / B, (j + 1) / B]``, as rounding is
    monotone and ``rank + j / B`` is a float (:data:`GUIDE_ENTRIES`). The last bucket holds
    ``c = 1`` and is always searched, so the rounding up to the next row is. Only the uniforms
    of the buckets that hold a ``c`` (a few percent at ``B >= 16 G``) are searched. The table
    costs about ``Q B`` operations: with fewer uniforms than that, or fewer buckets than
    categories (many rows), every uniform is searched instead."""
    Q, G = cdf.shape
    start = torch.arange(Q, device=cdf.device, dtype=cdf.dtype).unsqueeze(-1)
    stacked = cdf + start  # row q spans [q, q + 1]
    buckets = guide_buckets(Q, G, uniforms.numel())

    def search(rows: Tensor, u: Tensor) -> Tensor:  # the definition, for uniforms u of rows
        found = torch.searchsorted(stacked.reshape(-1), rows.to(cdf.dtype) + u, right=True)
        return found - rows * G

    if buckets is None:  # the plain search
        return search(rank.unsqueeze(-1), uniforms).clamp_(0, G - 1)
    first = ((stacked - start) * buckets).ceil_().long().clamp_(max=buckets)  # c <= j / B iff
    # first <= j: [Q, G] (the clamp only guards a row that ends above 1)
    below = torch.zeros(Q, buckets + 1, dtype=torch.long, device=cdf.device)
    below = below.scatter_add_(1, first, torch.ones_like(first)).cumsum_(1)  # #{c <= j / B}
    guide = torch.where(below[:, :-1] == below[:, 1:], below[:, :-1], -1)  # -1: search [Q, B]
    bucket = (uniforms * buckets).long().clamp_(max=buckets - 1)  # u = 1: the last, searched
    key = bucket.add_((rank * buckets).unsqueeze(-1))  # (q, bucket)
    index = guide.reshape(-1).index_select(0, key.reshape(-1)).reshape(key.shape)  # [N, num]
    where = (index < 0).nonzero(as_tuple=True)
    index[where] = search(rank[where[0]], uniforms[where])
    return index.clamp_(0, G - 1)


def bin_edges(cdf: Tensor, m: Tensor, *, below_first: float) -> tuple[Tensor, Tensor]:
    """``(F[m−1], F[m])`` of categories ``m [*B, k]`` (long) under ``cdf [*B, M]``, with
    ``below_first`` as ``F[−1]`` (the lower edge of category 0)."""
    upper = cdf.gather(-1, m)
    lower = cdf.gather(-1, (m - 1).clamp_(min=0))
    return torch.where(m > 0, lower, torch.full_like(lower, below_first)), upper


def inverse_cdf_remainder(cdf: Tensor, uniforms: Tensor) -> tuple[Tensor, Tensor]:
    """:func:`inverse_cdf` of ``uniforms [*B, 1]`` (one per row) and what is left of each.

    Returns ``(m [*B], v [*B, 1])``: the category ``m`` and the position ``v ∈ [0, 1)`` of
    ``u F[M-1]`` inside ``m``'s bin, ``v = (u F[M-1] − F[m-1]) / (F[m] − F[m-1])``. Given ``m``,
    ``v`` is uniform, so it can draw a second categorical inside category ``m``: the pair is
    the draw of one uniform from the product categorical flattened in (first, second) order.
    """
    m = inverse_cdf(cdf, uniforms)  # [*B, 1]
    lower, upper = bin_edges(cdf, m, below_first=0.0)
    v = (uniforms * cdf[..., -1:] - lower) / (upper - lower)
    return m.squeeze(-1), v.clamp_(0.0, 1.0 - torch.finfo(v.dtype).eps)


def categorical_cdf(cdf: Tensor, generator: torch.Generator, num: int | None = None) -> Tensor:
    """Draws from the categorical of cumulative weights ``cdf [*B, M]`` (see :func:`inverse_cdf`).

    Returns ``[*B]`` (one draw per row, ``num=None``) or ``[*B, num]``; it consumes one uniform
    per draw, drawn as one ``[*B, num or 1]`` tensor.
    """
    shape = (*cdf.shape[:-1], 1 if num is None else num)
    u = torch.rand(shape, generator=generator, device=cdf.device, dtype=cdf.dtype)
    index = inverse_cdf(cdf, u)
    return index.squeeze(-1) if num is None else index


def inverse_cdf_rows(cdf: Tensor, rows: Tensor, uniforms: Tensor, likely: Tensor) -> Tensor:
    """:func:`inverse_cdf` of uniform ``uniforms[n]`` (``[N, 1]``) in row ``rows[n]`` of ``cdf
    [U, M]``: ``[N]`` long, the categories of ``inverse_cdf(cdf[rows], uniforms)``.

    ``likely [U]`` is a guess of each row's category (a Gibbs move's current cell): a uniform
    that falls in the guessed bin, ``F[g−1] <= u F[M−1] < F[g]``, is that category (the first
    ``m`` with ``F[m] > u F[M−1]``) without a search, so the ``[N, M]`` rows are gathered and
    searched only for the others.
    """
    scaled = uniforms.squeeze(-1) * cdf[:, -1].index_select(0, rows)  # u F[M-1], as there
    lower, upper = (
        e.squeeze(-1) for e in bin_edges(cdf, likely.unsqueeze(-1), below_first=-math.inf)
    )
    inside = (upper.index_select(0, rows) > scaled) & (lower.index_select(0, rows) <= scaled)
    choice = likely.index_select(0, rows)
    if not bool(inside.all()):
        other = (~inside).nonzero().squeeze(-1)
        searched = cdf.index_select(0, rows.index_select(0, other))
        choice[other] = inverse_cdf(searched, uniforms.index_select(0, other)).squeeze(-1)
    return choice


def categorical_cdf_rows(
    cdf: Tensor, rows: Tensor, likely: Tensor, generator: torch.Generator
) -> Tensor:
    """One draw from row ``rows[n]`` of ``cdf [U, M]`` for every ``n`` (:func:`inverse_cdf_rows`
    with the guesses ``likely [U]``): ``[N]``, the same uniforms and categories as
    ``categorical_cdf(cdf[rows], generator)``."""
    shape = (rows.shape[0], 1)
    u = torch.rand(shape, generator=generator, device=cdf.device, dtype=cdf.dtype)
    return inverse_cdf_rows(cdf, rows, u, likely)


def categorical(logits: Tensor, generator: torch.Generator, num: int | None = None) -> Tensor:
    """Draws from ``softmax(logits)`` per row: ``[*B, M]`` -> ``[*B]`` (``num=None``) or
    ``[*B, num]`` (independent draws), by the inverse CDF of ``exp(logits − max)``."""
    return categorical_cdf(shifted_exp(logits).cumsum_(-1), generator, num)


def multinomial_counts(weights: Tensor, totals: Tensor, generator: torch.Generator) -> Tensor:
    """Counts ``N [*B, V] ~ Multinomial(n, p)`` with ``n = totals [*B]`` (whole numbers, as
    floats) and ``p`` the rows of ``weights [*B, V]`` (non-negative, not necessarily
    normalised, each row with a positive sum).

    The law of the counts of ``n`` independent :func:`categorical` draws, drawn as the chain of
    conditional binomials ``N_v ~ Binomial(n − Σ_{u<v} N_u, p_v / Σ_{u≥v} p_u)``: ``V − 1``
    calls of ``torch.binomial`` on ``[*B]`` instead of ``n`` uniforms per row. A category of
    weight 0 gets 0; once the weights left are all 0 the chain's ratio is exactly 1, so
    rounding never puts a count there.
    """
    by_value = weights.movedim(-1, 0)
    tail = by_value.flip(0).cumsum(0).flip(0)  # Σ_{u ≥ v} p_u
    ratio = torch.where(tail > 0, by_value / tail, torch.zeros_like(tail)).clamp_(0, 1)
    left = totals.to(weights.dtype).expand(weights.shape[:-1]).clone()
    counts = torch.empty_like(by_value)
    for v in range(by_value.shape[0] - 1):
        counts[v] = torch.binomial(left, ratio[v].contiguous(), generator=generator)
        left -= counts[v]
    counts[-1] = left
    return counts.movedim(0, -1)
