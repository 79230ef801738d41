"""``spcoae show-env ENV --out FILE.png``: draw an environment and print its summary."""

from __future__ import annotations

import argparse
import warnings
from pathlib import Path

from spcoae_torch.cli.options import picture_path
from spcoae_torch.envs import MODES
from spcoae_torch.envs.loader import SPEC_HELP, load_environment


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``show-env`` subcommand."""
    parser = subparsers.add_parser(
        "show-env",
        help="draw an environment: the map, the candidates coloured by place, the place names",
        description="Draw an environment and print its summary. ENV is " + SPEC_HELP + ".",
    )
    parser.add_argument(
        "env",
        metavar="ENV",
        help="the environment (default: %(default)s)",
        nargs="?",
        default="default",
    )
    parser.add_argument(
        "--out", required=True, type=picture_path, help="the picture to write (PNG...)"
    )
    parser.add_argument(
        "--mode",
        choices=MODES,
        default="grid",
        help="grid (unique place names), spoken (recorded words) or teaching "
        "(SIGVerse teaching positions as the candidates)",
    )
    parser.add_argument("--labels", type=Path, help="labels file of a ROS map YAML")
    parser.add_argument(
        "--data-root",
        type=Path,
        help="the SIGVerse 3LDK folder (default: $SPCOAE_SIGVERSE or "
        "../shared/datasets/sigverse_3ldk)",
    )
    parser.add_argument("--spacing", type=float, help="candidate lattice step in m (0.8)")
    parser.add_argument("--clearance", type=float, help="candidate clearance in m (0.5)")
    parser.add_argument(
        "--start",
        type=float,
        nargs=2,
        metavar=("X", "Y"),
        help="where the robot starts (default: the first candidate)",
    )
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Load, draw, save, print the summary."""
    from spcoae_torch.envs.render import render_environment

    options: dict[str, object] = {}
    for key in ("labels", "spacing", "clearance", "start"):
        value = getattr(args, key)
        if value is not None:
            options[key] = value
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env = load_environment(args.env, mode=args.mode, data_root=args.data_root, **options)
    points = env.info.get("teaching_positions")
    render_environment(
        env,
        args.out,
        points=points if args.mode != "teaching" else None,
        point_places=env.info.get("teaching_places"),
    )
    print(env.summary())
    for warning in caught:
        print(f"note: {warning.message}")
    print(f"wrote {args.out}")
    return 0
