"""``spcoae prelim``: the paper's preliminary experiment (Appendix C), patterns of R and J."""

from __future__ import annotations

import argparse
from pathlib import Path

from spcoae_torch.cli.exp1 import check_counts
from spcoae_torch.cli.options import (
    INTERRUPTED,
    add_backend,
    add_run_settings,
    apply_data_root,
    backend_of,
    density_of,
)
from spcoae_torch.envs import MODES


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "prelim",
        help="the preliminary experiment: accuracy and computation time against R and J",
        description="The paper's preliminary experiment (Appendix C): SpCoAE with the "
        "patterns A-H, K, L of particles R and pseudo-observations J, trials on one home "
        "(trial k has seed k). Writes runs/<home>/<pattern>/trial<k>/, table.csv/.md, "
        "curves.csv, figures/{E-H,A-E,C-G,K-E-L,all}.png and pictures.png. Measure times "
        "with --workers 1 on a quiet machine. Rerunning resumes.",
    )
    p.add_argument("--home", default="3LDK_05", help="one environment spec (default: 3LDK_05)")
    p.add_argument("--mode", choices=MODES, default="grid")
    p.add_argument("--trials", type=int, default=10, help="trials per pattern (default 10)")
    p.add_argument(
        "--patterns",
        default=None,
        help="comma-separated letters among A,B,C,D,E,F,G,H,K,L (default: all ten)",
    )
    p.add_argument(
        "--method", default="ig", help="the method whose R and J vary (default: ig, SpCoAE)"
    )
    p.add_argument("--steps", type=int, default=None, help="cap on steps per run")
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        help="runs at once: local processes (default 1); with --backend ray the CPUs of the "
        "private Ray instance (default: all) or, with --address, a cap (default: none)",
    )
    p.add_argument("--threads", type=int, default=1, help="torch threads per process (default 1)")
    p.add_argument("--device", default="cpu", help="cpu or cuda (default cpu)")
    p.add_argument("--out", type=Path, required=True, help="the experiment's folder")
    p.add_argument("--aggregate-only", action="store_true")
    p.add_argument("--no-pictures", dest="pictures", action="store_false")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_backend(p)
    add_run_settings(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from spcoae_torch.experiments.prelim import run_prelim

    check_counts(args)
    backend = backend_of(args)
    apply_data_root(args)
    try:
        run_prelim(
            args.out,
            home=args.home,
            patterns=args.patterns,
            trials=args.trials,
            method=args.method,
            mode=args.mode,
            steps=args.steps,
            device=args.device,
            workers=args.workers,
            threads=args.threads,
            progress=not args.quiet,
            aggregate_only=args.aggregate_only,
            settings=args.settings,
            density=density_of(args),
            pictures=args.pictures,
            **backend,
        )
    except KeyboardInterrupt:
        return INTERRUPTED  # run_all said what finished; the same command resumes
    print((args.out / "table.md").read_text(encoding="utf-8"), end="")
    return 0
