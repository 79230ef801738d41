"""The ``spcoae`` console command: ``spcoae --help`` lists the subcommands."""

from __future__ import annotations

import argparse
import importlib
import sys
import warnings
from collections.abc import Sequence

from spcoae_torch import __version__
from spcoae_torch.allocator import retain_freed_memory
from spcoae_torch.errors import UserError

#: The subcommand modules: each defines ``register(subparsers)``, which adds one subcommand
#: whose parser has ``func`` set (via ``set_defaults``) to a callable taking the parsed
#: arguments and returning the exit code. Add a module here to add a subcommand.
COMMAND_MODULES: list[str] = [
    "spcoae_torch.cli.show_env",
    "spcoae_torch.cli.explore",
    "spcoae_torch.cli.exp2",
    "spcoae_torch.cli.exp1",
    "spcoae_torch.cli.prelim",
    "spcoae_torch.cli.posterior",
    "spcoae_torch.cli.show_run",
    "spcoae_torch.cli.export",
    "spcoae_torch.cli.where",
    "spcoae_torch.cli.what",
]


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser with every registered subcommand."""
    parser = argparse.ArgumentParser(
        prog="spcoae",
        description="SpCoAE: a robot learns the places of a home and their names by exploring.",
    )
    parser.add_argument("--version", action="version", version=f"spcoae-torch {__version__}")
    subparsers = parser.add_subparsers(title="commands", metavar="COMMAND")
    for module_name in COMMAND_MODULES:
        importlib.import_module(module_name).register(subparsers)
    return parser


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    print(f"spcoae: warning: {message}", file=file or sys.stderr)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; a :class:`UserError` is printed without a traceback (exit 2)."""
    warnings.showwarning = _show_warning
    retain_freed_memory()
    parser = build_parser()
    args = parser.parse_args(argv)
    if not hasattr(args, "func"):
        parser.print_help()
        return 0
    try:
        return int(args.func(args) or 0)
    except UserError as error:
        print(f"spcoae: error: {error}", file=sys.stderr)
        return 2
