"""``GaussianPosition``: positions as Gaussians with a Normal-inverse-Wishart prior.

Paper, Eq. (x) and Appendix A.3, Eq. (x_n): with the NIW posterior of slot ``k``
(``t`` points, mean ``x̄``)

    κ_k = κ0 + t,  ν_k = ν0 + t,  m_k = (t x̄ + κ0 m0) / κ_k,
    V_k = V0 + Σ x xᵀ + κ0 m0 m0ᵀ − κ_k m_k m_kᵀ,

the posterior predictive is the Student-t

    p(x | k) = St(x | m_k, V_k (κ_k + 1) / (κ_k (ν_k − D + 1)), ν_k − D + 1).

Statistics per particle and slot: ``n [R, K]``, ``sum_x [R, K, D]``, ``sum_xx [R, K, D, D]``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pyro.distributions as dist
import torch
from torch import Tensor

from spcoae_torch.models.base import Attachment, Component, Stats, add_to_slot
from spcoae_torch.models.quadratic_forms import (
    cholesky,
    mahalanobis,
    quadratic_form_features,
    quadratic_form_weights,
    symmetric_positive_definite,
    triangular_inverse,
)
from spcoae_torch.rng import seeded_from, standard_normal


class GaussianPosition(Component):
    """Gaussian position distributions of any dimension ``D`` with an NIW prior.

    Args:
        m0: prior mean ``[D]``.
        kappa0: prior pseudo-count of the mean (> 0).
        V0: IW scale matrix ``[D, D]`` (symmetric positive definite).
        nu0: IW degrees of freedom (> D − 1).
    """

    event_dim = 1

    def __init__(
        self,
        m0: Sequence[float] = (0.0, 0.0),
        kappa0: float = 0.001,
        V0: Sequence[Sequence[float]] = ((1.5, 0.0), (0.0, 1.5)),
        nu0: float = 4.0,
        *,
        name: str = "position",
        attach: Attachment = "i",
    ) -> None:
        super().__init__(name, attach)
        m0_t = torch.as_tensor(m0, dtype=torch.float64)
        V0_t = torch.as_tensor(V0, dtype=torch.float64)
        dim = m0_t.shape[-1] if m0_t.dim() == 1 else -1
        if m0_t.dim() != 1 or V0_t.shape != (dim, dim):
            raise ValueError(
                f"{name}: m0 must be [D] and V0 [D, D], got {tuple(m0_t.shape)} "
                f"and {tuple(V0_t.shape)}"
            )
        if not kappa0 > 0:
            raise ValueError(f"{name}: kappa0 must be > 0, got {kappa0}")
        if not nu0 > dim - 1:
            raise ValueError(f"{name}: nu0 must be > D - 1 = {dim - 1}, got {nu0}")
        if not symmetric_positive_definite(V0_t):
            raise ValueError(f"{name}: V0 must be symmetric positive definite")
        self.dim = dim
        self.m0, self.kappa0, self.V0, self.nu0 = m0_t, float(kappa0), V0_t, float(nu0)
        self._prior_cache: dict[tuple[torch.device, torch.dtype], tuple[Tensor, Tensor]] = {}
        scatter = V0_t + self.kappa0 * torch.outer(m0_t, m0_t)  # V0 + κ0 m0 m0ᵀ
        self._planar_prior = (m0_t.tolist(), scatter.tolist())  # Python floats

    # -- observations -------------------------------------------------------------------------
    def validate(self, value: Any) -> None:
        try:
            raw = np.asarray(value.cpu() if isinstance(value, Tensor) else value)
        except (TypeError, ValueError):  # e.g. rows of different lengths
            raw = None
        if raw is None or raw.dtype.kind not in "iuf":  # numbers: not "1.5" (text), True (bool)
            raise ValueError(f"{self.name}: not a numeric position: {value!r}")
        array = raw.astype(float)
        if array.shape != (self.dim,):
            raise ValueError(
                f"{self.name}: expected a position of dimension {self.dim}, got shape "
                f"{array.shape} ({value!r})"
            )
        if not np.isfinite(array).all():
            raise ValueError(f"{self.name}: position must be finite, got {value!r}")

    def encode(self, value: Any, *, device: torch.device, dtype: torch.dtype) -> Tensor:
        return torch.as_tensor(np.asarray(value, dtype=float), device=device, dtype=dtype)

    # -- statistics ---------------------------------------------------------------------------
    def init_stats(
        self, num_particles: int, num_slots: int, *, device: torch.device, dtype: torch.dtype
    ) -> Stats:
        R, K, D = num_particles, num_slots, self.dim
        return {
            "n": torch.zeros(R, K, device=device, dtype=dtype),
            "sum_x": torch.zeros(R, K, D, device=device, dtype=dtype),
            "sum_xx": torch.zeros(R, K, D, D, device=device, dtype=dtype),
        }

    def niw_posterior(self, stats: Stats) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        """``(m [.., D], kappa [..], V [.., D, D], nu [..])`` of every slot (Appendix A.3)."""
        n, sum_x, sum_xx = stats["n"], stats["sum_x"], stats["sum_xx"]
        m0, prior_scatter = self._prior_terms(n)
        kappa = self.kappa0 + n
        nu = self.nu0 + n
        m = (sum_x + self.kappa0 * m0) / kappa.unsqueeze(-1)
        V = prior_scatter + sum_xx - kappa[..., None, None] * m.unsqueeze(-1) * m.unsqueeze(-2)
        return m, kappa, V, nu

    def _prior_terms(self, like: Tensor) -> tuple[Tensor, Tensor]:
        """``m0`` and ``V0 + κ0 m0 m0ᵀ`` on ``like``'s device and dtype (cached)."""
        key = (like.device, like.dtype)
        if key not in self._prior_cache:
            m0 = self.m0.to(like)
            self._prior_cache[key] = (m0, self.V0.to(like) + self.kappa0 * torch.outer(m0, m0))
        return self._prior_cache[key]

    def student_t(self, stats: Stats) -> tuple[Tensor, Tensor, Tensor]:
        """``(df [.., S], loc [.., S, D], scale_tril [.., S, D, D])`` of every slot's Student-t
        predictive (Eq. (x_n)): df = ν_k − D + 1, loc = m_k, scale = V_k (κ_k + 1) / (κ_k df)."""
        m, kappa, V, nu = self.niw_posterior(stats)
        df = nu - self.dim + 1
        scale = V * ((kappa + 1) / (kappa * df))[..., None, None]
        return df, m, cholesky(scale)

    def log_predictive(self, stats: Stats, x: Tensor) -> Tensor:
        """``log St(x | m_k, scale_k, df_k)`` of ``x [*B, R|1, D]`` in every slot: ``[*B, R, K]``.

        The same density as Pyro's ``MultivariateStudentT.log_prob``, but the normaliser and
        the factor of the scale are computed once per slot ``[R, K]`` instead of once per
        broadcast element ``[*B, R, K]`` (the candidates of a planner or of the padded ARI).
        In the plane (``D == 2``, the paper's) in closed form (:meth:`_planar_log_predictive`);
        otherwise with the Cholesky factor and :func:`mahalanobis` (for one value per element
        its quadratic form expanded about ``m0`` in float64, a batched triangular solve else).
        """
        D = self.dim
        if x.shape[-1] != D:
            raise ValueError(
                f"{self.name}: expected values of dimension {D}, got shape {tuple(x.shape)}"
            )
        if D == 2:
            return self._planar_log_predictive(stats, x)
        df, loc, tril = self.student_t(stats)
        log_norm = self._log_normaliser(df, tril)
        distance = mahalanobis(tril, loc, x.unsqueeze(-2), self._prior_terms(loc)[0])
        return distance.div_(df).log1p_().mul_(-0.5 * (df + D)).sub_(log_norm)  # in place

    def _log_normaliser(self, df: Tensor, tril: Tensor) -> Tensor:
        """``log Z`` of ``St(·, L Lᵀ, df)`` per slot, ``[..]``: ``log |L| + D/2 log(df π) +
        log Γ(df/2) − log Γ((df + D)/2)``."""
        D = self.dim
        return (
            tril.diagonal(dim1=-2, dim2=-1).log().sum(-1)
            + 0.5 * D * df.log()
            + 0.5 * D * math.log(math.pi)
            + torch.lgamma(0.5 * df)
            - torch.lgamma(0.5 * (df + D))
        )

    def _planar_log_predictive(self, stats: Stats, x: Tensor) -> Tensor:
        """:meth:`log_predictive` for ``D = 2`` with no Cholesky factor and no ``lgamma``.

        With the scale Σ = V (κ+1) / (κ ν') (ν' = df = ν − 1) the bivariate Student-t is

            St(x) = Γ(ν'/2 + 1) / (Γ(ν'/2) ν' π |Σ|^½) · (1 + δᵀ Σ⁻¹ δ / ν')^−(ν'/2 + 1)
                  = 1 / (2π |Σ|^½) · (1 + q)^−(ν'/2 + 1),

        since Γ(ν'/2 + 1) = (ν'/2) Γ(ν'/2), where δ = x − m_k and, with V = [[a, b], [b, c]],
        q = δᵀ Σ⁻¹ δ / ν' = (c δ₁² − 2 b δ₁ δ₂ + a δ₂²) κ / (|V| (κ + 1)) (Σ⁻¹ = adj(V) / |V|
        · κ ν' / (κ + 1)) and |Σ| = |V| ((κ+1) / (κ ν'))². Per slot ``[R, K]``: three
        coefficients, the exponent and the normaliser; per element: about ten flops and one
        ``log1p``.
        """
        n, sum_x, sum_xx = stats["n"], stats["sum_x"], stats["sum_xx"]
        (m0_1, m0_2), ((p11, p12), (_, p22)) = self._planar_prior
        inv_kappa = (n + self.kappa0).reciprocal_()  # 1 / κ_k
        s1 = sum_x[..., 0] + self.kappa0 * m0_1  # κ_k m_k, one coordinate at a time
        s2 = sum_x[..., 1] + self.kappa0 * m0_2
        m1, m2 = s1 * inv_kappa, s2 * inv_kappa
        # V_k = V0 + κ0 m0 m0ᵀ + Σ x xᵀ − κ_k m_k m_kᵀ, entry by entry: [.., K] each
        a = torch.sub(sum_xx[..., 0, 0], s1 * m1).add_(p11)
        b = torch.sub(sum_xx[..., 1, 0], s1 * m2).add_(p12)
        c = torch.sub(sum_xx[..., 1, 1], s2 * m2).add_(p22)
        det = (a * c).sub_(b * b)
        shrink = inv_kappa.add_(1.0)  # (κ + 1) / κ
        inverse = (det * shrink).reciprocal_()
        coef_11, coef_12, coef_22 = c.mul_(inverse), b.mul_(inverse.mul(-2.0)), a.mul_(inverse)
        df = n + (self.nu0 - 1.0)
        log_norm = det.sqrt_().mul_(shrink).div_(df).log_().add_(math.log(2.0 * math.pi))
        d1 = x[..., None, 0] - m1  # [*B, R, K]
        d2 = x[..., None, 1] - m2
        q = (coef_11 * d1).add_(coef_12 * d2).mul_(d1).add_(coef_22 * d2 * d2)
        return q.log1p_().mul_(df.mul_(-0.5).sub_(1.0)).sub_(log_norm)

    def update(self, stats: Stats, x: Tensor, slot: Tensor) -> Stats:
        return self._added(stats, x, slot, 1.0)

    def remove(self, stats: Stats, x: Tensor, slot: Tensor) -> Stats:
        """The downdate of :meth:`update`: ``n -= 1``, ``Σx -= x``, ``Σxxᵀ -= x xᵀ`` in slot
        ``slot [*B, R]`` (``x [*B, R|1, D]``), so the NIW posterior (m_k, κ_k, V_k, ν_k) and the
        Student-t predictive are those without ``x``. A slot left with no point gets exactly
        the prior statistics (zeros), not the rounding residue of ``(s + x) − x``, so that empty
        slots stay identical across particles (:meth:`unique_slots` merges them)."""
        out = self._added(stats, x, slot, -1.0)
        empty = out["n"] == 0
        out["sum_x"] = torch.where(empty.unsqueeze(-1), 0.0, out["sum_x"])
        out["sum_xx"] = torch.where(empty[..., None, None], 0.0, out["sum_xx"])
        return out

    @staticmethod
    def _added(stats: Stats, x: Tensor, slot: Tensor, sign: float) -> Stats:
        """``(n, Σx, Σxxᵀ) += sign · (1, x, x xᵀ)`` in slot ``slot [*B, R]``, ``x [*B, R|1, D]``."""
        scatter = x.unsqueeze(-1) * x.unsqueeze(-2)  # [*B, R|1, D, D]
        return {
            "n": add_to_slot(stats["n"], slot, sign),
            "sum_x": add_to_slot(stats["sum_x"], slot, sign * x, event_dims=1),
            "sum_xx": add_to_slot(stats["sum_xx"], slot, sign * scatter, event_dims=2),
        }

    def posterior_mean(self, stats: Stats) -> dict[str, Tensor]:
        """``mu [.., K, D]`` = m_k and ``Sigma [.., K, D, D]`` = V_k / (ν_k − D − 1).

        The inverse-Wishart mean exists only for ν_k > D + 1; where it does not (only with a
        small ν0), the mode V_k / (ν_k + D + 1) is returned instead.
        """
        m, _, V, nu = self.niw_posterior(stats)
        denominator = torch.where(nu > self.dim + 1, nu - self.dim - 1, nu + self.dim + 1)
        return {"mu": m, "Sigma": V / denominator[..., None, None]}

    def sample(self, stats: Stats, slot: Tensor, generator: torch.Generator) -> Tensor:
        """Pseudo-observations ``[*B, R, D]`` from the Student-t of slot ``slot [*B, R]`` (Pyro's
        ``MultivariateStudentT.sample`` of the gathered parameters, under :func:`seeded_from`)."""
        df, loc, tril = self.student_t(stats)  # [R, K], [R, K, D], [R, K, D, D]
        R, K = stats["n"].shape[-2:]
        rows = (slot + torch.arange(R, device=slot.device) * K).reshape(-1)  # [*B R]: (r, k)
        shape = (*slot.shape, self.dim)
        df = df.reshape(R * K).index_select(0, rows).reshape(slot.shape)
        loc = loc.reshape(R * K, self.dim).index_select(0, rows).reshape(shape)
        tril = tril.reshape(R * K, -1).index_select(0, rows).reshape(*shape, self.dim)
        with seeded_from(generator):
            return dist.MultivariateStudentT(df, loc, tril, validate_args=False).sample()

    def sample_log_predictive(
        self, unique: Stats, slot: Tensor, generator: torch.Generator
    ) -> Tensor:
        """:meth:`Component.sample_log_predictive` through the class's own scorer
        (:meth:`_own_scorer`): ``x_n`` drawn from slot ``slot[n]`` of ``unique`` as
        :meth:`sample` draws it, scored under every slot: ``[N, U]``."""
        return self._own_scorer(unique, None)(slot, generator)

    def _own_scorer(
        self, unique: Stats, columns: Tensor | None
    ) -> Callable[[Tensor, torch.Generator], Tensor]:
        """:meth:`Component.sample_scorer`: for ``D ≠ 2`` in float64 (the sentence
        embedding's pseudo-sentences in the IG) a :class:`StudentTDraws` of the slots, which
        draws what :meth:`sample` draws (to a few ulp) and scores its draws 1.5x (19 740 draws
        against 46 slots) to 1.6x (2 520) as fast as ``sample`` then ``log_predictive``, at
        the ``columns`` directly; the default, which the planar (the paper's position, with
        its closed form) and float32 cases keep, gathers them."""
        if self.dim == 2 or unique["n"].dtype != torch.float64 or not self._draws_are_student_t():
            return self._sampled_then_scored(unique, columns)
        return StudentTDraws.of(self, unique, columns)

    def _draws_are_student_t(self) -> bool:
        """Whether :class:`StudentTDraws` scores this class's pseudo-observations as its own
        ``sample`` then ``log_predictive`` would: they are those of
        :meth:`_student_t_events` (a subclass that changes either keeps the default path
        unless it names itself there)."""
        owner = self._student_t_events()
        return not (self._replaces("sample", owner) or self._replaces("log_predictive", owner))

    @classmethod
    def _student_t_events(cls) -> type[GaussianPosition]:
        """The class whose ``sample`` and ``log_predictive`` :class:`StudentTDraws`
        reproduces: GaussianPosition's own."""
        return GaussianPosition

    def entropy(self, stats: Stats) -> Tensor:
        """Entropy of NIW(m_k, κ_k, V_k, ν_k) per slot, in closed form.

        H[NIW] = H[IW(V, ν)] + D/2 (1 + log 2π) − D/2 log κ + ½ E[log |Σ|], with
        H[IW] = H[W(ν, V⁻¹)] − (D + 1) E[log |Λ|] (Λ = Σ⁻¹) and
        E[log |Λ|] = ψ_D(ν/2) + D log 2 − log |V|.
        """
        _, kappa, V, nu = self.niw_posterior(stats)
        D = self.dim
        logdet_V = torch.logdet(V)
        d = torch.arange(D, dtype=nu.dtype, device=nu.device)
        e_logdet_precision = (
            torch.digamma((nu.unsqueeze(-1) - d) / 2).sum(-1) + D * math.log(2.0) - logdet_V
        )
        wishart = torch.distributions.Wishart(
            df=nu, precision_matrix=V, validate_args=False
        )  # precision_matrix of W is the IW scale: W(ν, V⁻¹)
        h_iw = wishart.entropy() - (D + 1) * e_logdet_precision
        return (
            h_iw
            + 0.5 * D * (1.0 + math.log(2 * math.pi))
            - 0.5 * D * torch.log(kappa)
            - 0.5 * e_logdet_precision
        )


