"""``spcoae export RUN [--out FILE] [--particle best|weighted]``: a run's concept map."""

from __future__ import annotations

import argparse
from pathlib import Path

from spcoae_torch.cli.options import document_path
from spcoae_torch.exploration.learned import PARTICLES


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``export`` subcommand."""
    parser = subparsers.add_parser(
        "export",
        help="write what a run learned as a concept map (YAML, docs/concept_map.md)",
        description="Write the concept map of a run (its last checkpoint): the map, and per "
        "concept its weight, its words (probability, PMI) and its position distributions "
        "(weight, mean, covariance in metres). Format: docs/concept_map.md.",
    )
    parser.add_argument("run", metavar="RUN", help="the run folder")
    parser.add_argument(
        "--out",
        type=document_path,
        help="the file to write: .yaml, or .json for the same document as JSON (default: "
        "RUN/concepts.yaml, or RUN/concepts-weighted.yaml with --particle weighted)",
    )
    parser.add_argument(
        "--particle",
        choices=PARTICLES,
        default="best",
        help="the best particle, or every distinct particle with its weight (default: %(default)s)",
    )
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Build the map from the run's particles, write it, print what it holds."""
    from spcoae_torch.concepts.export import run_concept_map

    concept_map = run_concept_map(args.run, args.particle)
    name = "concepts.yaml" if args.particle == "best" else "concepts-weighted.yaml"
    out = args.out if args.out is not None else Path(args.run) / name
    concept_map.save(out)
    doc = concept_map.document
    source = doc["source"]
    observed = [c for c in doc["concepts"] if c["observations"] > 0]
    positions = [p for p in doc["position_distributions"] if p["observations"] > 0]
    which = (
        "the best particle"
        if args.particle == "best"
        else f"{source['particles']} distinct particles, weighted"
    )
    print(
        f"{args.run} at step {source['step']} ({which}): {len(observed)} concepts, "
        f"{len(positions)} position distributions, {len(doc['vocabulary'])} words"
    )
    if args.particle == "best":
        means = {p["id"]: p["mean"] for p in positions}
        for c in sorted(observed, key=lambda c: -c["weight"]):
            top = c["words"][0]
            links = [
                link for link in c["positions"] if link["id"] in means and link["weight"] > 0.5
            ]
            at = ", ".join(
                f"({means[link['id']][0]:.2f}, {means[link['id']][1]:.2f})" for link in links
            )
            print(
                f"  C={c['id']}: weight {c['weight']:.3f}, {top['word']} "
                f"({top['probability']:.2f}), at {at or '-'}"
            )
    print(f"wrote {out}")
    return 0
