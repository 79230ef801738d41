"""Options shared by several subcommands."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from spcoae_torch.errors import UserError

#: The suffixes of a concept-map file (:func:`document_path`).
DOCUMENT_SUFFIXES = (".yaml", ".yml", ".json")


def picture_path(text: str) -> Path:
    """``--out`` of a picture (argparse ``type``): a suffix matplotlib can write (``.png``,
    ``.pdf``, ``.svg``, ...); the command makes its folder when it writes it."""
    from matplotlib.figure import Figure

    path = Path(text)
    formats = Figure().canvas.get_supported_filetypes()
    if path.suffix.lower().lstrip(".") not in formats:
        suffixes = ", ".join(f".{name}" for name in sorted(formats))
        raise argparse.ArgumentTypeError(f"{text}: a picture's name ends in one of {suffixes}")
    return path


def document_path(text: str) -> Path:
    """``--out`` of a concept map (argparse ``type``): ``.yaml``/``.yml`` (YAML) or ``.json``
    (its folder is made when it is written)."""
    path = Path(text)
    if path.suffix.lower() not in DOCUMENT_SUFFIXES:
        raise argparse.ArgumentTypeError(
            f"{text}: a concept map's name ends in {', '.join(DOCUMENT_SUFFIXES)}"
        )
    return path


def save_figure(figure: Any, path: Path, **options: Any) -> None:
    """``figure.savefig(path)`` into a folder made if need be."""
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, **options)


def add_threads(parser: argparse.ArgumentParser) -> None:
    """``--threads N|auto``: torch's CPU threads for this process (:mod:`spcoae_torch.threads`)."""
    parser.add_argument(
        "--threads",
        default=None,
        metavar="N|auto",
        help="torch CPU threads: a number, or auto (before each decision and update, the cores "
        "no other process is running on); default $SPCOAE_THREADS, else torch's (one per core)",
    )


def apply_threads(args: argparse.Namespace) -> None:
    """Set the process's thread policy from ``--threads`` or ``$SPCOAE_THREADS``
    (``UserError`` for anything but a positive integer or ``auto``)."""
    from spcoae_torch import threads

    threads.configure(args.threads)


def add_backend(parser: argparse.ArgumentParser) -> None:
    """``--backend local|ray``, ``--address`` and ``--gpus-per-run``: where the runs execute
    (:mod:`spcoae_torch.experiments.backends`)."""
    parser.add_argument(
        "--backend",
        choices=("local", "ray"),
        default="local",
        help="where the runs execute: local (this machine's processes, the default) or ray (one "
        "Ray task per run; needs pip install -e '.[ray]')",
    )
    parser.add_argument(
        "--address",
        default=None,
        metavar="ADDR",
        help="with --backend ray: the Ray cluster to use, auto (the one this machine belongs "
        "to, or $RAY_ADDRESS), ray://HOST:10001 (Ray Client) or HOST:6379; default: a private "
        "Ray instance on this machine. --out must then be a path every node can write (a "
        "shared file system)",
    )
    parser.add_argument(
        "--gpus-per-run",
        dest="gpus_per_run",
        type=float,
        default=0.0,
        metavar="F",
        help="with --backend ray: the GPUs each run reserves (a fraction such as 0.25 shares "
        "one GPU between four runs; use with --device cuda); default 0",
    )


def backend_of(args: argparse.Namespace) -> dict[str, Any]:
    """The backend keywords of ``run_exp1``/``run_prelim`` from the parsed options, checked
    (Ray missing, --address without --backend ray, ...) before anything starts."""
    from spcoae_torch.experiments.backends import check_backend

    if not getattr(args, "aggregate_only", False):  # aggregating alone runs nothing
        check_backend(args.backend, args.address, args.gpus_per_run)
    if args.gpus_per_run and getattr(args, "device", "cuda") == "cpu":
        raise UserError("--gpus-per-run reserves GPUs that --device cpu would not use")
    return {"backend": args.backend, "address": args.address, "gpus_per_run": args.gpus_per_run}


INTERRUPTED = 130  # the exit status of a sweep stopped by Ctrl-C (128 + SIGINT)


