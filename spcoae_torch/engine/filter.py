"""The Rao-Blackwellized particle filter of the paper's online learning (Algorithm 1).

One :meth:`ParticleFilter.update` per observation, for all particles at once:

1. sampling: (C_n, i_n) ~ q_n(l, k) ∝ q̃(l, k), the terms of Eq. (qn) (Appendix A.3);
2. importance: ω_n = ω_{n-1} · Σ_{l,k} q̃(l, k), Eq. (weight) with Eq. (weight_sum_ci);
3. resampling by a named scheme, every step (the paper) or when the effective sample size
   drops below ``ess_threshold · R`` (then weights are kept and used downstream);
4. optionally (``rejuvenate > 0``, not in the paper), resample-move rejuvenation: Gibbs moves
   of past assignments that leave the target invariant (:mod:`.rejuvenation`), so the weights
   and the log evidence are unchanged; the particles then keep their own histories.

The parameters Θ are integrated out; their posterior means per particle come from
:meth:`ParticleFilter.posterior_means` (Appendix A.4). The running log evidence is the
standard SMC estimate log Ẑ_n = log Ẑ_{n-1} + log Σ_r W̄_{n-1}^r Σ_{l,k} q̃^r(l, k).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import torch
from torch import Tensor

from spcoae_torch.engine.model import Encoded, SpatialConceptModel
from spcoae_torch.engine.observation_log import ObservationLog
from spcoae_torch.engine.particles import (
    History,
    Lineages,
    ParticleState,
    effective_sample_size,
    stats_rows,
)
from spcoae_torch.engine.rejuvenation import (
    DEFAULT_EVERY,
    DEFAULT_SPLIT_MERGE,
    DEFAULT_WINDOW,
    Rejuvenation,
    rejuvenate,
)
from spcoae_torch.engine.resampling import get_resampler
from spcoae_torch.models.base import Component


class ZeroWeightError(ValueError, FloatingPointError):
    """An observation that every particle gives probability zero (a ``ValueError``, as bad
    input is, and a ``FloatingPointError``, as the underflow it is)."""


def _summary(observation: Mapping[str, Any], width: int = 200) -> str:
    """The observation as a short string for an error message."""
    text = ", ".join(f"{name}={value!r}" for name, value in observation.items())
    return text if len(text) <= width else text[: width - 3] + "..."


@dataclass(frozen=True)
class StepResult:
    """What one update did: ``log_increment`` of the evidence, ESS before resampling, and
    whether it resampled and rejuvenated."""

    log_increment: float
    ess: float
    resampled: bool
    rejuvenated: bool = False


def advance(
    model: SpatialConceptModel,
    state: ParticleState,
    batched: Encoded,
    concept: Tensor,
    position: Tensor,
    log_increment: Tensor,
    ancestors: Tensor | None,
) -> ParticleState:
    """Steps 2-3 once every particle has drawn ``(C_n, i_n) = (concept, position) [R]`` with
    log incremental weight ``log_increment [R]`` (``batched``: the encoded observation with a
    leading 1, read by all particles): the state with the observation added to each
    particle's statistics, reweighted, and resampled to ``ancestors [R]`` (``None``: kept,
    with its weights).

    The statistics are updated once per lineage of the new state (:class:`Lineages`): a
    lineage's children that drew one cell are equal, so the update of one of them, read by
    the rest, is the same floats as updating every particle and selecting the ancestors'.
    """
    lineages = Lineages.after_step(
        state.lineages, concept * model.K + position, model.L * model.K, ancestors
    )
    parents = lineages.first if ancestors is None else ancestors.index_select(0, lineages.first)
    n_ci, stats = model.assign(
        state.n_ci.index_select(0, parents),
        stats_rows(state.stats, parents),
        batched,
        concept.index_select(0, parents),
        position.index_select(0, parents),
    )
    prior_weights = torch.log_softmax(state.log_weights, dim=0)
    log_weights = state.log_weights + log_increment
    genealogy, history = state.genealogy, state.history
    if history is None:
        genealogy = genealogy.append(concept, position)
        if ancestors is not None:
            genealogy = genealogy.resampled(ancestors)
    else:  # a row per new lineage, from the particle it descends from
        history = history.extended(concept, position, parents, lineages.inverse)
    if ancestors is not None:
        log_weights = torch.zeros_like(log_weights)
    new_state = ParticleState(
        n_ci=n_ci.index_select(0, lineages.inverse),
        stats=stats_rows(stats, lineages.inverse),
        log_weights=log_weights,
        log_evidence=state.log_evidence + torch.logsumexp(prior_weights + log_increment, 0),
        genealogy=genealogy,
        history=history,
    )
    return replace(new_state, lineage_record=lineages.describing(new_state))


class ParticleFilter:
    """Online learning of spatial concepts with ``R`` particles.

    Args:
        model: the composed model (components and the prior over (C, i)).
        num_particles: R (1000 in the paper).
        resampling: a name from :data:`~spcoae_torch.engine.resampling.RESAMPLERS`.
        ess_threshold: ``None`` resamples every step (the paper); a fraction in (0, 1]
            resamples only when ESS < ``ess_threshold · R``.
        device, dtype: where the particles live (float64 on the CPU by default).
        seed: seeds the filter's own ``torch.Generator``.
        rejuvenate: Gibbs sweeps of resample-move rejuvenation after the resampling of every
            ``rejuvenate_every``-th step, over ``rejuvenate_window`` past observations, then
            ``rejuvenate_split_merge`` split-merge proposals over the whole history
            (:mod:`~spcoae_torch.engine.rejuvenation`); 0 (default) is the paper's filter,
            which draws exactly the same random numbers as before rejuvenation existed.
    """

    def __init__(
        self,
        model: SpatialConceptModel,
        num_particles: int = 1000,
        *,
        resampling: str = "multinomial",
        ess_threshold: float | None = None,
        device: torch.device | str | None = None,
        dtype: torch.dtype = torch.float64,
        seed: int = 0,
        rejuvenate: int = 0,
        rejuvenate_window: int = DEFAULT_WINDOW,
        rejuvenate_every: int = DEFAULT_EVERY,
        rejuvenate_split_merge: int = DEFAULT_SPLIT_MERGE,
    ) -> None:
        if not isinstance(num_particles, int) or num_particles < 1:
            raise ValueError(f"num_particles must be a positive int, got {num_particles!r}")
        if ess_threshold is not None and not 0 < ess_threshold <= 1:
            raise ValueError(f"ess_threshold must be in (0, 1] or None, got {ess_threshold}")
        self.model = model
        self.resampling = resampling
        self._resample = get_resampler(resampling)
        self.ess_threshold = ess_threshold
        if isinstance(seed, bool) or not isinstance(seed, int | np.integer):
            raise ValueError(f"seed must be an int, got {seed!r}")
        try:
            self.device = torch.device(device) if device is not None else torch.device("cpu")
        except (RuntimeError, TypeError) as error:
            raise ValueError(f"device must be a torch device (cpu, cuda, ...): {error}") from None
        self.dtype = dtype
        self.generator = torch.Generator(device=self.device)
        self.generator.manual_seed(int(seed))
        self.rejuvenation = Rejuvenation(
            rejuvenate, rejuvenate_window, rejuvenate_every, rejuvenate_split_merge
        )
        state = model.init_state(num_particles, device=self.device, dtype=dtype)
        single = Lineages.single(num_particles, self.device)  # every particle empty: one lineage
        self.state = replace(state, lineage_record=single.describing(state))
        self.observation_log: ObservationLog | None = None
        if self.rejuvenation.active:
            for c in model.components:
                if type(c).remove is Component.remove:
                    raise ValueError(
                        f"rejuvenation needs the downdate of every component; {c.name!r} "
                        f"({type(c).__name__}) has no remove()"
                    )
            self.state = replace(self.state, history=History.empty(num_particles, self.device))
            self.observation_log = ObservationLog()

    @property
    def num_particles(self) -> int:
        return self.state.num_particles

    @property
    def num_observations(self) -> int:
        return self.state.num_observations

    @property
    def log_evidence(self) -> float:
        """The running estimate of log p(X_1:N) of all data seen."""
        return float(self.state.log_evidence)

    def weights(self) -> Tensor:
        """Normalised particle weights ``[R]`` (uniform right after resampling)."""
        return self.state.normalized_weights()

    def effective_sample_size(self) -> float:
        return float(self.state.effective_sample_size())

    def encode(self, observation: Mapping[str, Any]) -> Encoded:
        """Validate and encode an observation (raises ``ValueError``, state unchanged)."""
        return self.model.encode(observation, device=self.device, dtype=self.dtype)

    @torch.inference_mode()
    def update(self, observation: Mapping[str, Any]) -> StepResult:
        """Learn one observation (Algorithm 1). Bad input raises ``ValueError`` and changes
        nothing: neither the particles nor a vocabulary nor the generator (an observation that
        no particle can explain, e.g. a position far off every map, has grown the vocabulary
        and drawn from the generator before its weights are known: both are put back).

        Runs under ``torch.inference_mode`` (no autograd bookkeeping: 1.09-1.14x faster at
        R = 1000 in alternating runs, the same floats): the new state's tensors are inference
        tensors, which refuse in-place torch operations outside inference mode (the state is
        immutable anyway; the checkpoint's copies, :meth:`state_dict`, are ordinary tensors)."""
        if isinstance(observation, Mapping) and not observation:  # the prior alone: no step
            raise ValueError(
                f"an observation holds at least one of the modalities {self.model.names}, got "
                f"{observation!r}"
            )
        particles, model_state = self.state, self.model.state_dict()  # the state is immutable
        generator_state = self.generator.get_state()
        logged = 0 if self.observation_log is None else len(self.observation_log)
        try:
            return self._learn(observation)
        except BaseException:
            self.state = particles
            self.model.load_state_dict(model_state)
            self.generator.set_state(generator_state)
            if self.observation_log is not None:
                self.observation_log.truncate(logged)
            raise

    def _learn(self, observation: Mapping[str, Any]) -> StepResult:
        """:meth:`update` itself; on an error the caller rolls back."""
        encoded = self.encode(observation)
        before = self.state.log_evidence
        batched = {name: x.unsqueeze(0) for name, x in encoded.items()}  # [1, *event]: all
        concept, position, log_increment = self.model.sample_assignment(
            self.state.n_ci, self.state.stats, batched, self.generator, lineages=self.state.lineages
        )
        log_weights = self.state.log_weights + log_increment
        if not torch.isfinite(log_weights).any():
            raise ZeroWeightError(
                "every particle gives this observation zero probability (its values are too far "
                f"from anything the model can explain): {_summary(observation)}"
            )
        weights = torch.softmax(log_weights, dim=0)
        ess = float(effective_sample_size(weights))
        resample = self.ess_threshold is None or ess < self.ess_threshold * self.num_particles
        ancestors = None
        if resample:
            ancestors = self._resample(weights, self.generator, self.num_particles)
        state = advance(
            self.model, self.state, batched, concept, position, log_increment, ancestors
        )
        rejuvenated = False
        if self.observation_log is not None:
            self.observation_log.append(encoded)
            if self.rejuvenation.due(state.num_observations):
                state = rejuvenate(
                    self.model,
                    state,
                    self.observation_log,
                    self.generator,
                    sweeps=self.rejuvenation.sweeps,
                    window=self.rejuvenation.window,
                    split_merge=self.rejuvenation.split_merge,
                    first_kind=state.num_observations // self.rejuvenation.every,
                )
                rejuvenated = True
        self.state = state
        for c in self.model.components:
            if c.name in encoded:
                c.observed(encoded[c.name])
        return StepResult(
            log_increment=float(self.state.log_evidence - before),
            ess=ess,
            resampled=resample,
            rejuvenated=rejuvenated,
        )

    def _check_loaded(
        self, loaded: ParticleState, num_particles: int, model_state: Mapping[str, Any]
    ) -> None:
        """Raise ``ValueError`` naming the first tensor of a loaded state that does not fit
        the model with the checkpoint's non-particle state ``model_state`` (its vocabulary):
        counts ``[R, L, K]`` of whole numbers >= 0, log weights ``[R]`` and a log evidence
        that are not NaN, each component's statistics with the keys, dimensions and ``[R,
        S]`` sizes of its empty ones and trailing sizes no larger (a bag of words' counts
        may hold fewer words than its vocabulary: they are padded when read)."""
        R, L, K = num_particles, self.model.L, self.model.K
        n_ci = loaded.n_ci
        if tuple(n_ci.shape) != (R, L, K):
            raise ValueError(f"checkpoint's n_ci is {tuple(n_ci.shape)}, expected {(R, L, K)}")
        if not bool(((n_ci >= 0) & (n_ci == n_ci.round())).all()):
            raise ValueError("checkpoint's n_ci holds counts that are not whole numbers >= 0")
        weights = loaded.log_weights
        if tuple(weights.shape) != (R,) or weights.isnan().any() or not weights.isfinite().any():
            raise ValueError(f"checkpoint's log_weights must be [{R}], not NaN, not all -inf")
        if not bool(loaded.log_evidence.isfinite()):
            raise ValueError("checkpoint's log_evidence is not finite")
        current = self.model.state_dict()
        self.model.load_state_dict(model_state)
        try:  # the shapes only: no memory
            empty = self.model.init_state(R, device=torch.device("meta"), dtype=self.dtype).stats
        finally:
            self.model.load_state_dict(current)
        for name, stats in empty.items():
            got = loaded.stats.get(name, {})
            if sorted(got) != sorted(stats):
                expected = sorted(stats)
                raise ValueError(
                    f"checkpoint's statistics of {name!r} are {sorted(got)}, expected {expected}"
                )
            for key, t in stats.items():
                shape, full = tuple(got[key].shape), tuple(t.shape)
                if (
                    len(shape) != len(full)
                    or shape[:2] != full[:2]
                    or any(a > b for a, b in zip(shape[2:], full[2:], strict=True))
                ):
                    raise ValueError(
                        f"checkpoint's {name}.{key} is {shape}, expected {tuple(t.shape)}"
                    )

    # -- what was learned ----------------------------------------------------------------------
    def posterior_means(self) -> dict[str, Tensor]:
        """Θ per particle: ``pi [R, L]``, ``phi [R, L, K]`` and the components' means."""
        return self.model.posterior_means(self.state)

    def occupied(self) -> dict[str, Tensor]:
        """Number of concepts and of position distributions in use per particle ``[R]``."""
        n_ci = self.state.n_ci
        return {
            "concepts": (n_ci.sum(-1) > 0).sum(-1),
            "positions": (n_ci.sum(-2) > 0).sum(-1),
        }

    def best_particle(self) -> int:
        """Index of the particle with the largest weight (the first on ties)."""
        return int(torch.argmax(self.state.log_weights))

    # -- checkpoints ---------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        """Everything needed to resume exactly: tensors, RNG state, non-particle state."""
        out = {
            "tensors": {k: t.clone() for k, t in self.state.tensors().items()},
            "generator": self.generator.get_state(),
            "model": self.model.state_dict(),
            "config": {
                "num_particles": self.num_particles,
                "resampling": self.resampling,
                "ess_threshold": self.ess_threshold,
                "L": self.model.L,
                "K": self.model.K,
                "components": self.model.names,
            },
        }
        if self.observation_log is not None:  # the paper's filter's checkpoint is unchanged
            out["config"]["rejuvenate"] = self.rejuvenation.sweeps
            out["config"]["rejuvenate_window"] = self.rejuvenation.window
            out["config"]["rejuvenate_every"] = self.rejuvenation.every
            out["config"]["rejuvenate_split_merge"] = self.rejuvenation.split_merge
            out["observations"] = self.observation_log.tensors()
        return out

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore :meth:`state_dict` output; refuses one made for another configuration."""
        try:
            config = state["config"]
            expected = {"L": self.model.L, "K": self.model.K, "components": self.model.names}
            for key, value in expected.items():
                if config[key] != value:
                    raise ValueError(f"checkpoint has {key}={config[key]!r}, model has {value!r}")
            tensors = {
                k: t.to(self.device, self.dtype if t.is_floating_point() else t.dtype)
                for k, t in state["tensors"].items()
            }
            particle_state = ParticleState.from_tensors(tensors)
            self._check_loaded(particle_state, int(config["num_particles"]), state["model"])
            generator_state = state["generator"]
            rejuvenation = Rejuvenation(
                int(config.get("rejuvenate", 0)),
                int(config.get("rejuvenate_window", DEFAULT_WINDOW)),
                int(config.get("rejuvenate_every", DEFAULT_EVERY)),
                int(config.get("rejuvenate_split_merge", DEFAULT_SPLIT_MERGE)),
            )
            log = None
            if rejuvenation.active:
                log = ObservationLog.from_tensors(
                    state["observations"], device=self.device, dtype=self.dtype
                )
                if particle_state.history is None or len(log) != particle_state.num_observations:
                    raise ValueError(
                        "a rejuvenating filter's checkpoint needs its histories and observations"
                    )
        except (KeyError, TypeError, AttributeError) as error:
            raise ValueError(f"not a particle-filter checkpoint: missing {error}") from error
        self.model.load_state_dict(state["model"])
        self.state = particle_state
        self.generator.set_state(generator_state)
        self.resampling = config["resampling"]
        self._resample = get_resampler(self.resampling)
        self.ess_threshold = config["ess_threshold"]
        self.rejuvenation = rejuvenation
        self.observation_log = log
