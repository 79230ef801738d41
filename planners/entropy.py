"""``EntropyPlanner``: the entropy-based derivation of the same IG (Algorithm 3, Appendix B.2).

IG(Z; X_a | X_n0) = H(p(Z | X_n0)) − E_{X_a} H(p(Z | X_n0, X_a)), so the best candidate is the
one whose expected posterior entropy is smallest. For candidate ``a`` and each pseudo-observation
``X_a^{rj} = (x_a, S^{rj})``, ``S^{rj} ~ p(S | x_a, Z^r)`` (drawn as in
:class:`~spcoae_torch.planners.information_gain.InformationGain`), the online update
(Algorithm 1, steps 1-2: sampling and importance weighting; no resampling, which would only
add noise) runs on all ``R`` particles and the posterior entropy is (Appendix B.2, last equation)

    H(p(Z | X_n0, X_a)) ≈ H(p(C, i | ...)) + Σ_{r'} ω'_{r'} H(p(Θ | C^{r'}, i^{r'}, ...)):

- the first term is the entropy of the particles' assignment distribution: the weights ``ω'``
  summed over particles with the same history (``C_{1:n}, i_{1:n}`` and the new ``(C_a, i_a)``);
- the second is the expected entropy of Θ from the components' closed forms (Dirichlet for π,
  φ_l and the words' W_l; Normal-inverse-Wishart for (μ_k, Σ_k);
  :meth:`SpatialConceptModel.parameter_entropy`).

Options (defaults: Algorithm 3 as written):

- ``assignment``: ``"sample"`` draws one ``(C_a, i_a)`` per particle, as the filter does;
  ``"marginal"`` keeps every ``(l, k)`` with its probability (Rao-Blackwellised: the exact
  entropy of the weighted mixture); ``"exclude"`` sums the new assignment out and takes the
  entropy of the histories before it only.
- ``parameters``: include the expected entropy of Θ (``True``) or not.
- ``weighting``: the pseudo-observations of particle ``r`` count with ``ω_r`` (``"paper"``,
  ``Σ_r ω_r Σ_j``) or with ``q_r ∝ ω_r p(x_a | Z^r)`` (``"bayes"``: ``x_a`` is fixed, so the
  particles are first reweighted by it, as in the ``bayes`` IG form).
- ``mode``: ``"sample"`` (``J`` per particle, or ``per_candidate`` from the mixture) or
  ``"exact"``: the sampled modalities' finite support (one-word utterances: the vocabulary),
  each value weighted by ``Σ_r v_r p(S = v | x_a, Z^r)``: ``V`` updates per candidate instead
  of ``R J``.

The utility is ``J · (H_now − H̄_a)``, where ``H̄_a`` is the weighted mean of the posterior
entropies over the pseudo-observations (Algorithm 3's ``H_a`` divided by ``R J``): the argmax is
Algorithm 3's argmin, and the scale is that of :class:`InformationGain` (so ``η`` trades against
it the same way; ``normalise=True`` drops ``J``).

How it relates to Algorithm 2. With ``parameters=False, assignment="exclude",
weighting="bayes"`` the utility is exactly (in the exact mode; in expectation otherwise)
``J [IG_conditional under q + H(ω) − H(q)]``: Algorithm 2's mutual information plus the
entropy that ``x_a`` alone removes. Algorithm 3 as written adds two terms that Algorithm 2 does
not have: the entropy of the new assignment ``(C_a, i_a)`` (largest where the candidate could go
to any of several empty, label-symmetric slots) and the change in the *differential* entropy of
Θ, which with the paper's sparse priors (β = 0.01, γ/K = 0.01) swings by tens of nats with the
pseudo-word. On random small states the two rankings are then nearly uncorrelated (see
``docs/planners.md``).

Cost: every pseudo-observation is an ``R``-particle update, so ``A · P · R`` particle updates with
``P = R J`` pseudo-observations per candidate (``per_candidate``: ``P`` fixed; exact mode:
``P = V``): ``O(A P R (L + K) + A P U G)`` against Algorithm 2's ``O(A R J (U + L))``. Only the
slot that changes is re-evaluated (entropy change of one slot per component, over the ``U``
distinct slots) and ``k`` is marginalised given ``l`` in closed form, so one update costs
``O(L)`` per particle, not ``O(L K G)``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import Any, Literal

import torch
from torch import Tensor

from spcoae_torch.engine.model import SpatialConceptModel
from spcoae_torch.engine.particles import ParticleState
from spcoae_torch.planners.base import (
    MAX_ELEMENTS,
    Planner,
    Scores,
    ScoringInputs,
    check_num_pseudo,
    validate,
)
from spcoae_torch.planners.registry import option, register_planner
from spcoae_torch.planners.tables import PseudoObservationTables, softmax
from spcoae_torch.rng import categorical, categorical_cdf

Assignment = Literal["sample", "marginal", "exclude"]
Weighting = Literal["paper", "bayes"]


@dataclass(frozen=True)
class _Candidate:
    """Per-candidate tables, ``[R, M]`` and ``[R, M, O]`` (units, then the other index)."""

    logits: Tensor  # b [R, M]: log Σ_o q̃ without the sampled modalities
    cdf_other: Tensor  # cumulative p(o | m, x_a, Z^r) over o [R, M, O]
    other_entropy: Tensor  # H(o | m) [R, M]
    other_change: Tensor  # E_{o | m} ΔH(prior + given) [R, M]
    change: Tensor  # ΔH(prior + given) at (l, k), flattened [R, L K]


class EntropyPlanner(Planner):
    """Algorithm 3: utility ``J (H_now − expected posterior entropy)``, larger is better.

    Args:
        num_pseudo: ``J``, pseudo-observations per particle (``R J`` per candidate).
        per_candidate: draw this many pseudo-observations per candidate from the predictive
            mixture ``Σ_r v_r p(S | x_a, Z^r)`` instead of ``J`` per particle (cheaper, noisier).
        assignment: ``"sample"`` (the filter's update), ``"marginal"`` (Rao-Blackwellised) or
            ``"exclude"`` (the new assignment summed out).
        parameters: include the expected entropy of Θ (Appendix B.2).
        weighting: ``"paper"`` (``ω_r``) or ``"bayes"`` (``q_r ∝ ω_r p(x_a | Z^r)``).
        mode: ``"sample"`` or ``"exact"`` (sum over the finite support).
        normalise: drop the factor ``J``.
        max_support: the largest joint support enumerated in the exact mode.
        max_elements: bound on the elements of each intermediate tensor.
    """

    name = "entropy"

    def __init__(
        self,
        num_pseudo: int = 10,
        *,
        per_candidate: int | None = None,
        assignment: Assignment = "sample",
        parameters: bool = True,
        weighting: Weighting = "paper",
        mode: Literal["sample", "exact"] = "sample",
        normalise: bool = False,
        max_support: int = 4096,
        max_elements: int = MAX_ELEMENTS,
    ) -> None:
        check_num_pseudo(num_pseudo)
        if per_candidate is not None and (
            isinstance(per_candidate, bool)
            or not isinstance(per_candidate, int)
            or per_candidate < 1
        ):
            raise ValueError(f"per_candidate must be an int >= 1 or None, got {per_candidate!r}")
        if assignment not in ("sample", "marginal", "exclude"):
            raise ValueError(
                f"assignment must be 'sample', 'marginal' or 'exclude', got {assignment!r}"
            )
        if weighting not in ("paper", "bayes"):
            raise ValueError(f"weighting must be 'paper' or 'bayes', got {weighting!r}")
        if mode not in ("sample", "exact"):
            raise ValueError(f"mode must be 'sample' or 'exact', got {mode!r}")
        if not (isinstance(max_support, int) and max_support >= 1):
            raise ValueError(f"max_support must be an int >= 1, got {max_support!r}")
        if not (isinstance(max_elements, int) and max_elements >= 1):
            raise ValueError(f"max_elements must be an int >= 1, got {max_elements!r}")
        self.num_pseudo, self.per_candidate = num_pseudo, per_candidate
        self.assignment, self.parameters = assignment, bool(parameters)
        self.weighting, self.mode = weighting, mode
        self.normalise = bool(normalise)
        self.max_support, self.max_elements = max_support, max_elements

    def __repr__(self) -> str:
        return (
            f"EntropyPlanner(num_pseudo={self.num_pseudo}, per_candidate={self.per_candidate}, "
            f"assignment={self.assignment!r}, parameters={self.parameters}, "
            f"weighting={self.weighting!r}, mode={self.mode!r})"
        )

    def num_pseudo_observations(self, num_particles: int, support_size: int | None = None) -> int:
        """Pseudo-observations per candidate, each an update of all ``num_particles``
        (``support_size``: the ``V`` of the exact mode)."""
        if self.mode == "exact":
            if support_size is None:
                raise ValueError("the exact mode uses one pseudo-observation per support value")
            return support_size
        if self.per_candidate is not None:
            return self.per_candidate
        return num_particles * self.num_pseudo

    # -- the decision ----------------------------------------------------------------------------
    def evaluate(self, inputs: ScoringInputs) -> Scores:
        """``J (H_now − H̄_a)`` (or per pseudo-observation with ``normalise``) as both the
        utilities and the information gain (its entropy-difference form): ``[A]``."""
        d = inputs
        tables = PseudoObservationTables(d.model, d.state, list(d.candidates))
        context = _Context(d, tables, self.max_elements, self.parameters)
        generator = None
        if self.mode == "sample" or self.assignment == "sample":
            generator = d.require_generator(self.name)
        support = None
        if self.mode == "exact":
            support = tables.support(self.max_support)
            if support is None:
                names = [c.name for c in tables.sampled]
                raise ValueError(
                    f"exact mode needs a finite support of at most {self.max_support} values "
                    f"for the sampled modalities {names}"
                )
        J, R, A = self.num_pseudo, tables.R, d.num_candidates
        if support is not None:
            support_values, V = support
            support_lik = tables.unit_log_likelihood(support_values, V)[:, tables.unit_inverse]
            per_candidate, numel = V, 1
        else:
            assert generator is not None
            per_candidate = self.per_candidate if self.per_candidate is not None else R * J
            numel = tables.event_numel
        step = max(1, self.max_elements // max(R * tables.L * tables.K, per_candidate * numel))
        out = torch.empty(A, device=tables.device, dtype=tables.dtype)
        for a0 in range(0, A, step):
            a1 = min(A, a0 + step)
            A_c = a1 - a0
            cand = context.candidates(a0, a1)
            log_px = torch.logsumexp(cand.logits, -1)  # log p(x_a | Z^r): [A_c, R]
            if self.weighting == "bayes":
                particle_weights = softmax(context.log_w + log_px)
            else:
                particle_weights = d.weights.expand(A_c, R)
            if support is not None:  # every value v, weighted by Σ_r v_r p(v | x_a, Z^r)
                log_p = torch.logsumexp(cand.logits[:, None] + support_lik, -1)  # [A_c, V, R]
                weights = (particle_weights[:, None] * (log_p - log_px[:, None]).exp()).sum(-1)
                flat = {
                    name: v.expand(A_c, *v.shape).reshape(A_c * V, *v.shape[1:])
                    for name, v in support_values.items()
                }
            elif self.per_candidate is None:  # J per particle, weighted by v_r / J
                assert generator is not None
                values, _ = tables.sample(cand.logits, None, J, generator)  # [A_c, J, R, ..]
                weights = (particle_weights / J).unsqueeze(1).expand(A_c, J, R).reshape(A_c, -1)
                flat = {name: v.reshape(A_c * J * R, *v.shape[3:]) for name, v in values.items()}
            else:  # P from the mixture Σ_r v_r p(S | x_a, Z^r)
                assert generator is not None
                P = self.per_candidate
                rows = categorical(particle_weights.log(), generator, P)  # [A_c, P]
                chosen = cand.logits[torch.arange(A_c, device=rows.device)[:, None], rows]
                values, _ = tables.sample(chosen.reshape(1, A_c * P, -1), rows.reshape(-1), 1,
                                          generator)  # fmt: skip
                weights = torch.full((A_c, P), 1.0 / P, dtype=tables.dtype, device=tables.device)
                flat = {name: v.reshape(A_c * P, *v.shape[3:]) for name, v in values.items()}
            which = torch.arange(A_c, device=tables.device).repeat_interleave(per_candidate)
            after = context.entropy_after(cand, which, flat, self.assignment, generator)
            out[a0:a1] = context.entropy_now - (weights * after.reshape(A_c, -1)).sum(-1)
        out = out if self.normalise else out * J
        return Scores(out, out)  # the IG in its entropy-difference form

    def entropy_after(
        self,
        model: SpatialConceptModel,
        state: ParticleState,
        candidate: Mapping[str, Any],
        pseudo: Mapping[str, Tensor],
        *,
        weights: Tensor | None = None,
        generator: torch.Generator | None = None,
    ) -> Tensor:
        """``H(p(Z | X_n0, X_a))`` after each given pseudo-observation: ``[N]``.

        ``candidate`` holds one candidate (``[1, *event]`` per given modality) and ``pseudo``
        the sampled modalities' values ``[N, *event]``. For checks and diagnostics.
        """
        d = validate(model, state, candidate, weights, generator, None)
        if d.num_candidates != 1:
            raise ValueError(f"entropy_after takes one candidate, got {d.num_candidates}")
        tables = PseudoObservationTables(d.model, d.state, list(d.candidates))
        context = _Context(d, tables, self.max_elements, self.parameters)
        size = next(iter(pseudo.values())).shape[0] if pseudo else 1
        if self.assignment == "sample":
            d.require_generator("entropy_after with assignment='sample'")
        which = torch.zeros(size, dtype=torch.long, device=tables.device)
        return context.entropy_after(
            context.candidates(0, 1), which, dict(pseudo), self.assignment, d.generator
        )

    def current_entropy(
        self, model: SpatialConceptModel, state: ParticleState, weights: Tensor | None = None
    ) -> Tensor:
        """``H(p(Z | X_n0))`` of the particles now (0-dim)."""
        w = state.normalized_weights() if weights is None else weights / weights.sum()
        total = grouped_entropy(history_groups(state)[None], w[None])[0]
        if self.parameters:
            total = total + (w * model.parameter_entropy(state.n_ci, state.stats)).sum()
        return total


class _Context:
    """What one decision of :class:`EntropyPlanner` shares across candidates."""

    def __init__(
        self, d: ScoringInputs, tables: PseudoObservationTables, max_elements: int, parameters: bool
    ) -> None:
        self.d, self.tables, self.max_elements = d, tables, max_elements
        self.parameters = parameters
        state, model = d.state, d.model
        self.log_w = d.weights.log()
        self.groups = history_groups(state)  # [R]
        self.entropy_now = grouped_entropy(self.groups[None], d.weights[None])[0]
        if parameters:
            self.h_theta = model.parameter_entropy(state.n_ci, state.stats)  # [R]
            self.entropy_now = self.entropy_now + (d.weights * self.h_theta).sum()
            self.prior_change = prior_entropy_change(model, state.n_ci)  # [R, L, K]
        else:
            self.h_theta = torch.zeros_like(d.weights)
            self.prior_change = torch.zeros_like(state.n_ci)

    def candidates(self, a0: int, a1: int) -> _Candidate:
        """Tables of candidates ``a0:a1``, each field with a leading ``[A_c]``."""
        t, d = self.tables, self.d
        chunk = {name: x[a0:a1] for name, x in d.candidates.items()}
        on_c, on_i = t.given_terms(chunk)
        base = t.log_terms(on_c, on_i, a1 - a0)  # [A_c, R, L, K]
        change = self.prior_change.expand(a1 - a0, -1, -1, -1)
        for c in t.given if self.parameters else []:
            delta = t.entropy_change(c, chunk[c.name])[:, t.slots[c.name].inverse]  # [A_c, R, S]
            change = change + (delta.unsqueeze(-1) if c.attach == "C" else delta.unsqueeze(-2))
        split = t.units.split(base)  # [A_c, R, M, O]
        logits = torch.logsumexp(split, -1)
        p_other = (split - logits.unsqueeze(-1)).exp()
        other_entropy = -torch.special.xlogy(p_other, p_other).sum(-1)
        other_change = (p_other * t.units.split(change)).sum(-1)
        cdf_other = p_other.cumsum(-1)
        return _Candidate(logits, cdf_other, other_entropy, other_change, change.flatten(-2))

    def entropy_after(
        self,
        cand: _Candidate,
        which: Tensor,
        values: dict[str, Tensor],
        assignment: Assignment,
        generator: torch.Generator | None,
    ) -> Tensor:
        """Posterior entropy after each pseudo-observation ``values[name] [N, *event]`` taken
        at candidate ``which [N]`` (an index into ``cand``'s leading dim): ``[N]``."""
        t, R = self.tables, self.tables.R
        size = which.shape[0]
        width = max(R * max(t.M, t.units.O) * 4, t.U * max(1, _numel(values, size)))
        step = max(1, self.max_elements // width)
        rows = torch.arange(R, device=t.device)
        out = torch.empty(size, device=t.device, dtype=t.dtype)
        for n0 in range(0, size, step):
            n1 = min(size, n0 + step)
            at = which[n0:n1]
            part = {name: v[n0:n1] for name, v in values.items()}
            log_lik = t.unit_log_likelihood(part, n1 - n0)[:, t.unit_inverse]  # [N_c, R, M]
            if self.parameters:  # ΔH of the sampled modalities' slot: [N_c, R, M]
                delta = t.unit_sum(
                    {c.name: t.entropy_change(c, part[c.name]) for c in t.sampled}, n1 - n0
                )[:, t.unit_inverse]
            else:
                delta = torch.zeros_like(log_lik)
            logit = cand.logits[at] + log_lik  # log Σ_o q̃_{r'}(m, o): [N_c, R, M]
            peak = logit.amax(-1, keepdim=True)
            e = (logit - peak).exp_()
            total = e.sum(-1)
            log_z = total.log() + peak.squeeze(-1)  # log of the incremental weight
            w_new = softmax(self.log_w + log_z)  # ω' [N_c, R]
            if assignment in ("exclude", "marginal"):
                q = e / total.unsqueeze(-1)
                h_assign = grouped_entropy(self.groups.expand(n1 - n0, R), w_new)
                theta = self.h_theta + (q * (cand.other_change[at] + delta)).sum(-1)
                if assignment == "marginal":
                    h_q = -torch.special.xlogy(q, q).sum(-1)
                    h_q = h_q + (q * cand.other_entropy[at]).sum(-1)
                    h_assign = h_assign + (w_new * h_q).sum(-1)
            else:
                assert generator is not None
                m = categorical_cdf(e.cumsum_(-1), generator)  # (C_a, i_a) ~ q: [N_c, R]
                o = categorical_cdf(cand.cdf_other[at[:, None], rows, m], generator)
                lk = t.units.lk_index(m, o)
                keys = self.groups * (t.L * t.K) + lk
                h_assign = grouped_entropy(keys, w_new)
                theta = (
                    self.h_theta
                    + cand.change[at[:, None], rows, lk]
                    + delta.gather(-1, m.unsqueeze(-1)).squeeze(-1)
                )
            out[n0:n1] = h_assign + (w_new * theta).sum(-1)
        return out


def _numel(values: dict[str, Tensor], size: int) -> int:
    return sum(v[0].numel() for v in values.values()) if size and values else 1


def history_groups(state: ParticleState) -> Tensor:
    """``[R]`` ids of the distinct histories ``(C_1:n, i_1:n)`` of the particles."""
    R = state.num_particles
    if state.num_observations == 0:
        return torch.zeros(R, dtype=torch.long, device=state.n_ci.device)
    history = torch.cat([state.concepts, state.positions], dim=1)
    return torch.unique(history, dim=0, return_inverse=True)[1]


def grouped_entropy(keys: Tensor, weights: Tensor) -> Tensor:
    """``−Σ_g W_g log W_g`` with ``W_g`` the sum of ``weights [N, R]`` over equal ``keys``."""
    sorted_keys, order = keys.sort(-1)
    w = weights.gather(-1, order)
    new = torch.ones_like(sorted_keys, dtype=torch.bool)
    new[:, 1:] = sorted_keys[:, 1:] != sorted_keys[:, :-1]
    segment = new.long().cumsum(-1) - 1
    total = torch.zeros_like(w).scatter_add_(-1, segment, w)
    return -torch.special.xlogy(total, total).sum(-1)


def prior_entropy_change(model: SpatialConceptModel, n_ci: Tensor) -> Tensor:
    """``H[π, φ | t + e_lk] − H[π, φ | t]`` for every ``(l, k)``: ``[R, L, K]``.

    Evaluated on the distinct count tables only (``Û (L K)²`` Dirichlet entropies).
    """
    R, L, K = n_ci.shape
    unique, inverse = torch.unique(n_ci.reshape(R, L * K), dim=0, return_inverse=True)
    eye = torch.eye(L * K, device=n_ci.device, dtype=n_ci.dtype)
    after = model.prior.entropy((unique[:, None, :] + eye).reshape(-1, L * K, L, K))
    before = model.prior.entropy(unique.reshape(-1, L, K))
    return (after - before.unsqueeze(-1))[inverse].reshape(R, L, K)


@dataclass(frozen=True)
class EntropyOptions:
    """The options of Algorithm 3 (``entropy``; ``entropy-cost`` adds ``eta``)."""

    num_pseudo: int = option(10, "pseudo-observations J per particle", flag="pseudo", spec="J")
    per_candidate: int | None = option(
        None,
        "draw this many pseudo-observations per candidate from the mixture instead",
        spec="per_candidate",
        cli=False,
    )
    assignment: str = option(
        "sample",
        "the new assignment: sampled (the filter's update), marginal or excluded",
        spec="assignment",
        choices=("sample", "marginal", "exclude"),
        cli=False,
    )
    parameters: bool = option(
        True, "include the expected entropy of Θ (Appendix B.2)", spec="parameters", cli=False
    )
    weighting: str = option(
        "paper",
        "particle weights ω (paper) or q ∝ ω p(x_a | Z)",
        choices=("paper", "bayes"),
        spec="weighting",
        cli=False,
    )
    mode: str = option(
        "sample",
        "sample or exact (a sum over the finite support)",
        spec="mode",
        choices=("sample", "exact"),
        cli=False,
    )
    normalise: bool = option(False, "drop the factor J", spec="normalise", cli=False)

    def __post_init__(self) -> None:
        check_num_pseudo(self.num_pseudo)


@register_planner(
    "entropy",
    options=EntropyOptions,
    label="Algorithm 3",
    summary="Algorithm 3: the expected posterior entropy (Appendix B.2)",
    order=2,
)
def _entropy(options: EntropyOptions) -> EntropyPlanner:
    return EntropyPlanner(**asdict(options))