def add_run_settings(parser: argparse.ArgumentParser) -> None:
    """``--spacing``/``--clearance`` (the candidate lattice), ``--set PATH=VALUE`` (any field
    of every run's configuration) and ``--data-root``."""
    parser.add_argument(
        "--spacing",
        type=float,
        default=None,
        metavar="M",
        help="candidate lattice step in metres (default: the paper's 0.8)",
    )
    parser.add_argument(
        "--clearance",
        type=float,
        default=None,
        metavar="M",
        help="free space needed around a candidate in metres (default: the paper's 0.5)",
    )
    parser.add_argument(
        "--set",
        dest="settings",
        action="append",
        default=[],
        metavar="PATH=VALUE",
        help="set a field of every run's configuration, e.g. hyper.alpha=0.5 or "
        "filter.resampling=systematic (repeatable; see spcoae explore --help)",
    )
    parser.add_argument(
        "--data-root",
        dest="data_root",
        default=None,
        metavar="DIR",
        help="the shared data root (datasets/sigverse_3ldk, datasets/room_sentences); default "
        "$SPCOAE_DATA, or ../shared in a source checkout",
    )


def density_of(args: argparse.Namespace) -> Any:
    """The :class:`~spcoae_torch.experiments.homes.Density` of ``--spacing``/``--clearance``."""
    from spcoae_torch.experiments.homes import Density

    default = Density()
    density = Density(
        args.spacing if args.spacing is not None else default.spacing,
        args.clearance if args.clearance is not None else default.clearance,
    )
    if density.spacing <= 0 or density.clearance <= 0:
        raise UserError(f"--spacing and --clearance must be > 0, got {density}")
    return density


def apply_data_root(args: argparse.Namespace) -> None:
    """Use ``--data-root`` (if given) for the SIGVerse homes and the sentence corpus."""
    if args.data_root is not None:
        from spcoae_torch.paths import set_data_root

        set_data_root(args.data_root)


def add_sweep(parser: argparse.ArgumentParser, *, aggregate_help: str | None = None) -> None:
    """The options a sweep (``exp1``, ``prelim``) ends with: ``--workers``, ``--threads``,
    ``--device``, ``--out``, ``--aggregate-only`` (its help ``aggregate_help``),
    ``--no-pictures``, ``--quiet``, then :func:`add_backend` and :func:`add_run_settings`."""
    parser.add_argument(
        "--workers",
        type=int,
        default=None,
        help="runs at once: local processes (default 1); with --backend ray the CPUs of the "
        "private Ray instance (default: all) or, with --address, a cap (default: none)",
    )
    parser.add_argument(
        "--threads", type=int, default=1, help="torch threads per process (default 1)"
    )
    parser.add_argument("--device", default="cpu", help="cpu or cuda (default cpu)")
    parser.add_argument("--out", type=Path, required=True, help="the experiment's folder")
    parser.add_argument("--aggregate-only", action="store_true", help=aggregate_help)
    parser.add_argument("--no-pictures", dest="pictures", action="store_false")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    add_backend(parser)
    add_run_settings(parser)


def check_counts(args: argparse.Namespace) -> None:
    """Refuse non-positive counts before anything starts."""
    for name in ("trials", "workers", "threads", "particles", "pseudo", "steps"):
        value = getattr(args, name, None)
        if value is not None and value < 1:
            raise UserError(f"--{name} must be >= 1, got {value}")


def sweep_of(args: argparse.Namespace) -> dict[str, Any]:
    """The keywords of ``run_exp1``/``run_prelim`` that :func:`add_sweep` adds (``workers``,
    ``threads``, ``device``, ``progress``, ``aggregate_only``, ``pictures``, ``settings``,
    ``density`` and :func:`backend_of`'s), after :func:`check_counts`, the backend's check and
    :func:`apply_data_root`: ``UserError`` before anything starts."""
    from spcoae_torch.exploration.config import check_device

    check_counts(args)
    try:
        check_device(args.device)
    except ValueError as error:
        raise UserError(str(error)) from None
    backend = backend_of(args)
    apply_data_root(args)
    return {
        "workers": args.workers,
        "threads": args.threads,
        "device": args.device,
        "progress": not args.quiet,
        "aggregate_only": args.aggregate_only,
        "pictures": args.pictures,
        "settings": args.settings,
        "density": density_of(args),
        **backend,
    }
