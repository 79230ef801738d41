"""Which homes an experiment runs on: ``--homes`` resolved into environment specs.

``--homes`` is a comma-separated list of items, each one of:

- a folder of SIGVerse homes (e.g. ``../shared/datasets/sigverse_3ldk``): every home in it;
- a SIGVerse home folder, or a home's name under the SIGVerse root (``3LDK_05``);
- ``default:N``: N generated homes, ``default:0`` ... ``default:N-1``;
- ``home=SPEC``: one environment spec of :func:`spcoae_torch.envs.load_environment` as it is
  (``home=default:11`` for the generated home of seed 11, ``home=flat6:2``, a ROS map YAML).
"""

from __future__ import annotations

import re
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from spcoae_torch.envs import (
    DEFAULT_CLEARANCE,
    DEFAULT_SPACING,
    EnvError,
    Environment,
    EnvironmentWarning,
    home_folders,
    load_environment,
)
from spcoae_torch.envs.sigverse import is_home_folder
from spcoae_torch.errors import UserError
from spcoae_torch.paths import sigverse_root


@dataclass(frozen=True)
class Home:
    """One home: ``name`` names its folder of runs, ``spec`` is what the runs load."""

    name: str
    spec: str


def safe_name(spec: str) -> str:
    """A folder name for an environment spec: ``default:11`` -> ``default-11``."""
    text = Path(spec).stem if spec.lower().endswith((".yaml", ".yml")) else Path(spec).name
    return re.sub(r"[^A-Za-z0-9_.-]+", "-", text.replace(":", "-")).strip("-.") or "home"


def resolve_homes(text: str | Path) -> list[Home]:
    """The homes an ``--homes`` value names (see the module docstring); repeats refused."""
    homes: list[Home] = []
    for item in str(text).split(","):
        item = item.strip()
        if item:
            homes.extend(_resolve_item(item))
    if not homes:
        raise UserError(f"--homes {text!r} names no home")
    names = [h.name for h in homes]
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise UserError(f"--homes names these homes twice: {repeated}")
    return homes


def _resolve_item(item: str) -> list[Home]:
    if item.startswith("home="):
        spec = item[len("home=") :]
        return [Home(safe_name(spec), spec)]
    match = re.fullmatch(r"default:(\d+)", item)
    if match:
        count = int(match.group(1))
        if count < 1:
            raise UserError(f"--homes {item}: give at least one generated home")
        return [Home(f"default-{seed}", f"default:{seed}") for seed in range(count)]
    path = Path(item)
    if not path.is_dir() and (sigverse_root() / item).is_dir():
        path = sigverse_root() / item
    if path.is_dir():
        if is_home_folder(path):
            return [Home(path.name, str(path))]
        found = home_folders(path)
        if not found:
            raise UserError(f"--homes {item}: the folder holds no SIGVerse home")
        return [Home(p.name, str(p)) for p in found]
    return [Home(safe_name(item), item)]  # another spec (flat6:2, a map YAML): load decides


@dataclass(frozen=True)
class Density:
    """The candidate lattice of an experiment's homes: the paper's rule is a 0.8 m lattice
    with 0.5 m of free space around each point (``--spacing``, ``--clearance``)."""

    spacing: float = DEFAULT_SPACING
    clearance: float = DEFAULT_CLEARANCE

    @property
    def is_papers(self) -> bool:
        return (self.spacing, self.clearance) == (DEFAULT_SPACING, DEFAULT_CLEARANCE)


#: The paper's candidate rule.
PAPERS_DENSITY = Density()


def quiet_environment(
    spec: str, mode: str = "grid", density: Density = PAPERS_DENSITY
) -> Environment:
    """``load_environment(spec, mode=mode)`` at ``density`` without its warnings (candidates
    or places left out): the experiment runners show them once, when the plan is checked."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", EnvironmentWarning)
        return load_environment(
            spec, mode=mode, spacing=density.spacing, clearance=density.clearance
        )


def check_homes(homes: Sequence[Home], mode: str, density: Density) -> None:
    """Load every home once, so that a bad spec fails before any run starts (a ``UserError``
    naming the home) and each home's warnings (candidates left out) are shown once."""
    for home in homes:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("default")
                load_environment(
                    home.spec, mode=mode, spacing=density.spacing, clearance=density.clearance
                )
        except EnvError as error:
            raise UserError(f"home {home.name}: {error}") from None
