"""Command-line flags generated from the run configuration's dataclasses.

Every field of :class:`~spcoae_torch.exploration.config.RunConfig` (and of every registered
planner's options) declared with a flag becomes one ``--flag`` whose type, choices, help and
default come from the field; ``--config FILE`` loads a tree and ``--set PATH=VALUE`` reaches
any field. The precedence is: defaults, then ``--config``, then the flags, then ``--set``.

argparse rather than typer: the command line is already argparse, the generation needs only
the dataclass metadata, and no dependency is added for it.
"""

from __future__ import annotations

import argparse
import dataclasses
import typing
import warnings
from typing import Any

from spcoae_torch.exploration.config import (
    VERSION,
    RunConfig,
    load_config_file,
    parse_setting,
    set_path,
    short_names,
)
from spcoae_torch.planners import planners
from spcoae_torch.settings import option_flag

_PREFIX = "run:"  # argparse dests of the generated flags


def _fields_by_short_name() -> dict[str, tuple[tuple[str, ...], dataclasses.Field, Any]]:
    """short name -> (path, field, type hint) for every field with a command-line flag."""
    config_fields: dict[tuple[str, ...], tuple[dataclasses.Field, Any]] = {}
    hints = typing.get_type_hints(RunConfig)
    for f in dataclasses.fields(RunConfig):
        if dataclasses.is_dataclass(hints[f.name]) and f.name != "planner":
            section_hints = typing.get_type_hints(hints[f.name])
            for g in dataclasses.fields(hints[f.name]):
                config_fields[(f.name, g.name)] = (g, section_hints[g.name])
        elif "help" in f.metadata:
            config_fields[(f.name,)] = (f, hints[f.name])
    for spec in planners().values():
        option_hints = typing.get_type_hints(spec.options)
        for g in spec.fields():
            config_fields.setdefault(("planner", g.name), (g, option_hints[g.name]))
    out = {}
    for name, path in short_names().items():
        if path in config_fields:
            f, hint = config_fields[path]
            is_flag = option_flag(f).replace("-", "_") == name  # not a first-format alias
            if f.metadata.get("cli", True) and is_flag:
                out[name] = (path, f, hint)
    return out


def _scalar(hint: Any) -> Any:
    args = [a for a in typing.get_args(hint) if a is not type(None)]
    return args[0] if args else hint


def add_run_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the generated flags, ``--planner``, ``--config`` and ``--set`` to ``parser``."""
    group = parser.add_argument_group("run settings (any field: --set PATH=VALUE)")
    names = planners()
    group.add_argument(
        "--planner",
        dest=_PREFIX + "planner",
        choices=list(names),
        default=None,
        metavar="NAME",
        help="; ".join(f"{n}: {s.summary}" for n, s in names.items()) + " (default: ig-cost)",
    )
    for name, (path, f, hint) in _fields_by_short_name().items():
        kind = _scalar(hint)
        default = f.default if f.default is not dataclasses.MISSING else None
        text = f.metadata["help"]
        if path[0] == "planner":
            takers = [n for n, s in names.items() if any(g.name == path[1] for g in s.fields())]
            text += f" ({', '.join(takers)}"
            text += f"; default {default})" if default not in (None, ()) else ")"
        elif default not in (None, ()):
            text += f" (default: {default})"
        kwargs: dict[str, Any] = {"dest": _PREFIX + name, "default": None, "help": text}
        if f.metadata.get("choices"):
            kwargs["choices"] = list(f.metadata["choices"])
        if typing.get_origin(kind) is tuple:
            kwargs.update(action="append", metavar=name.upper())
        elif kind is bool:
            kwargs["action"] = argparse.BooleanOptionalAction
        elif kind in (int, float):
            kwargs.update(type=kind, metavar="N" if kind is int else "X")
        elif "choices" not in kwargs:
            kwargs["metavar"] = name.upper()
        group.add_argument("--" + name.replace("_", "-"), **kwargs)
    group.add_argument(
        "--config",
        dest=_PREFIX + "config",
        default=None,
        metavar="FILE",
        help="a run configuration (YAML or JSON: the tree of a run's config.json)",
    )
    group.add_argument(
        "--set",
        dest=_PREFIX + "set",
        action="append",
        default=None,
        metavar="PATH=VALUE",
        help="set any field, e.g. hyper.alpha=0.5, planner.form=bayes, "
        "filter.resampling=systematic, steps=20 (repeatable; applied last)",
    )


def given_settings(args: argparse.Namespace) -> list[str]:
    """The flags of the run settings that were given, as ``--flag`` names."""
    given = []
    for dest, value in vars(args).items():
        if dest.startswith(_PREFIX) and value is not None:
            given.append("--" + dest.removeprefix(_PREFIX).replace("_", "-"))
    return given


def run_config_from_args(args: argparse.Namespace) -> RunConfig:
    """The :class:`RunConfig` the parsed flags describe (``UserError`` naming a bad one)."""
    values = {
        dest.removeprefix(_PREFIX): value
        for dest, value in vars(args).items()
        if dest.startswith(_PREFIX) and value is not None
    }
    config_file, settings = values.pop("config", None), values.pop("set", None) or []
    tree = load_config_file(config_file) if config_file else {}
    tree = RunConfig.from_dict(tree).to_dict() if tree else RunConfig().to_dict()
    paths = short_names()
    planner = values.pop("planner", None)
    if planner is not None:
        _set(tree, ["planner", "name"], planner)
    _ignore_foreign_planner_options(tree, values)
    for name, value in values.items():
        _set(tree, list(paths[name]), value)
    for text in settings:
        _set(tree, *parse_setting(text))
    tree["version"] = VERSION
    return RunConfig.from_dict(tree)


#: Keys that choose what the rest of their section means: a new value starts the section anew.
_SECTION_KEYS = {("planner", "name"), ("hyper", "preset")}


def _set(tree: dict[str, Any], path: list[str], value: Any) -> None:
    """``set_path``, except that a new planner or hyperparameter preset starts its section
    from that planner's or preset's defaults (not from the options of the one before)."""
    if tuple(path) in _SECTION_KEYS and tree.get(path[0], {}).get(path[1]) != value:
        tree[path[0]] = {path[1]: value}
    else:
        set_path(tree, path, value)


def _ignore_foreign_planner_options(tree: dict[str, Any], values: dict[str, Any]) -> None:
    """Drop (with a warning) the planner flags the chosen planner does not take: one command
    line can then compare planners by changing ``--planner`` alone."""
    name = tree["planner"]["name"]
    if name not in planners():
        return  # RunConfig names the unknown planner
    taken = {f.name for f in planners()[name].fields()}
    paths = short_names()
    foreign = sorted(
        key for key in values if paths[key][0] == "planner" and paths[key][1] not in taken
    )
    for key in foreign:
        del values[key]
    if foreign:
        flags = ", ".join("--" + key.replace("_", "-") for key in foreign)
        warnings.warn(f"planner {name!r} takes no {flags}: ignored", UserWarning, stacklevel=2)
