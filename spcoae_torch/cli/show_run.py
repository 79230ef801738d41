"""``spcoae show-run RUN [--step N] [--out FILE.png]``: a run's learned state at any step."""

from __future__ import annotations

import argparse
from pathlib import Path

from spcoae_torch.cli.options import picture_path, save_figure


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``show-run`` subcommand."""
    parser = subparsers.add_parser(
        "show-run",
        help="draw what a run had learned at a logged step (replayed from its log)",
        description="Replay a run's logged observations 1..N through a fresh filter with the "
        "run's seed (checked to give the checkpoint's particles) and draw the best "
        "particle: candidates coloured by concept, position distributions as 2-sigma "
        "ellipses labelled with their words of positive PMI, the path and the robot, and "
        "the ARIs when the run has a ground truth.",
    )
    parser.add_argument("run", metavar="RUN", help="the run folder")
    parser.add_argument("--step", type=int, help="the step N (default: the last logged)")
    parser.add_argument("--out", type=picture_path, help="the picture (default: RUN/step-N.png)")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Replay, draw, say what was drawn."""
    import matplotlib.pyplot as plt

    from spcoae_torch.exploration.learned import heaviest_particle
    from spcoae_torch.exploration.monitor import learned_figure
    from spcoae_torch.exploration.replay import replay_run

    replayed = replay_run(args.run, args.step)
    explorer, n = replayed.explorer, replayed.step
    scores = replayed.scores()
    title = f"{explorer.env.name}, {replayed.config.planner.name}, step {n} of {replayed.logged}"
    line = f"{args.run}: step {n} of {replayed.logged}"
    if scores is not None:
        aris = (
            f"ARI C {scores['ari_C']:.3f} (padded {scores['ari_C_padded']:.3f}), "
            f"i {scores['ari_i']:.3f} (padded {scores['ari_i_padded']:.3f})"
        )
        title += f"\n{aris}"
        line += f", {aris}"
    occupied = explorer.filter.occupied()
    best = heaviest_particle(explorer.filter)
    line += (
        f"; best particle: {int(occupied['concepts'][best])} concepts, "
        f"{int(occupied['positions'][best])} position distributions"
    )
    out = args.out if args.out is not None else Path(args.run) / f"step-{n}.png"
    figure = learned_figure(explorer, title)
    save_figure(figure, out, dpi=110)
    plt.close(figure)
    print(line)
    print(
        f"checked: the log replayed to step {replayed.checkpoint_step} gives the particles of "
        "checkpoint.pt"
    )
    print(f"wrote {out}")
    return 0