@dataclass(frozen=True, eq=False)
class StudentTDraws:
    """The planners' pseudo-observations from ``U`` Student-t slots of a
    :class:`GaussianPosition` (float64, ``D ≠ 2``), each scored at ``C`` columns (slots),
    with what depends on the slots only taken once (:meth:`GaussianPosition.sample_scorer`,
    once per decision): ``scorer(slot [N], generator) -> [N, C]``.

    The draws come from the ``U`` slots; the scores are at ``C`` columns, each a slot
    (``columns`` of :meth:`of`: a planner's distinct units, which may share a slot), so that
    the planner adds them to its other modalities' with no gather.

    Attributes:
        df: ``df [U]``; loc: ``m [U, D]``; factors: the Cholesky factors of the scales as
            rows ``[U, D D]`` (the Student-t predictive, Eq. (x_n)).
        centre: ``m0 [D]``, about which the quadratic forms are expanded.
        column_df: ``df [C]`` of each column's slot.
        weights: ``[P, C]``, :func:`quadratic_form_weights` about ``centre`` with ``df``
            added to the constant, so that ``features(x − m0) @ weights = df + d``.
        half: ``h = (df + D) / 2`` ``[C]``; constant: ``h log df − log Z`` ``[C]``.
    """

    df: Tensor
    loc: Tensor
    factors: Tensor
    centre: Tensor
    column_df: Tensor
    weights: Tensor
    half: Tensor
    constant: Tensor

    @classmethod
    def of(
        cls, component: GaussianPosition, unique: Stats, columns: Tensor | None = None
    ) -> StudentTDraws:
        """The terms of the ``U`` one-slot particles ``unique`` (``[U, 1, ...]``), scored at
        ``columns [C]`` (rows of ``unique``; ``None``: every one, in order)."""
        df, loc, tril = (t.flatten(0, 1) for t in component.student_t(unique))
        D = component.dim
        centre = component._prior_terms(loc)[0]
        weights = quadratic_form_weights(triangular_inverse(tril), loc - centre)
        weights[-1] += df
        half = 0.5 * (df + D)
        constant = half * df.log() - component._log_normaliser(df, tril)
        factors = tril.reshape(tril.shape[0], -1).contiguous()  # rows for index_select
        column_df = df
        if columns is not None:
            weights = weights.index_select(1, columns)
            column_df, half, constant = (t.index_select(0, columns) for t in (df, half, constant))
        return cls(df, loc, factors, centre, column_df, weights, half, constant)

    @property
    def dim(self) -> int:
        """``D``."""
        return self.loc.shape[-1]

    def __call__(self, slot: Tensor, generator: torch.Generator) -> Tensor:
        """``log St(x_n | slot u)`` of ``x_n`` drawn from slot ``slot[n]``, at every column:
        ``[N, C]``."""
        return self.log_density(self.draw(slot, generator))

    def draw(self, slot: Tensor, generator: torch.Generator) -> Tensor:
        """``x_n ~ St(m_s, L_s L_sᵀ, df_s)``, ``s = slot[n]`` (``[N]``): ``[N, D]``.

        Pyro's ``MultivariateStudentT.rsample`` step by step, under :func:`seeded_from` as
        :meth:`GaussianPosition.sample` runs it, so the same draws: ``z ~ N(0, I)`` first
        (:func:`standard_normal`: ``normal_``'s values to a few ulp), then ``w ~ χ²(df) = 2
        Γ(df / 2)`` (torch's ``Chi2``: ``_standard_gamma(df / 2) / 0.5``, at least the
        smallest normal float), and ``x = m + L z / √(w / df)`` (the factors gathered as rows
        of a decision's table, not rebuilt per call)."""
        df = self.df.index_select(0, slot)  # [N]
        with seeded_from(generator):
            z = standard_normal((slot.shape[0], self.dim), dtype=df.dtype, device=df.device)
            w = torch._standard_gamma(0.5 * df).div_(0.5).clamp_(min=torch.finfo(df.dtype).tiny)
        y = z * torch.rsqrt(w / df).unsqueeze(-1)
        factors = self.factors.index_select(0, slot).view(-1, self.dim, self.dim)
        return self.loc.index_select(0, slot) + (factors @ y.unsqueeze(-1)).squeeze(-1)

    def log_density(self, x: Tensor) -> Tensor:
        """``log St(x_n | slot u)`` of ``x [N, D]`` at every column's slot ``u``: ``[N, C]``.

        With ``d`` the squared Mahalanobis distance and ``h = (df + D) / 2``,

            log St(x | u) = −h_u log(df_u + d_nu) + (h_u log df_u − log Z_u),

        :meth:`GaussianPosition.log_predictive`'s density with ``log1p(d / df) = log(df +
        d) − log df``: one product of :func:`quadratic_form_features` with ``weights`` gives
        ``df_u + d_nu``, then one ``maximum``, one ``log`` and one ``addcmul`` per element
        (instead of a clamp, a division, a ``log1p``, a product and a difference). It differs from
        ``log_predictive`` by rounding: ``ε h log(df + d)``, about 1e-14 absolute at ``df``
        40 (tests/models/test_student_t_draws.py). ``df + d`` is held at ``df`` or more (``d ≥
        0``, which the expanded form's rounding can break: :func:`mahalanobis` clamps too)."""
        shifted = quadratic_form_features(x - self.centre) @ self.weights  # df + d [N, C]
        torch.maximum(shifted, self.column_df, out=shifted).log_()
        return torch.addcmul(self.constant, shifted, -self.half, out=shifted)
