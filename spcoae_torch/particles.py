"""The particle state: every tensor's first dimension is the particle (``R``)."""

from __future__ import annotations

from dataclasses import dataclass, field

import torch
from torch import Tensor

from models.base import Stats


@dataclass
class ParticleState:
    """All particles at once.

    Attributes:
        n_ci: ``[R, L, K]`` how many observations each particle put in concept l and
            position distribution k (``t_lk``; ``t_l`` and ``t`` are its sums).
        stats: per component name, its sufficient statistics ``[R, S, ...]``.
        log_weights: ``[R]`` unnormalised log importance weights (0 after resampling).
        concepts: ``[R, N]`` the concept C_n each particle gave each observation so far.
        positions: ``[R, N]`` the position distribution i_n of each observation.
        log_evidence: running estimate of log p(X_1:N) (a 0-dim tensor).
    """

    n_ci: Tensor
    stats: dict[str, Stats]
    log_weights: Tensor
    concepts: Tensor
    positions: Tensor
    log_evidence: Tensor = field(default_factory=lambda: torch.zeros((), dtype=torch.float64))

    @property
    def num_particles(self) -> int:
        return self.n_ci.shape[0]

    @property
    def num_observations(self) -> int:
        return self.concepts.shape[1]

    def select(self, ancestors: Tensor) -> ParticleState:
        """The state of particles ``ancestors [R']`` (resampling): ``t[ancestors]`` on all."""
        return ParticleState(
            n_ci=self.n_ci[ancestors],
            stats={
                name: {key: t[ancestors] for key, t in stats.items()}
                for name, stats in self.stats.items()
            },
            log_weights=self.log_weights[ancestors],
            concepts=self.concepts[ancestors],
            positions=self.positions[ancestors],
            log_evidence=self.log_evidence,
        )

    def normalized_weights(self) -> Tensor:
        """``[R]`` weights summing to one."""
        return torch.softmax(self.log_weights, dim=0)

    def effective_sample_size(self) -> Tensor:
        """``1 / Σ w_r²`` of the normalised weights (0-dim)."""
        w = self.normalized_weights()
        return 1.0 / (w * w).sum()

    def tensors(self) -> dict[str, Tensor]:
        """Every tensor by a flat name (for checkpoints)."""
        flat = {
            "n_ci": self.n_ci,
            "log_weights": self.log_weights,
            "concepts": self.concepts,
            "positions": self.positions,
            "log_evidence": self.log_evidence,
        }
        for name, stats in self.stats.items():
            for key, t in stats.items():
                flat[f"stats.{name}.{key}"] = t
        return flat

    @classmethod
    def from_tensors(cls, flat: dict[str, Tensor]) -> ParticleState:
        """Inverse of :meth:`tensors`."""
        stats: dict[str, Stats] = {}
        for key, t in flat.items():
            if key.startswith("stats."):
                _, name, stat = key.split(".", 2)
                stats.setdefault(name, {})[stat] = t
        return cls(
            n_ci=flat["n_ci"],
            stats=stats,
            log_weights=flat["log_weights"],
            concepts=flat["concepts"],
            positions=flat["positions"],
            log_evidence=flat["log_evidence"],
        )
