"""``spcoae explore``: a robot explores a home with a planner and learns its places."""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import shlex
import signal
import sys
from collections.abc import Iterator
from pathlib import Path

from spcoae_torch.cli.options import add_threads, apply_threads
from spcoae_torch.cli.run_options import add_run_arguments, given_settings, run_config_from_args
from spcoae_torch.errors import UserError


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "explore",
        help="explore a home actively and learn its spatial concepts",
        description="A robot chooses where to go next, asks 'What kind of place is this?' "
        "there and learns from the answer (SpCoAE). Defaults are the paper's Experiment I "
        "settings on the built-in home.",
    )
    add_run_arguments(p)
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
        help="ask a person at the terminal at each destination (the same as --teacher prompt; "
        "at the prompt: skip, quit, help); with --resume, switch a simulated run to a person",
    )
    p.add_argument("--no-tensorboard", dest="tensorboard", action="store_false")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_threads(p)
    p.set_defaults(func=run, parser=p)


def _default_out(env: str, planner: str, seed: int) -> Path:
    path = Path(env.rstrip("/"))
    name = (path.stem if path.suffix in (".yaml", ".yml") else path.name).replace(":", "-")
    return Path("runs") / f"{name}-{planner}-seed{seed}"


class Terminated(Exception):
    """SIGTERM (a supervisor stopping the robot's software): the run stops as at Ctrl-C,
    releasing its folder's lock on the way out."""


@contextlib.contextmanager
def _sigterm_raises() -> Iterator[None]:
    """While the run lasts, SIGTERM raises :class:`Terminated` (in the main thread only)."""

    def stop(signum, frame):
        raise Terminated()

    try:
        previous = signal.signal(signal.SIGTERM, stop)
    except ValueError:  # not the main thread: leave signals alone
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def resume_command(out: Path) -> str:
    """The command that continues the run stored in ``out``."""
    return f"spcoae explore --resume {shlex.quote(str(out))}"


def run(args: argparse.Namespace) -> int:
    from spcoae_torch.exploration.interactive import QuitRequested
    from spcoae_torch.exploration.session import explore

    apply_threads(args)
    teacher = "prompt" if args.interactive else getattr(args, "run:teacher")
    steps = getattr(args, "run:steps")
    if args.resume is not None:
        given = sorted(set(given_settings(args)) - {"--steps", "--teacher"})
        if args.out is not None:  # the run stays in its own folder
            given.append("--out")
        if args.overwrite:
            given.append("--overwrite")
        if given:
            raise UserError(
                f"--resume continues a stored run with its own settings; drop {', '.join(given)}"
            )
        out, resume, config = args.resume, True, None
    else:
        try:
            config = run_config_from_args(args)
            if teacher is not None:
                config = dataclasses.replace(config, teacher=teacher)
        except (UserError, ValueError) as error:
            args.parser.error(str(error))  # usage and one line, exit 2
        out = args.out or _default_out(config.env.name, config.planner.name, config.seed)
        resume = False
    try:
        with _sigterm_raises():
            summary = explore(
                out,
                config,
                resume=resume,
                overwrite=args.overwrite,
                progress=not args.quiet,
                tensorboard=args.tensorboard,
                steps=steps if resume else None,
                switch_teacher=teacher if resume else None,
            )
    except QuitRequested as stop:
        print(
            f"stopped after step {stop.steps} of {stop.total}; everything is saved in {out}. "
            f"Continue with: {resume_command(out)}"
        )
        return 0
    except KeyboardInterrupt:
        print(f"\ninterrupted: continue with {resume_command(out)}")
        return 130
    except Terminated:
        print(f"terminated: continue with {resume_command(out)}", file=sys.stderr)
        return 143
    keys = (
        "steps",
        "ari_C_padded",
        "ari_i_padded",
        "nms_C",
        "lsr_C",
        "travel_cells_per_step",
        "seconds_per_step",
    )
    shown = [k for k in keys if k in summary]  # no ARI without a ground truth
    line = ", ".join(
        f"{k}={summary[k]:.3g}" if isinstance(summary[k], float) else f"{k}={summary[k]}"
        for k in shown
    )
    if summary.get("ground_truth") is not True:
        line += f" (ground truth: {summary['ground_truth']})"
    print(f"{out}: {line}")
    return 0
