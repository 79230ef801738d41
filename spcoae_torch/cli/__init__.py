"""The command line: ``spcoae`` and its subcommands, one module each (``spcoae --help``)."""

from spcoae_torch.cli.main import COMMAND_MODULES, build_parser, main

__all__ = ["COMMAND_MODULES", "build_parser", "main"]
