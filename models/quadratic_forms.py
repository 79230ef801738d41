"""Squared Mahalanobis distances ``‖L⁻¹ (x − μ)‖²`` under lower-triangular factors ``L``: the
Student-t predictive's quadratic form (:mod:`~spcoae_torch.models.gaussian_position`,
Eq. (x_n)), with the expanded form the planners score many values by (one matrix product of
the values' quadratic features with the slots' coefficients), and the factors themselves.
"""

from __future__ import annotations

import torch
from torch import Tensor


def symmetric_positive_definite(matrix: Tensor) -> bool:
    """Whether ``matrix [D, D]`` is symmetric (to ``allclose``) and positive definite (its
    smallest eigenvalue > 0): what a Normal-inverse-Wishart scale ``V0`` must be."""
    return bool(torch.allclose(matrix, matrix.T)) and bool(torch.linalg.eigvalsh(matrix).min() > 0)


def mahalanobis(tril: Tensor, loc: Tensor, x: Tensor, centre: Tensor | None = None) -> Tensor:
    """``‖L⁻¹ (x − μ)‖²`` for lower-triangular ``tril [*S, D, D]``, ``loc [*S, D]`` and
    ``x [*B, *S|1, D]`` broadcast against ``loc``: ``[*B, *S']`` (``S'`` the broadcast of ``S``
    and ``x``'s trailing dims); ``centre [D]`` (default 0) where the values and slots lie.

    When ``x`` is one value per leading element (its ``S`` dims all 1: the filter's
    observation, the planners' pseudo-observations), the factors are inverted once (``L⁻¹``,
    ``[*S, D, D]``) and, in float64, the quadratic form is expanded about ``c = centre``,
    ``x' = x − c``, ``μ' = μ − c``, ``Λ = L⁻ᵀ L⁻¹``:

        (x' − μ')ᵀ Λ (x' − μ') = Σ_{i≤j} (2 − [i = j]) Λ_ij x'_i x'_j − 2 (Λ μ')ᵀ x' + ‖L⁻¹ μ'‖²,

    one matrix product of the features ``[x'_i x'_j (i ≤ j), x', 1]`` ``[prod(B), D (D + 1) / 2
    + D + 1]`` with the slots' coefficients ``[.., prod(S)]``, with no ``[prod(B), prod(S) D]``
    intermediate (``L⁻¹ x − L⁻¹ μ`` of every element and slot, squared and summed: 6x as long
    at the embedding's D = 8 on this project's 2-core machine, 78 against 12 ms for 19 780
    values and 47 slots). Rounding: about ε λ_max(Λ) ‖x'‖² absolute (the square of the
    factor's condition number enters, which the transformed values do not carry): near ε
    times the distance for well-conditioned slots near the centre
    (:meth:`GaussianPosition.log_predictive` gives its prior mean ``m0``); at D = 8, values 3
    from a slot's mean along its widest axis (distances about 9), 7·10⁻¹² absolute for
    variances 1 to 10⁻⁴ and 3·10⁻⁷ for 1 to 10⁻⁸; clamped at 0. In other dtypes (float32, the
    default on CUDA, where the expanded form was 2·10⁻² relative off for variances 1 to 10⁻⁵,
    tests/models/test_student_t_density.py) the transformed values ``[x, 1] @ [L⁻ᵀ; −(L⁻¹
    μ)ᵀ]`` are squared and summed instead. The centre is a constant,
    not taken from the slots, so a slot's distance does not depend on the other slots of the
    call mathematically (the filter's lineages are checked to the bit against the
    per-particle filter, which one product with more columns could in principle round
    otherwise). Else one LAPACK solve per factor with the ``B`` leading elements as its
    right-hand sides.
    """
    D, S = tril.shape[-1], tril.shape[:-2]
    x_slots = x.shape[x.dim() - 1 - len(S) : -1]
    if x.dim() > len(S) and all(d == 1 for d in x_slots):
        inverse = triangular_inverse(tril)  # L⁻¹ [*S, D, D]
        batch = x.shape[: x.dim() - 1 - len(S)]
        flat = x.reshape(-1, D)
        if tril.dtype != torch.float64:
            shift = (inverse @ loc.unsqueeze(-1)).squeeze(-1)  # L⁻¹ μ [*S, D]
            weights = torch.cat([inverse.reshape(-1, D).T, -shift.reshape(1, -1)])  # [D + 1, S D]
            y = torch.cat([flat, torch.ones_like(flat[:, :1])], 1) @ weights  # L⁻¹ x − L⁻¹ μ
            return y.pow_(2).reshape(*batch, *S, D).sum(-1)
        centre = loc.new_zeros(D) if centre is None else centre.to(loc)  # c [D]
        weights = quadratic_form_weights(inverse, loc - centre)
        features = quadratic_form_features(flat - centre)
        return (features @ weights).clamp_(min=0.0).reshape(*batch, *S)
    diff = x - loc
    slots = diff.shape[diff.dim() - 1 - (tril.dim() - 2) : -1]  # S'
    columns = diff.reshape(-1, *slots, D).movedim(0, -1)  # [*S', D, prod(B)]
    solved = torch.linalg.solve_triangular(tril.expand(*slots, D, D), columns, upper=False)
    return solved.pow(2).sum(-2).movedim(-1, 0).reshape(diff.shape[:-1])


