"""``spcoae what RUN X Y``: what is the place at (X, Y)? Words, concept, position (JSON)."""

from __future__ import annotations

import argparse

from spcoae_torch.cli.concepts_common import add_source, print_json


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``what`` subcommand."""
    parser = subparsers.add_parser(
        "what",
        help="what the place at X Y is: its words with p(S | x) and PMI, its concept (JSON)",
        description="p(S | x) = sum_C p(C | x) W_C(S), p(C | x) proportional to pi_C sum_i "
        "phi_Ci N(x | mu_i, Sigma_i), under the learned concepts: prints as JSON the words "
        "with their probabilities and PMI log p(s | x) - log p(s), the concepts and the "
        "position distributions at the point.",
    )
    add_source(parser)
    parser.add_argument("x", metavar="X", type=float, help="x in metres, in the map frame")
    parser.add_argument("y", metavar="Y", type=float, help="y in metres, in the map frame")
    parser.add_argument("--top", type=int, default=5, help="words listed (%(default)s)")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Answer and print the JSON."""
    from spcoae_torch.concepts.export import open_concept_map

    concept_map = open_concept_map(args.run, args.particle)
    print_json(concept_map.what((args.x, args.y), top=args.top).to_dict())
    return 0
