"""Planners by their command-line names, each describing its own options.

A planner module registers itself with :func:`register_planner`, naming a frozen options
dataclass whose fields (all with defaults, declared with :func:`option`) are the planner's
settings. Everything else is generated from those dataclasses: the ``spcoae explore`` flags,
the experiments' method specs (``ig-cost:bayes@J=5``), the run configuration's ``planner``
section and its validation. Saving a new module in this package is enough: :func:`planners`
imports every module of the package the first time it is asked.

================ ================================================== =====================
name             planner                                            paper
================ ================================================== =====================
``ig``           ``InformationGain(form, num_pseudo, sampler ...)`` (A) SpCoAE, Alg. 2
``ig-cost``      ``WithTravelCost(InformationGain(...), η)``        (B) Eq. argmax_IG_cost
``entropy``      ``EntropyPlanner(num_pseudo, ...)``                Alg. 3 (App. B.2)
``entropy-cost`` ``WithTravelCost(EntropyPlanner(...), η)``         Alg. 3 with the cost
``random``       ``Random()``                                       (C) Random
``nearest``      ``TravelCost()``                                   (D) Travel cost
``ig-min``       ``IGMin(...)`` (``−IG``)                           (E) IG min
================ ================================================== =====================
"""

from __future__ import annotations

import dataclasses
import importlib
import pkgutil
import sys
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, TypeVar

from spcoae_torch.planners.base import Planner
from spcoae_torch.settings import check_choices, option, option_flag, option_spec_key

__all__ = [
    "NoOptions",
    "PlannerSpec",
    "check_choices",
    "make_planner",
    "option",
    "option_flag",
    "option_spec_key",
    "planner_names",
    "planner_spec",
    "planners",
    "register_planner",
]

T = TypeVar("T")


@dataclass(frozen=True)
class NoOptions:
    """The options of a planner that has none."""


@dataclass(frozen=True)
class PlannerSpec:
    """A registered planner.

    Attributes:
        name: its command-line name (``--planner``, the method spec's ``PLANNER``).
        options: its frozen options dataclass (every field with a default).
        build: the planner from an options instance.
        label: its name in tables and legends (the paper's names for (A)-(E)).
        summary: one line for ``--help`` and the docs.
        order: where it is listed (the paper's methods first).
    """

    name: str
    options: type
    build: Callable[[Any], Planner]
    label: str
    summary: str
    order: int

    def fields(self) -> tuple[dataclasses.Field, ...]:
        return dataclasses.fields(self.options)

    def positional(self) -> dataclasses.Field | None:
        """The field a method spec's ``:VALUE`` sets, if any."""
        return next((f for f in self.fields() if f.metadata.get("positional")), None)

    def make_options(self, values: Mapping[str, Any] | None = None) -> Any:
        """Options from field values (``None`` values ignored); ``ValueError`` naming an
        unknown field or a bad value."""
        values = {k: v for k, v in (values or {}).items() if v is not None}
        known = [f.name for f in self.fields()]
        unknown = sorted(set(values) - set(known))
        if unknown:
            raise ValueError(
                f"planner {self.name!r} does not take {unknown}; it takes {known or 'nothing'}"
            )
        options = self.options(**values)
        check_choices(options)
        return options


_REGISTRY: dict[str, PlannerSpec] = {}
_discovered = False


def register_planner(
    name: str,
    *,
    options: type = NoOptions,
    label: str | None = None,
    summary: str = "",
    order: int = 100,
) -> Callable[[T], T]:
    """Register the decorated callable (a planner class, or a function) as ``name``.

    The callable takes one options instance and returns the :class:`Planner`
    (``Planner(options)``). ``options`` must be a frozen dataclass whose every field has a
    default (see :func:`option`).
    """
    if not (dataclasses.is_dataclass(options) and options.__dataclass_params__.frozen):
        raise TypeError(f"planner {name!r}: options must be a frozen dataclass, got {options}")
    missing = [
        f.name
        for f in dataclasses.fields(options)
        if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
    ]
    if missing:
        raise TypeError(f"planner {name!r}: options {missing} have no default")
    if sum(bool(f.metadata.get("positional")) for f in dataclasses.fields(options)) > 1:
        raise TypeError(f"planner {name!r}: at most one positional option")

    def decorate(build: T) -> T:
        if name in _REGISTRY and _REGISTRY[name].build is not build:
            raise ValueError(f"planner {name!r} is registered twice")
        _REGISTRY[name] = PlannerSpec(
            name,
            options,
            build,
            label or name,
            summary,
            order,  # type: ignore[arg-type]
        )
        return build

    return decorate


def planners(*, refresh: bool = False) -> dict[str, PlannerSpec]:
    """Every registered planner by name, in listing order.

    The first call imports every module of the package, so that a module saved there
    registers itself. ``refresh=True`` looks at the package folder again: a module saved since
    is imported, and the planners of a module removed since are forgotten.
    """
    global _discovered
    if refresh or not _discovered:
        _discover(forget_removed=refresh)
        _discovered = True
    return dict(sorted(_REGISTRY.items(), key=lambda item: (item[1].order, item[0])))


def _discover(*, forget_removed: bool) -> None:
    import spcoae_torch.planners as package

    importlib.invalidate_caches()  # a module saved since the last look
    present = {f"{package.__name__}.{m.name}" for m in pkgutil.iter_modules(package.__path__)}
    for module in sorted(present):
        importlib.import_module(module)
    if not forget_removed:
        return
    for name, spec in list(_REGISTRY.items()):
        module = getattr(spec.build, "__module__", "")
        if module.startswith(package.__name__ + ".") and module not in present:
            del _REGISTRY[name]
            gone, short = sys.modules.pop(module, None), module.rpartition(".")[2]
            if gone is not None and getattr(package, short, None) is gone:
                delattr(package, short)  # the package's attribute for the old submodule


def planner_names() -> list[str]:
    """The registered names, in listing order."""
    return list(planners())


def planner_spec(name: str) -> PlannerSpec:
    """The :class:`PlannerSpec` of ``name``; ``ValueError`` listing the known names."""
    known = planners()
    if name not in known:
        raise ValueError(f"unknown planner {name!r}; choose one of {', '.join(known)}")
    return known[name]


def make_planner(name: str, options: Any = None, **values: Any) -> Planner:
    """The planner ``name`` built with ``options`` (its options dataclass) or field values.

    ``None`` values are ignored (unset flags). An unknown name, a field the planner does not
    take or a bad value raises ``ValueError`` naming it.
    """
    spec = planner_spec(name)
    if options is None:
        options = spec.make_options(values)
    elif values:
        options = dataclasses.replace(options, **{k: v for k, v in values.items() if v is not None})
        check_choices(options)
    if not isinstance(options, spec.options):
        raise ValueError(f"planner {name!r} takes {spec.options.__name__}, got {options!r}")
    return spec.build(options)