def triangular_inverse(tril: Tensor) -> Tensor:
    """``L⁻¹`` of lower-triangular ``tril [.., D, D]`` (one batched triangular solve)."""
    eye = torch.eye(tril.shape[-1], dtype=tril.dtype, device=tril.device).expand_as(tril)
    return torch.linalg.solve_triangular(tril, eye, upper=False)


def quadratic_form_weights(inverse: Tensor, loc: Tensor) -> Tensor:
    """The coefficients of ``(x − μ)ᵀ Λ (x − μ)`` (``Λ = L⁻ᵀ L⁻¹``) in the features of
    :func:`quadratic_form_features`: ``[Σ_{i≤j} (2 − [i = j]) Λ_ij; −2 Λ μ; ‖L⁻¹ μ‖²]`` for
    ``inverse = L⁻¹ [*S, D, D]`` and ``loc = μ [*S, D]`` (both about the same centre):
    ``[D (D + 1) / 2 + D + 1, prod(S)]`` (:func:`mahalanobis`)."""
    D = inverse.shape[-1]
    shift = (inverse @ loc.unsqueeze(-1)).squeeze(-1)  # L⁻¹ μ [*S, D]
    precision = inverse.mT @ inverse  # Λ [*S, D, D]
    i, j = torch.triu_indices(D, D, device=inverse.device)
    twice = 2.0 - (i == j).to(inverse.dtype)
    return torch.cat(
        [
            (precision[..., i, j] * twice).reshape(-1, i.shape[0]).T,
            (inverse.mT @ shift.unsqueeze(-1)).reshape(-1, D).T * -2.0,  # −2 Λ μ
            shift.pow(2).sum(-1).reshape(1, -1),  # ‖L⁻¹ μ‖²
        ]
    )


def quadratic_form_features(x: Tensor) -> Tensor:
    """``[x_i x_j (i ≤ j, row-major), x, 1]`` of ``x [N, D]``: ``[N, D (D + 1) / 2 + D + 1]``,
    filled a row of the upper triangle at a time (``x_i · x_{i:}``)."""
    N, D = x.shape
    pairs = D * (D + 1) // 2
    features = x.new_empty(N, pairs + D + 1)
    column = 0
    for i in range(D):
        torch.mul(x[:, i : i + 1], x[:, i:], out=features[:, column : column + D - i])
        column += D - i
    features[:, pairs:-1] = x
    features[:, -1] = 1.0
    return features


def cholesky(matrix: Tensor) -> Tensor:
    """Lower Cholesky factor of SPD ``matrix [.., D, D]``; closed form when ``D == 2``.

    Batched LAPACK calls cost about 40 ns per tiny matrix; the planar case (the paper's) is
    three elementwise operations instead, about three times faster at ``R K = 10⁴``.
    """
    if matrix.shape[-1] != 2:
        return torch.linalg.cholesky_ex(matrix).L
    l11 = matrix[..., 0, 0].sqrt()
    l21 = matrix[..., 1, 0] / l11
    l22 = (matrix[..., 1, 1] - l21 * l21).sqrt()
    zero = torch.zeros_like(l11)
    return torch.stack([torch.stack([l11, zero], -1), torch.stack([l21, l22], -1)], -2)
