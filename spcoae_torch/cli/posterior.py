"""``spcoae posterior RUN``: the batch posterior of a run's observations beside its filter;
its help is the description of :mod:`spcoae_torch.exploration.batch_posterior`."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from spcoae_torch.cli.options import add_threads, apply_threads
from spcoae_torch.errors import UserError
from spcoae_torch.exploration import batch_posterior
from spcoae_torch.exploration.batch_posterior import finite, posterior_of_run


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``posterior`` subcommand."""
    parser = subparsers.add_parser(
        "posterior",
        help="the batch posterior (collapsed Gibbs with split-merge) of a run's observations, "
        "beside the run's filter",
        description=(batch_posterior.__doc__ or "").split("\n\n", 1)[1],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("run", metavar="RUN", type=Path, help="a run folder (spcoae explore --out)")
    parser.add_argument("--chains", type=int, default=8, help="chains (default: %(default)s)")
    parser.add_argument(
        "--sweeps", type=int, default=200, help="sweeps per chain (default: %(default)s)"
    )
    parser.add_argument(
        "--burn-in",
        dest="burn_in",
        type=int,
        default=None,
        help="sweeps left out of the estimates (default: half)",
    )
    parser.add_argument(
        "--split-merge",
        dest="split_merge",
        type=int,
        default=None,
        metavar="N",
        help="split-merge proposals per sweep (default: N observations / 5)",
    )
    parser.add_argument("--seed", type=int, default=0, help="random seed (default: %(default)s)")
    add_threads(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    apply_threads(args)
    for name in ("chains", "sweeps"):
        if getattr(args, name) < 1:
            raise UserError(f"--{name} must be >= 1, got {getattr(args, name)}")
    if args.seed < 0:
        raise UserError(f"--seed must be >= 0, got {args.seed}")
    if args.burn_in is not None and not 0 <= args.burn_in < args.sweeps:
        raise UserError(f"--burn-in must be in [0, --sweeps), got {args.burn_in}")
    if args.split_merge is not None and args.split_merge < 0:
        raise UserError(f"--split-merge must be >= 0, got {args.split_merge}")
    report = posterior_of_run(
        args.run,
        chains=args.chains,
        sweeps=args.sweeps,
        burn_in=args.burn_in,
        split_merge=args.split_merge,
        seed=args.seed,
    )
    print(json.dumps(finite(report), indent=1))
    return 0
