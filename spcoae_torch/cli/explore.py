"""``spcoae explore``: a robot explores a home with a planner and learns its places."""

from __future__ import annotations

import argparse
from pathlib import Path

from spcoae_torch.cli.options import add_threads, apply_threads
from spcoae_torch.errors import UserError


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "explore",
        help="explore a home actively and learn its spatial concepts",
        description="A robot chooses where to go next, asks 'What kind of place is this?' "
        "there and learns from the answer (SpCoAE). Defaults are the paper's Experiment I "
        "settings on the built-in home.",
    )
    p.add_argument(
        "--env",
        default=None,
        help="default, default:SEED, a ROS map YAML or a SIGVerse home folder (default: default)",
    )
    p.add_argument(
        "--mode",
        choices=["grid", "spoken", "teaching"],
        default=None,
        help="SIGVerse mode (default: grid)",
    )
    p.add_argument(
        "--planner",
        default=None,
        help="ig, ig-cost, entropy, entropy-cost, random, nearest, ig-min (default: ig-cost)",
    )
    p.add_argument(
        "--ig-form",
        dest="ig_form",
        choices=["paper", "conditional", "bayes"],
        default=None,
        help="which IG estimator (default: paper)",
    )
    p.add_argument(
        "--ig-sampler",
        dest="ig_sampler",
        choices=["auto", "component", "support", "pooled"],
        default=None,
        help="how the IG draws pseudo-observations (default auto; pooled: J per distinct slot, "
        "shared by the candidates, for modalities without a finite support such as vision)",
    )
    p.add_argument(
        "--steps",
        type=int,
        default=None,
        help="steps T (default: every candidate once; 100 with --revisits)",
    )
    p.add_argument("--particles", type=int, default=None, help="particles R (default 1000)")
    p.add_argument("--pseudo", type=int, default=None, help="pseudo-observations J (default 10)")
    p.add_argument(
        "--eta", type=float, default=None, help="travel-cost weight per cell (default 0.005)"
    )
    p.add_argument("--seed", type=int, default=None, help="random seed (default 0)")
    p.add_argument("--device", default=None, help="cpu or cuda (default cpu)")
    p.add_argument(
        "--hyper",
        choices=["experiment1", "experiment2"],
        default=None,
        help="hyperparameter set (default: experiment1)",
    )
    p.add_argument(
        "--revisits",
        action="store_true",
        default=None,
        help="allow revisiting candidates (Experiment II)",
    )
    p.add_argument(
        "--stop-below",
        dest="stop_below",
        type=float,
        default=None,
        help="stop once the largest IG stays below this for --patience steps",
    )
    p.add_argument("--patience", type=int, default=None)
    p.add_argument(
        "--modality",
        dest="modalities",
        action="append",
        default=None,
        metavar="NAME",
        help="add an optional modality to position + words: NAME[:KEY=VALUE]..., e.g. vision "
        "(SIGVerse teaching mode's image features) or vision:total=0.25 (lighter images); "
        "repeatable",
    )
    p.add_argument("--checkpoint-every", dest="checkpoint_every", type=int, default=None)
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        help="output folder (default: runs/<env>-<planner>-seed<S>)",
    )
    p.add_argument(
        "--resume", type=Path, default=None, metavar="DIR", help="continue the run stored in DIR"
    )
    p.add_argument("--overwrite", action="store_true", help="replace a run stored in --out")
    p.add_argument(
        "--interactive",
        action="store_true",
        help="ask a person at the terminal at each destination",
    )
    p.add_argument("--no-tensorboard", dest="tensorboard", action="store_false")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_threads(p)
    p.set_defaults(func=run)


OPTION_KEYS = (
    "env",
    "mode",
    "planner",
    "ig_form",
    "ig_sampler",
    "steps",
    "particles",
    "pseudo",
    "eta",
    "seed",
    "device",
    "hyper",
    "revisits",
    "stop_below",
    "patience",
    "checkpoint_every",
    "modalities",
)


def run(args: argparse.Namespace) -> int:
    from spcoae_torch.exploration.session import configure, explore

    apply_threads(args)

    options = {k: getattr(args, k) for k in OPTION_KEYS if getattr(args, k) is not None}
    if args.resume is not None:
        given = sorted(set(options) - {"steps"})
        if given:
            raise UserError(
                f"--resume continues a stored run with its own settings; drop "
                f"{', '.join('--' + k.replace('_', '-') for k in given)}"
            )
        out, resume = args.resume, True
    else:
        config = configure(**options)
        env = Path(config["env"].rstrip("/"))
        name = (env.stem if env.suffix in (".yaml", ".yml") else env.name).replace(":", "-")
        out = args.out or Path("runs") / f"{name}-{config['planner']}-seed{config['seed']}"
        resume = False
    teacher = None
    if args.interactive and options.get("modalities"):
        raise UserError(
            "--interactive asks a person for words only; drop --modality "
            f"{' '.join(options['modalities'])}"
        )
    if args.interactive:
        from spcoae_torch.exploration.interactive import PromptTeacher as teacher
    try:
        summary = explore(
            out,
            options,
            resume=resume,
            overwrite=args.overwrite,
            teacher=teacher,
            progress=not args.quiet,
            tensorboard=args.tensorboard,
        )
    except KeyboardInterrupt:
        print(f"\ninterrupted: continue with spcoae explore --resume {out}")
        return 130
    keys = (
        "steps",
        "ari_C_padded",
        "ari_i_padded",
        "nms_C",
        "lsr_C",
        "travel_cells_per_step",
        "seconds_per_step",
    )
    print(
        f"{out}: "
        + ", ".join(
            f"{k}={summary[k]:.3g}" if isinstance(summary[k], float) else f"{k}={summary[k]}"
            for k in keys
        )
    )
    return 0
