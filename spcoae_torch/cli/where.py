"""``spcoae where RUN WORDS... [--out FILE.png]``: where would a person mean by these words?"""

from __future__ import annotations

import argparse
import sys

from spcoae_torch.cli.concepts_common import add_source, print_json
from spcoae_torch.cli.options import picture_path, save_figure


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``where`` subcommand."""
    parser = subparsers.add_parser(
        "where",
        help="where the words mean: a goal point on the map and the best candidates (JSON)",
        description="p(x | S) = sum_C p(C | S) sum_i p(i | C) N(x | mu_i, Sigma_i) under the "
        "learned concepts (posterior means): prints as JSON the goal (the mode of p(x | S) "
        "on a free cell the robot can reach), the best candidate points with their "
        "probabilities and the concept used.",
    )
    add_source(parser)
    parser.add_argument("words", metavar="WORD", nargs="+", help="the words heard (a bag)")
    parser.add_argument("--top", type=int, default=5, help="candidates listed (%(default)s)")
    parser.add_argument("--out", type=picture_path, help="also draw p(x | S) over the map (PNG...)")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Answer, print the JSON, draw it if asked."""
    from spcoae_torch.concepts.export import open_concept_map

    concept_map = open_concept_map(args.run, args.particle)
    answer = concept_map.where(args.words, top=args.top)
    print_json(answer.to_dict())
    if args.out is not None:
        import matplotlib.pyplot as plt

        from spcoae_torch.concepts.pictures import where_figure

        figure = where_figure(concept_map, answer)
        save_figure(figure, args.out, dpi=110)
        plt.close(figure)
        print(f"wrote {args.out}", file=sys.stderr)
    return 0
