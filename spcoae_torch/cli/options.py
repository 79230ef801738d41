"""Options shared by several subcommands."""

from __future__ import annotations

import argparse
from typing import Any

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


def add_run_settings(parser: argparse.ArgumentParser) -> None:
    """``--spacing``/``--clearance`` (the candidate lattice), ``--set PATH=VALUE`` (any field
    of every run's configuration) and ``--data-root``."""
    parser.add_argument(
        "--spacing",
        type=float,
        default=None,
        metavar="M",
        help="candidate lattice step in metres (default: the paper's 0.8)",
    )
    parser.add_argument(
        "--clearance",
        type=float,
        default=None,
        metavar="M",
        help="free space needed around a candidate in metres (default: the paper's 0.5)",
    )
    parser.add_argument(
        "--set",
        dest="settings",
        action="append",
        default=[],
        metavar="PATH=VALUE",
        help="set a field of every run's configuration, e.g. hyper.alpha=0.5 or "
        "filter.resampling=systematic (repeatable; see spcoae explore --help)",
    )
    parser.add_argument(
        "--data-root",
        dest="data_root",
        default=None,
        metavar="DIR",
        help="the shared data root (datasets/sigverse_3ldk, datasets/room_sentences); default "
        "$SPCOAE_DATA, or ../shared in a source checkout",
    )


def density_of(args: argparse.Namespace) -> Any:
    """The :class:`~spcoae_torch.experiments.homes.Density` of ``--spacing``/``--clearance``."""
    from spcoae_torch.experiments.homes import Density

    default = Density()
    density = Density(
        args.spacing if args.spacing is not None else default.spacing,
        args.clearance if args.clearance is not None else default.clearance,
    )
    if density.spacing <= 0 or density.clearance <= 0:
        raise UserError(f"--spacing and --clearance must be > 0, got {density}")
    return density


def apply_data_root(args: argparse.Namespace) -> None:
    """Use ``--data-root`` (if given) for the SIGVerse homes and the sentence corpus."""
    if args.data_root is not None:
        from spcoae_torch.paths import set_data_root

        set_data_root(args.data_root)
