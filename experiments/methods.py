"""Methods of the experiment runners: a planner name, an optional IG form and overrides.

A method is written ``PLANNER[:FORM][@KEY=VALUE]...``:

- ``PLANNER``: any name of :data:`planners.registry.PLANNERS` (``ig``, ``ig-cost``, ``entropy``
  (Algorithm 3), ``entropy-cost``, ``random``, ``nearest``, ``ig-min``);
- ``FORM``: the IG estimator, ``paper`` (the default, left out of the canonical name),
  ``conditional`` or ``bayes``; only for planners that take one (``ig``, ``ig-cost``,
  ``ig-min``);
- ``@R=N``: particles R of this method's runs (e.g. ``entropy@R=100`` for Algorithm 3, whose
  cost grows with R²), ``@J=N``: pseudo-observations J, ``@eta=X``: the travel-cost weight
  (``-cost`` planners only).

Examples: ``ig``, ``ig-cost:bayes``, ``ig:conditional@R=100``, ``entropy-cost@R=100@J=5``.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from planners.registry import PLANNERS, planner_options
from spcoae_torch.errors import UserError

#: The IG estimators of :class:`planners.information_gain.InformationGain`.
FORMS = ("paper", "conditional", "bayes")
#: The paper's comparison methods (A)-(E), in the paper's order.
PAPER_METHODS = ("ig", "ig-cost", "random", "nearest", "ig-min")
#: Display names: the paper's names for (A)-(E), then Algorithm 3's.
LABELS = {
    "ig": "SpCoAE",
    "ig-cost": "SpCoAE with travel cost",
    "random": "Random",
    "nearest": "Travel cost",
    "ig-min": "IG min",
    "entropy": "Algorithm 3",
    "entropy-cost": "Algorithm 3 with travel cost",
}
_KEYS = {"R": "particles", "J": "pseudo", "eta": "eta"}


@dataclass(frozen=True)
class Method:
    """One method of a comparison: a planner with its IG form and per-method overrides."""

    planner: str
    form: str | None = None  # None: the planner's default (``paper``) or none at all
    particles: int | None = None
    pseudo: int | None = None
    eta: float | None = None

    @property
    def name(self) -> str:
        """The canonical spec, e.g. ``ig-cost:bayes@R=100`` (``:paper`` left out)."""
        text = self.planner + (f":{self.form}" if self.form else "")
        for key, field in _KEYS.items():
            value = getattr(self, field)
            if value is not None:
                text += f"@{key}={value:g}" if isinstance(value, float) else f"@{key}={value}"
        return text

    @property
    def folder(self) -> str:
        """A file-system-safe name for the runs' folder, e.g. ``ig-cost_bayes_R100``."""
        return self.name.replace(":", "_").replace("@", "_").replace("=", "")

    @property
    def label(self) -> str:
        """The name in tables and legends: the paper's for (A)-(E), then the form and options."""
        text = LABELS.get(self.planner, self.planner)
        extras = [self.form] if self.form else []
        extras += [
            f"{key}={getattr(self, field):g}"
            for key, field in _KEYS.items()
            if getattr(self, field) is not None
        ]
        return f"{text} ({', '.join(extras)})" if extras else text

    def overrides(self) -> dict[str, Any]:
        """The :func:`spcoae_torch.session.configure` options this method sets."""
        options: dict[str, Any] = {"planner": self.planner, "ig_form": self.form or "paper"}
        for field in _KEYS.values():
            if getattr(self, field) is not None:
                options[field] = getattr(self, field)
        return options


def parse_method(text: str) -> Method:
    """A :class:`Method` from ``PLANNER[:FORM][@KEY=VALUE]...``; :class:`UserError` if bad."""
    head, *options = text.strip().split("@")
    planner, _, form = head.partition(":")
    if planner not in PLANNERS:
        raise UserError(f"method {text!r}: unknown planner {planner!r}; choose one of {PLANNERS}")
    accepted = planner_options(planner)
    if form:
        if form not in FORMS:
            raise UserError(f"method {text!r}: the IG form must be one of {FORMS}, not {form!r}")
        if "form" not in accepted:
            raise UserError(f"method {text!r}: planner {planner!r} takes no IG form")
    values: dict[str, Any] = {}
    for option in options:
        key, _, value = option.partition("=")
        if key not in _KEYS:
            raise UserError(f"method {text!r}: unknown option {key!r}; use R=, J= or eta=")
        if key == "eta" and "eta" not in accepted:
            raise UserError(f"method {text!r}: planner {planner!r} takes no travel-cost eta")
        try:
            number: float | int = float(value) if key == "eta" else int(value)
        except ValueError:
            raise UserError(f"method {text!r}: {key}={value!r} is not a number") from None
        if number < (0 if key == "eta" else 1):
            raise UserError(f"method {text!r}: {key} must be {'>= 0' if key == 'eta' else '>= 1'}")
        values[_KEYS[key]] = number
    return Method(planner, None if form in ("", "paper") else form, **values)


def parse_methods(methods: str | Iterable[str]) -> list[Method]:
    """Methods from a comma-separated string or a list; repeats are refused."""
    items = methods.split(",") if isinstance(methods, str) else list(methods)
    parsed = [parse_method(item) for item in items if item.strip()]
    if not parsed:
        raise UserError("no method given")
    names = [m.name for m in parsed]
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise UserError(f"methods given twice: {repeated}")
    return parsed
