"""``spcoae exp2``: the paper's Experiment II (sentences, revisits, 100 steps)."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from spcoae_torch.cli.options import (
    INTERRUPTED,
    add_backend,
    add_run_settings,
    add_threads,
    apply_data_root,
    apply_threads,
    backend_of,
    density_of,
)
from spcoae_torch.envs import MODES
from spcoae_torch.errors import UserError
from spcoae_torch.planners.information_gain import FORMS


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "exp2",
        help="Experiment II: a person answers with sentences, revisits, 100 steps",
        description="Experiment II of the paper on the built-in six-area flat (or --home): "
        "each candidate is answered with its own real sentence about the room, revisits are "
        "allowed, Experiment II's hyperparameters. Writes learning.png (steps 5, 20, 25, 80), "
        "ig.png, pmi.json, experiment2.json and all of explore's outputs. With --backend ray the "
        "whole run is one Ray task (not retried: the run cannot resume).",
    )
    p.add_argument("--home", default="flat6", help="environment spec (default: flat6)")
    p.add_argument("--mode", default="grid", choices=MODES)
    p.add_argument(
        "--sentences",
        type=Path,
        default=None,
        help="the room-sentence corpus folder or JSON file (default: "
        "$SPCOAE_SENTENCES or ../shared/datasets/room_sentences)",
    )
    p.add_argument("--steps", type=int, default=100)
    p.add_argument("--planner", default="ig", help="ig or ig-cost (any planner name works)")
    p.add_argument("--ig-form", dest="ig_form", choices=FORMS, default="paper")
    p.add_argument("--particles", type=int, default=1000)
    p.add_argument("--pseudo", type=int, default=10)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--seeds",
        type=int,
        default=None,
        help="run N seeds (--seed, --seed + 1, ...) into OUT/seed-<s> and write OUT/seeds.json "
        "with their means and spreads, OUT/curves.csv and OUT/curves.png with their per-step "
        "curves (default: one run into OUT)",
    )
    p.add_argument(
        "--modality",
        dest="modalities",
        action="append",
        default=[],
        metavar="NAME[:KEY=VALUE]...",
        help="add a modality to position + words, repeatable: embedding (the sentence's "
        "all-MiniLM-L6-v2 embedding, PCA fitted on --sentences; options dim, kappa0, nu0, "
        "within, e.g. embedding:dim=4; needs pip install -e '.[language]'; with the IG, "
        "--set planner.sampler=pooled keeps a decision near the time without it)",
    )
    p.add_argument(
        "--no-words",
        dest="words",
        action="store_false",
        help="withhold the bag of words: the robot hears only what --modality adds (e.g. "
        "--modality embedding --no-words: position + embedding)",
    )
    p.add_argument(
        "--stop-below",
        dest="stop_below",
        type=float,
        default=None,
        help="IG threshold of the stopping rule (default: 10%% of the largest IG seen so far)",
    )
    p.add_argument(
        "--revisit-sentence",
        dest="revisit",
        choices=["same", "new"],
        default="same",
        help="what a revisited candidate says: its own sentence again (default, "
        "the paper's 'a different sentence for each candidate point') or a new one",
    )
    add_threads(p)
    p.add_argument("--overwrite", action="store_true")
    p.add_argument("--quiet", action="store_true")
    p.add_argument("--out", type=Path, required=True)
    add_backend(p)
    add_run_settings(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from spcoae_torch.experiments.exp2 import run_experiment2, run_seeds

    backend = backend_of(args)
    apply_threads(args)  # with --backend ray the task sets its own (--threads, default 1)
    apply_data_root(args)
    if args.seeds is not None and args.seeds < 1:
        raise UserError(f"--seeds must be >= 1, got {args.seeds}")
    if args.stop_below is not None and not math.isfinite(args.stop_below):
        raise UserError(f"--stop-below must be a finite number, got {args.stop_below}")
    if args.sentences is not None:  # named: never replaced by the built-in sentences
        from spcoae_torch.language.sentences import corpus_file

        where = corpus_file(args.sentences)
        if not where.is_file():  # checked here too: before a Ray task starts
            raise UserError(f"--sentences: the room-sentence corpus is not at {where}")
    options = dict(
        home=args.home,
        mode=args.mode,
        sentences=args.sentences,
        steps=args.steps,
        planner=args.planner,
        ig_form=args.ig_form,
        particles=args.particles,
        pseudo=args.pseudo,
        stop_below=args.stop_below,
        revisit=args.revisit,
        modalities=args.modalities,
        words=args.words,
        overwrite=args.overwrite,
        progress=not args.quiet,
        settings=args.settings,
        density=density_of(args),
        threads=args.threads,
        **backend,
    )
    try:
        if args.seeds is not None:
            summary = run_seeds(args.out, range(args.seed, args.seed + args.seeds), **options)
            print(
                f"{args.out}: {args.seeds} seeds, ari_C_padded "
                f"{_spread(summary['ari_C_padded'])}, ari_i_padded "
                f"{_spread(summary['ari_i_padded'])}, bathroom and toilet apart in "
                f"{summary['apart_seeds']}"
            )
            return 0
        result = run_experiment2(args.out, seed=args.seed, **options)
    except KeyboardInterrupt:
        return INTERRUPTED
    print(
        f"{args.out}: steps={result['steps']}, ari_C_padded={result['ari_C_padded']:.3f}, "
        f"ari_i_padded={result['ari_i_padded']:.3f}, vocabulary={result['vocabulary']}, "
        f"stopping_step={result['stopping_step']}, apart={result['apart']}"
    )
    return 0


def _spread(stat: dict) -> str:
    """``mean ± std`` of a :func:`run_seeds` entry."""
    std = "" if stat["std"] is None else f" ± {stat['std']:.3f}"
    return f"{stat['mean']:.3f}{std}"
