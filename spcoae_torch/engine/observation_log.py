"""The encoded observations of a sequence, shared by every particle or chain.

The paper's filter never looks back at an observation once learned: its statistics hold all it
needs. A sampler that moves past assignments (the batch posterior, :mod:`.gibbs`; the filter's
rejuvenation, :mod:`.rejuvenation`) must take an observation out of its slot again
(:meth:`~spcoae_torch.models.base.Component.remove`), so it needs the observation's encoded
value. The values are the same for every particle, so they are kept once, not per particle.

An observation may lack a modality (it was not observed): it is then absent from its entry, and
:meth:`ObservationLog.stacked` marks it ``present = False``. An event that grows with the data
(a bag of words over a growing vocabulary) is stored as it was encoded; stacking pads it with
zeros at the end of every event dim (for a bag: the words that were not known yet, count 0),
which is what the components do themselves when a value is older than their statistics.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import torch
from torch import Tensor

Encoded = dict[str, Tensor]


class ObservationLog:
    """The encoded values of observations ``0 .. N-1``, one :data:`Encoded` dict each.

    Args:
        entries: the encoded observations, in order (each ``{name: x [*event]}``).
    """

    def __init__(self, entries: Iterable[Mapping[str, Tensor]] = ()) -> None:
        self.entries: list[Encoded] = [dict(e) for e in entries]
        self._stacked: tuple[dict[str, Tensor], dict[str, Tensor]] | None = None

    def __len__(self) -> int:
        return len(self.entries)

    def append(self, encoded: Mapping[str, Tensor]) -> None:
        """Add the next observation's encoded values ``{name: x [*event]}``."""
        self.entries.append(dict(encoded))
        self._stacked = None

    def truncate(self, n: int) -> None:
        """Keep the first ``n`` observations (a failed update's rollback)."""
        del self.entries[n:]
        self._stacked = None

    def at(self, n: int, *, batched: bool = True) -> Encoded:
        """Observation ``n``'s values, ``[1, *event]`` (broadcast over particles) or
        ``[*event]`` with ``batched=False``; the modalities it lacks are left out."""
        entry = self.entries[n]
        return {name: x.unsqueeze(0) for name, x in entry.items()} if batched else dict(entry)

    def names(self) -> list[str]:
        """Every modality observed at least once, in the order first seen."""
        seen: dict[str, None] = {}
        for entry in self.entries:
            seen.update(dict.fromkeys(entry))
        return list(seen)

    def stacked(self) -> tuple[dict[str, Tensor], dict[str, Tensor]]:
        """``(values, present)``: per modality ``values [N, *event]`` (zero-padded to the
        largest event, zeros where absent) and ``present [N]`` bool. Cached until the next
        :meth:`append`."""
        if self._stacked is None:
            values: dict[str, Tensor] = {}
            present: dict[str, Tensor] = {}
            for name in self.names():
                rows = [e.get(name) for e in self.entries]
                known = [x for x in rows if x is not None]
                like = known[0]
                shape = [max(x.shape[d] for x in known) for d in range(like.dim())]
                out = like.new_zeros(len(rows), *shape)
                for n, x in enumerate(rows):
                    if x is not None:
                        out[(n, *(slice(0, s) for s in x.shape))] = x
                values[name] = out
                present[name] = torch.tensor(
                    [x is not None for x in rows], dtype=torch.bool, device=like.device
                )
            self._stacked = (values, present)
        return self._stacked

    # -- checkpoints ---------------------------------------------------------------------------
    def tensors(self) -> dict[str, Any]:
        """Plain tensors for a checkpoint: ``values.NAME``, ``present.NAME`` and the number of
        observations (a log with no entry is ``{"count": 0}``)."""
        values, present = self.stacked()
        flat: dict[str, Any] = {"count": len(self)}
        for name in values:
            flat[f"values.{name}"] = values[name].clone()
            flat[f"present.{name}"] = present[name].clone()
        return flat

    @classmethod
    def from_tensors(
        cls,
        flat: Mapping[str, Any],
        *,
        device: torch.device | None = None,
        dtype: torch.dtype | None = None,
    ) -> ObservationLog:
        """The inverse of :meth:`tensors` (padded values stay padded: the components read a
        zero-padded value as the original one)."""
        count = int(flat["count"])
        entries: list[Encoded] = [{} for _ in range(count)]
        for key, values in flat.items():
            if not key.startswith("values."):
                continue
            name = key.split(".", 1)[1]
            present = flat[f"present.{name}"]
            values = values.to(device=device, dtype=dtype if values.is_floating_point() else None)
            for n in range(count):
                if bool(present[n]):
                    entries[n][name] = values[n]
        return cls(entries)


def encode_observations(
    model: Any,
    observations: Sequence[Mapping[str, Any]],
    *,
    device: torch.device | str = "cpu",
    dtype: torch.dtype = torch.float64,
) -> ObservationLog:
    """Validate and encode every observation with ``model``
    (:meth:`~spcoae_torch.engine.model.SpatialConceptModel.encode`, which grows the
    vocabulary), in order."""
    device = torch.device(device)
    return ObservationLog(model.encode(o, device=device, dtype=dtype) for o in observations)
