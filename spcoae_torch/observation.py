"""One multimodal observation, as the teacher gives it and the filter takes it."""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from typing import Any


class Observation(Mapping[str, Any]):
    """A mapping from modality name to the raw value observed at one place.

    The names are those of the model's components, e.g. ``Observation(position=[1.2, -0.4],
    words=["kitchen"])`` for the default model. The engine never looks inside: each component
    validates and encodes its own value. An observation may lack a modality that the model has
    (it is then not observed), but may not carry one that the model does not know.
    """

    def __init__(self, values: Mapping[str, Any] | None = None, /, **named: Any) -> None:
        self._values: dict[str, Any] = {**(values or {}), **named}

    def __getitem__(self, name: str) -> Any:
        return self._values[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._values)

    def __len__(self) -> int:
        return len(self._values)

    def __repr__(self) -> str:
        inner = ", ".join(f"{name}={value!r}" for name, value in self._values.items())
        return f"Observation({inner})"
