"""Options shared by several subcommands."""

from __future__ import annotations

import argparse

from spcoae_torch.errors import UserError


def add_threads(parser: argparse.ArgumentParser) -> None:
    """``--threads N``: torch's CPU threads for this process."""
    parser.add_argument(
        "--threads",
        type=int,
        default=None,
        help="torch CPU threads (default: torch's; use 1 when other jobs share the cores)",
    )


def apply_threads(args: argparse.Namespace) -> None:
    """Set torch's CPU threads from ``--threads`` (refusing a number below 1)."""
    if args.threads is None:
        return
    if args.threads < 1:
        raise UserError(f"--threads must be >= 1, got {args.threads}")
    import torch

    torch.set_num_threads(args.threads)
