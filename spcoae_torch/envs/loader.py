"""One entry point for every kind of environment: ``load_environment(spec)``."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from spcoae_torch.envs.environment import Environment
from spcoae_torch.envs.errors import EnvError
from spcoae_torch.envs.generator import generate_flat6, generate_home, generate_office
from spcoae_torch.envs.rosmap import load_ros_environment
from spcoae_torch.envs.sigverse import is_home_folder, load_sigverse
from spcoae_torch.paths import data_root_search, sigverse_root

#: What :func:`load_environment` accepts, for messages and ``--help``.
SPEC_HELP = (
    "default, default:SEED (a generated home), flat6[:SEED] (a generated six-area flat, as in "
    "Experiment II), office[:SEED] (a generated office floor), a ROS map YAML, a SIGVerse home "
    "folder, or a home's name (e.g. 3LDK_01) under the SIGVerse root"
)
_ROS_KEYS = ("labels", "spacing", "clearance", "start")
_SIGVERSE_KEYS = ("spacing", "clearance", "start", "x_offset")
_GENERATED_KEYS = ("n_rooms", "resolution", "furniture")
#: The options of each generated layout (the six-area flat has a fixed set of areas).
_LAYOUT_KEYS = {
    "default": _GENERATED_KEYS,
    "office": _GENERATED_KEYS,
    "flat6": ("resolution", "furniture"),
}
_MAKERS = {"default": generate_home, "office": generate_office, "flat6": generate_flat6}
_ENV_KEYS = ("spacing", "clearance", "start")


def load_environment(
    spec: str | Path, mode: str = "grid", data_root: str | Path | None = None, **kw: Any
) -> Environment:
    """Build an environment from a spec.

    Args:
        spec: ``default`` (the generated home of seed 0), ``default:SEED``, ``flat6[:SEED]``
            (the six-area flat of Experiment II), ``office[:SEED]``, a ROS map YAML
            (``labels=`` gives its labels file), a SIGVerse home folder, or the name of a home
            under ``data_root``.
        mode: ``grid`` (Experiment I: unique place names), ``spoken`` (the recorded words) or
            ``teaching`` (SIGVerse only: the teaching positions are the candidates).
        data_root: the SIGVerse folder for homes given by name (default: ``$SPCOAE_SIGVERSE``
            or ``../shared/datasets/sigverse_3ldk``).
        **kw: ``spacing``, ``clearance``, ``start`` for all; ``labels`` for a ROS map;
            ``x_offset`` for SIGVerse; ``n_rooms``, ``resolution``, ``furniture`` for
            generated layouts (``flat6``: ``resolution`` and ``furniture``).

    Raises:
        EnvError: an unknown spec or option, or bad input (a subclass names the file).
    """
    text = str(spec).strip()
    head, _, tail = text.partition(":")
    if head in _MAKERS and not Path(text).exists():
        keys = _LAYOUT_KEYS[head]
        _check_keys(kw, keys + _ENV_KEYS, text)
        if mode not in ("grid", "spoken"):
            raise EnvError(f"a generated layout supports the modes grid and spoken, not {mode!r}")
        seed = _seed(tail, text) if tail else 0
        layout = _MAKERS[head](seed, **{k: kw[k] for k in keys if k in kw})
        return layout.environment(**{k: kw[k] for k in _ENV_KEYS if k in kw})
    path = Path(text)
    if path.suffix.lower() in (".yaml", ".yml"):
        _check_keys(kw, _ROS_KEYS, text)
        return load_ros_environment(path, mode=mode, **kw)
    root = Path(data_root) if data_root is not None else sigverse_root()
    if path.is_dir() or (root / text).is_dir():
        folder = path if path.is_dir() else root / text
        if not is_home_folder(folder):
            raise EnvError(f"{folder}: not a SIGVerse home folder (no map/ and position/)")
        _check_keys(kw, _SIGVERSE_KEYS, text)
        return load_sigverse(folder, mode=mode, **kw)
    raise EnvError(
        f"unknown environment {text!r}: expected {SPEC_HELP} (SIGVerse homes by name in "
        f"{root}; {data_root_search()})"
    )


def _seed(text: str, spec: str) -> int:
    try:
        seed = int(text)
    except ValueError:
        raise EnvError(f"{spec!r}: the seed after ':' must be an integer >= 0") from None
    if seed < 0:
        raise EnvError(f"{spec!r}: the seed after ':' must be an integer >= 0")
    return seed


def _check_keys(kw: dict[str, Any], allowed: tuple[str, ...], spec: str) -> None:
    unknown = sorted(set(kw) - set(allowed))
    if unknown:
        raise EnvError(
            f"{spec}: unknown option(s) {', '.join(unknown)} (this kind takes: "
            f"{', '.join(allowed)})"
        )
