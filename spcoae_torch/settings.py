"""Settings that describe themselves: a dataclass field with its help, flag and choices.

The planners' options (:mod:`spcoae_torch.planners.registry`) and the run configuration
(:mod:`spcoae_torch.exploration.config`) declare their fields with :func:`option`; the command
line, the experiments' method specs and the validation are generated from that metadata.
"""

from __future__ import annotations

import dataclasses
from typing import Any


def option(
    default: Any,
    help: str,
    *,
    flag: str | None = None,
    spec: str | None = None,
    choices: tuple[Any, ...] | None = None,
    positional: bool = False,
    cli: bool = True,
) -> Any:
    """A dataclass field with what the generated interfaces need.

    Args:
        default: the value when nothing is given (every option has one).
        help: one line for ``--help`` and the docs.
        flag: the ``spcoae explore`` flag without its dashes (default: the field's name with
            ``-`` for ``_``). Planners sharing a flag share its meaning (one flag, e.g.
            ``--pseudo`` for every planner's ``J``).
        spec: the key of the method spec's ``@KEY=VALUE`` (default: the flag).
        choices: the allowed values, checked on construction and offered by the flag.
        positional: the option a method spec's ``PLANNER:VALUE`` sets (the IG form); at most
            one per planner.
        cli: whether ``spcoae explore`` gets a flag for it (``False`` for the specialists'
            settings, still reachable by ``--set planner.NAME=VALUE`` and ``@KEY=VALUE``).
    """
    metadata = {
        "help": help,
        "flag": flag,
        "spec": spec,
        "choices": choices,
        "positional": positional,
        "cli": cli,
    }
    return dataclasses.field(default=default, metadata=metadata)


def option_flag(field: dataclasses.Field) -> str:
    """The command-line flag of an options field (without ``--``)."""
    return field.metadata.get("flag") or field.name.replace("_", "-")


def option_spec_key(field: dataclasses.Field) -> str:
    """The method-spec key of an options field (``@KEY=``)."""
    return field.metadata.get("spec") or option_flag(field)


def check_choices(options: Any) -> None:
    """Raise ``ValueError`` for a field whose value is not among its ``choices``."""
    for field in dataclasses.fields(options):
        choices = field.metadata.get("choices")
        value = getattr(options, field.name)
        if choices is not None and value not in choices:
            raise ValueError(
                f"{field.name} must be one of {', '.join(map(str, choices))}, got {value!r}"
            )
