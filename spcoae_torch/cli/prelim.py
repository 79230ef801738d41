"""``spcoae prelim``: the paper's preliminary experiment (Appendix C), patterns of R and J."""

from __future__ import annotations

import argparse

from spcoae_torch.cli.options import INTERRUPTED, add_sweep, sweep_of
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
    add_sweep(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from spcoae_torch.experiments.prelim import run_prelim

    sweep = sweep_of(args)
    try:
        run_prelim(
            args.out,
            home=args.home,
            patterns=args.patterns,
            trials=args.trials,
            method=args.method,
            mode=args.mode,
            steps=args.steps,
            **sweep,
        )
    except KeyboardInterrupt:
        return INTERRUPTED  # run_all said what finished; the same command resumes
    print((args.out / "table.md").read_text(encoding="utf-8"), end="")
    return 0
