"""Methods of the experiment runners: a planner name, an optional IG form and overrides.

A method is written ``PLANNER[:FORM][+MODALITY]...[@KEY=VALUE]...``:

- ``PLANNER``: any name of :data:`spcoae_torch.planners.registry.PLANNERS` (``ig``,
  ``ig-cost``, ``entropy`` (Algorithm 3), ``entropy-cost``, ``random``, ``nearest``, ``ig-min``);
- ``FORM``: the IG estimator, ``paper`` (the default, left out of the canonical name),
  ``conditional`` or ``bayes``; only for planners that take one (``ig``, ``ig-cost``,
  ``ig-min``);
- ``+MODALITY``: an optional modality added to position + words, with its options
  (:func:`spcoae_torch.exploration.modalities.parse_modality`, e.g. ``+vision``,
  ``+vision:total=0.25``);
- ``@R=N``: particles R of this method's runs (e.g. ``entropy@R=100`` for Algorithm 3, whose
  cost grows with R²), ``@J=N``: pseudo-observations J, ``@eta=X``: the travel-cost weight
  (``-cost`` planners only), ``@sampler=NAME``: how the IG draws its pseudo-observations
  (``auto``, ``component``, ``support`` or ``pooled``; IG planners only).

Examples: ``ig``, ``ig-cost:bayes``, ``ig:conditional@R=100``, ``entropy-cost@R=100@J=5``,
``random+vision``, ``ig-cost+vision@R=300@sampler=pooled``.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from spcoae_torch.errors import UserError
from spcoae_torch.exploration.modalities import check_modalities
from spcoae_torch.planners.information_gain import SAMPLERS
from spcoae_torch.planners.registry import PLANNERS, planner_options

#: The IG estimators of :class:`spcoae_torch.planners.information_gain.InformationGain`.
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
_KEYS = {"R": "particles", "J": "pseudo", "eta": "eta", "sampler": "sampler"}
_CONFIG = {"sampler": "ig_sampler"}  # a configuration key that is not the field's name


@dataclass(frozen=True)
class Method:
    """One method of a comparison: a planner with its IG form and per-method overrides."""

    planner: str
    form: str | None = None  # None: the planner's default (``paper``) or none at all
    particles: int | None = None
    pseudo: int | None = None
    eta: float | None = None
    sampler: str | None = None
    modalities: tuple[str, ...] = ()

    @property
    def name(self) -> str:
        """The canonical spec, e.g. ``ig-cost:bayes+vision@R=100`` (``:paper`` left out)."""
        text = self.planner + (f":{self.form}" if self.form else "")
        text += "".join(f"+{m}" for m in self.modalities)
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
        text += "".join(f" + {m}" for m in self.modalities)
        extras = [self.form] if self.form else []
        extras += [
            f"{key}={value:g}" if isinstance(value, int | float) else f"{key}={value}"
            for key, field in _KEYS.items()
            if (value := getattr(self, field)) is not None
        ]
        return f"{text} ({', '.join(extras)})" if extras else text

    def overrides(self) -> dict[str, Any]:
        """The :func:`spcoae_torch.exploration.session.configure` options this method sets."""
        options: dict[str, Any] = {"planner": self.planner, "ig_form": self.form or "paper"}
        if self.modalities:
            options["modalities"] = list(self.modalities)
        for field in _KEYS.values():
            if getattr(self, field) is not None:
                options[_CONFIG.get(field, field)] = getattr(self, field)
        return options


def parse_method(text: str) -> Method:
    """A :class:`Method` from ``PLANNER[:FORM][+MODALITY]...[@KEY=VALUE]...``;
    :class:`UserError` if bad."""
    head, *options = text.strip().split("@")
    head, *modalities = head.split("+")
    planner, _, form = head.partition(":")
    if planner not in PLANNERS:
        raise UserError(f"method {text!r}: unknown planner {planner!r}; choose one of {PLANNERS}")
    accepted = planner_options(planner)
    if form:
        if form not in FORMS:
            raise UserError(f"method {text!r}: the IG form must be one of {FORMS}, not {form!r}")
        if "form" not in accepted:
            raise UserError(f"method {text!r}: planner {planner!r} takes no IG form")
    try:
        modalities = check_modalities(modalities)
    except UserError as error:
        raise UserError(f"method {text!r}: {error}") from None
    values: dict[str, Any] = {}
    for option in options:
        key, _, value = option.partition("=")
        if key not in _KEYS:
            raise UserError(
                f"method {text!r}: unknown option {key!r}; use R=, J=, eta= or sampler="
            )
        if key == "eta" and "eta" not in accepted:
            raise UserError(f"method {text!r}: planner {planner!r} takes no travel-cost eta")
        if key == "sampler":
            if "sampler" not in accepted:
                raise UserError(f"method {text!r}: planner {planner!r} takes no IG sampler")
            if value not in SAMPLERS:
                raise UserError(f"method {text!r}: the sampler must be one of {SAMPLERS}")
            values["sampler"] = value
            continue
        try:
            number: float | int = float(value) if key == "eta" else int(value)
        except ValueError:
            raise UserError(f"method {text!r}: {key}={value!r} is not a number") from None
        if number < (0 if key == "eta" else 1):
            raise UserError(f"method {text!r}: {key} must be {'>= 0' if key == 'eta' else '>= 1'}")
        values[_KEYS[key]] = number
    return Method(
        planner, None if form in ("", "paper") else form, **values, modalities=tuple(modalities)
    )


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
