"""Methods of the experiment runners: a registered planner with its options and overrides.

A method is written ``PLANNER[:VALUE][+MODALITY]...[@KEY=VALUE]...``, generated from the
planner's options dataclass (:mod:`spcoae_torch.planners.registry`):

- ``PLANNER``: any registered planner (``ig``, ``ig-cost``, ``entropy`` (Algorithm 3),
  ``entropy-cost``, ``random``, ``nearest``, ``ig-min``, or one saved in the package);
- ``VALUE``: the planner's positional option (the IG form of the IG planners: ``paper``,
  left out of the canonical name as the default, ``conditional`` or ``bayes``);
- ``+MODALITY``: an optional modality added to position + words, with its options
  (:func:`spcoae_torch.exploration.modalities.parse_modality`, e.g. ``+vision``,
  ``+vision:total=0.25``);
- ``@R=N``: particles R of this method's runs (e.g. ``entropy@R=100`` for Algorithm 3, whose
  cost grows with R²); ``@KEY=VALUE``: any option of the planner by its spec key (``J``:
  pseudo-observations, ``eta``: the travel-cost weight of the ``-cost`` planners,
  ``sampler``: how the IG draws its pseudo-observations, ...).

Examples: ``ig``, ``ig-cost:bayes``, ``ig:conditional@R=100``, ``entropy-cost@R=100@J=5``,
``random+vision``, ``ig-cost+vision@R=300@sampler=pooled``.
"""

from __future__ import annotations

import dataclasses
import typing
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from spcoae_torch.errors import UserError
from spcoae_torch.experiments.runner import CHECKPOINT_EVERY, IMAGE_EVERY
from spcoae_torch.exploration.config import (
    FilterConfig,
    ModelConfig,
    PlannerConfig,
    RunConfig,
    coerce,
)
from spcoae_torch.exploration.modalities import check_modalities
from spcoae_torch.planners import planner_spec, planners
from spcoae_torch.settings import option_spec_key

#: The paper's comparison methods (A)-(E), in the paper's order.
PAPER_METHODS = ("ig", "ig-cost", "random", "nearest", "ig-min")


@dataclass(frozen=True)
class Method:
    """One method of a comparison: a planner with the options it sets and per-method
    overrides (``options`` holds only what the spec gave, in the options' field order)."""

    planner: str
    options: tuple[tuple[str, Any], ...] = ()
    particles: int | None = None
    modalities: tuple[str, ...] = ()

    @property
    def name(self) -> str:
        """The canonical spec, e.g. ``ig-cost:bayes+vision@R=100@J=5`` (defaults left out)."""
        spec = planner_spec(self.planner)
        given = dict(self.options)
        positional = spec.positional()
        text = self.planner
        if positional is not None and given.get(positional.name, positional.default) != (
            positional.default
        ):
            text += f":{given[positional.name]}"
        text += "".join(f"+{m}" for m in self.modalities)
        if self.particles is not None:
            text += f"@R={self.particles}"
        for field in spec.fields():
            if field.name in given and field is not positional:
                text += f"@{option_spec_key(field)}={_text(given[field.name])}"
        return text

    @property
    def folder(self) -> str:
        """A file-system-safe name for the runs' folder, e.g. ``ig-cost_bayes_R100``."""
        return self.name.replace(":", "_").replace("@", "_").replace("=", "")

    @property
    def label(self) -> str:
        """The name in tables and legends: the paper's for (A)-(E), then the options."""
        spec = planner_spec(self.planner)
        text = spec.label + "".join(f" + {m}" for m in self.modalities)
        given = dict(self.options)
        positional = spec.positional()
        extras = []
        if positional is not None and given.get(positional.name, positional.default) != (
            positional.default
        ):
            extras.append(str(given[positional.name]))
        if self.particles is not None:
            extras.append(f"R={self.particles}")
        extras += [
            f"{option_spec_key(f)}={_text(given[f.name])}"
            for f in spec.fields()
            if f.name in given and f is not positional
        ]
        return f"{text} ({', '.join(extras)})" if extras else text

    def planner_config(self, defaults: dict[str, Any] | None = None) -> PlannerConfig:
        """The planner section of a run: this method's options, and ``defaults`` (the
        experiment's, e.g. ``{"num_pseudo": J}``) for the fields it takes and does not set."""
        taken = {f.name for f in planner_spec(self.planner).fields()}
        values = {k: v for k, v in (defaults or {}).items() if k in taken}
        return PlannerConfig.from_values(self.planner, {**values, **dict(self.options)})

    def run_config(
        self, *, pseudo: int | None = None, particles: int = 1000, **values: Any
    ) -> RunConfig:
        """A run of this method: its planner, particles (``@R=`` wins over ``particles``),
        modalities, and the experiment's pseudo-observations ``J`` where it takes one;
        ``values`` are the other :class:`RunConfig` fields (``env``, ``seed``, ...); a
        checkpoint every :data:`CHECKPOINT_EVERY` steps and a TensorBoard picture every
        :data:`IMAGE_EVERY` unless they say otherwise."""
        values.setdefault("checkpoint_every", CHECKPOINT_EVERY)
        values.setdefault("image_every", IMAGE_EVERY)
        return RunConfig(
            planner=self.planner_config({"num_pseudo": pseudo} if pseudo is not None else {}),
            filter=FilterConfig(particles=self.particles or particles, **values.pop("filter", {})),
            model=ModelConfig(modalities=self.modalities),
            **values,
        )


def _text(value: Any) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value)


def parse_method(text: str) -> Method:
    """A :class:`Method` from ``PLANNER[:VALUE][+MODALITY]...[@KEY=VALUE]...``;
    :class:`UserError` if bad."""
    head, *settings = text.strip().split("@")
    head, *modalities = head.split("+")
    planner, _, value = head.partition(":")
    known = planners()
    if planner not in known:
        raise UserError(
            f"method {text!r}: unknown planner {planner!r}; choose one of {', '.join(known)}"
        )
    spec = known[planner]
    hints = typing.get_type_hints(spec.options)
    by_key = {option_spec_key(f): f for f in spec.fields()}
    given: dict[str, Any] = {}
    if value:
        positional = spec.positional()
        if positional is None:
            raise UserError(f"method {text!r}: planner {planner!r} takes no :{value}")
        given[positional.name] = value
    try:
        modalities = check_modalities(modalities)
    except UserError as error:
        raise UserError(f"method {text!r}: {error}") from None
    particles = None
    for setting in settings:
        key, _, raw = setting.partition("=")
        if key == "R":
            try:
                particles = int(raw)
            except ValueError:
                raise UserError(f"method {text!r}: R={raw!r} is not a number") from None
            if particles < 1:
                raise UserError(f"method {text!r}: R must be >= 1")
            continue
        if key not in by_key:
            keys = ", ".join(["R", *by_key]) or "R"
            raise UserError(
                f"method {text!r}: planner {planner!r} takes no option {key!r}; it takes {keys}"
            )
        field = by_key[key]
        try:
            given[field.name] = coerce(raw, hints[field.name], key)
        except ValueError as error:
            raise UserError(f"method {text!r}: {error}") from None
    try:
        options = spec.make_options(given)  # validated as the planner would
    except ValueError as error:
        raise UserError(f"method {text!r}: {error}") from None
    positional = spec.positional()
    ordered = tuple(
        (f.name, getattr(options, f.name))
        for f in dataclasses.fields(options)
        if f.name in given
        and not (f is positional and given[f.name] == f.default)  # ``:paper`` is the default
    )
    return Method(planner, ordered, particles, tuple(modalities))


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
