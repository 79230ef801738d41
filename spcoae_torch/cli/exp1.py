"""``spcoae exp1``: the paper's Experiment I, methods x homes x trials, resumable."""

from __future__ import annotations

import argparse

from spcoae_torch.cli.options import INTERRUPTED, add_sweep, sweep_of
from spcoae_torch.envs import MODES
from spcoae_torch.errors import UserError
from spcoae_torch.experiments.ceiling import DEFAULT_CEILING, CeilingSettings


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "exp1",
        help="Experiment I: compare exploration methods over homes and trials",
        description="Experiment I of the paper: every method explores every home once per "
        "trial (trial k has seed k for every method), with the paper's settings (R=1000, "
        "J=10, eta=0.005, every candidate once). Writes runs/<home>/<method>/trial<k>/, "
        "table.csv/.md (the paper's Table 1), table_by_home.csv, curves.csv and curves/*.png, "
        "efficiency.png and stats.csv (NMS, LSR; Welch's t-test, Bonferroni), and "
        "pictures/<home>.png, and the batch posterior of each home's data set as the ceiling "
        "(ceiling.csv). Rerunning resumes: finished runs are not run again. Runs execute "
        "in local processes or, with --backend ray, as Ray tasks (on a cluster with --address); "
        "a failed run is tried once more, then listed in failures.csv (exit status 2).",
    )
    p.add_argument(
        "--homes",
        required=True,
        help="a folder of SIGVerse homes, a home (3LDK_05 or its folder), default:N (N "
        "generated homes), home=SPEC (one environment spec, e.g. home=default:11), or a "
        "comma-separated list of these",
    )
    p.add_argument("--mode", choices=MODES, default="grid")
    p.add_argument("--trials", type=int, default=10, help="trials per home (default 10)")
    p.add_argument(
        "--methods",
        default="ig,ig-cost,random,nearest,ig-min",
        help="comma-separated PLANNER[:FORM][+MODALITY][@KEY=VALUE]...: any registered "
        "planner; @R=N sets the particles, any other key one of the planner's options (J, "
        "eta, sampler, ...), e.g. ig:bayes, entropy@R=100, ig-cost@J=5@eta=0.01, "
        "random+vision (default: the paper's five, ig,ig-cost,random,nearest,ig-min)",
    )
    p.add_argument("--particles", type=int, default=1000, help="particles R (default 1000)")
    p.add_argument("--pseudo", type=int, default=10, help="pseudo-observations J (default 10)")
    p.add_argument(
        "--steps", type=int, default=None, help="cap on steps per run (default: all candidates)"
    )
    p.add_argument(
        "--ceiling-sweeps",
        type=int,
        default=DEFAULT_CEILING.sweeps,
        metavar="N",
        help="sweeps per chain of the batch posterior per home, the ceiling of "
        "table_by_home.csv and ceiling.csv (default %(default)s; 0 leaves it out)",
    )
    p.add_argument(
        "--ceiling-chains",
        type=int,
        default=DEFAULT_CEILING.chains,
        metavar="N",
        help="chains of the batch posterior, half from the ground truth, >= 2 (default "
        "%(default)s)",
    )
    add_sweep(p, aggregate_help="only write the tables and figures from the runs already finished")
    p.set_defaults(func=run)


def ceiling_of(args: argparse.Namespace) -> CeilingSettings | None:
    """The batch posterior's settings, or ``None`` for ``--ceiling-sweeps 0``."""
    if args.ceiling_sweeps < 0:
        raise UserError(f"--ceiling-sweeps must be >= 0, got {args.ceiling_sweeps}")
    if args.ceiling_chains < 2:
        raise UserError(f"--ceiling-chains must be >= 2, got {args.ceiling_chains}")
    if args.ceiling_sweeps == 0:
        return None
    return CeilingSettings(chains=args.ceiling_chains, sweeps=args.ceiling_sweeps)


def run(args: argparse.Namespace) -> int:
    from spcoae_torch.experiments.exp1 import run_exp1

    sweep = sweep_of(args)
    try:
        rows = run_exp1(
            args.out,
            homes=args.homes,
            methods=args.methods,
            trials=args.trials,
            mode=args.mode,
            particles=args.particles,
            pseudo=args.pseudo,
            steps=args.steps,
            ceiling=ceiling_of(args),
            **sweep,
        )
    except KeyboardInterrupt:
        return INTERRUPTED  # run_all said what finished; the same command resumes
    print((args.out / "table.md").read_text(encoding="utf-8"), end="")
    print(f"{args.out}: {sum(r['runs'] for r in rows)} runs aggregated")
    return 0
