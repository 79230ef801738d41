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
- ``sample(stats, slot, generator)``: ``slot [*B, R]`` -> ``x [*B, R, *event]``;
- ``entropy(stats)``: ``[..., R, S]``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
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

    @abstractmethod
    def posterior_mean(self, stats: Stats) -> dict[str, Tensor]:
        """Posterior means of this modality's parameters per particle and slot."""

    @abstractmethod
    def sample(self, stats: Stats, slot: Tensor, generator: torch.Generator) -> Tensor:
        """Pseudo-observations from the posterior predictive of ``slot [*B, R]``."""

    @abstractmethod
    def entropy(self, stats: Stats) -> Tensor:
        """Entropy of the posterior of this modality's parameters per slot: ``[..., R, S]``."""

    def enumerate_support(self, *, device: torch.device, dtype: torch.dtype) -> Tensor | None:
        """Every pseudo-observation :meth:`sample` can return, ``[V, *event]``, or ``None``."""
        return None

    # -- non-particle state -------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        """Non-particle state (e.g. a vocabulary) needed to resume a run."""
        return {}

    def load_state_dict(self, state: dict[str, Any]) -> None:  # noqa: B027 - nothing by default
        """Restore what :meth:`state_dict` returned."""


def one_hot_slots(slot: Tensor, num_slots: int, dtype: torch.dtype) -> Tensor:
    """``slot [*B, R]`` (long) -> one-hot ``[*B, R, S]`` in ``dtype``."""
    return torch.nn.functional.one_hot(slot, num_slots).to(dtype)
