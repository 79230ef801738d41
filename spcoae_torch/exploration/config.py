"""The typed run configuration: one dataclass tree holding every default once.

A run is described by a :class:`RunConfig`: the environment (:class:`EnvConfig`), the
hyperparameters (:class:`HyperConfig`, the paper's h without R), the model's extra settings
(:class:`ModelConfig`), the particle filter (:class:`FilterConfig`), the planner
(:class:`PlannerConfig`: a registered name and that planner's own options dataclass) and the
loop's settings. Every field is declared with :func:`spcoae_torch.settings.option`, so that

- the ``spcoae explore`` flags are generated from it (:mod:`spcoae_torch.cli.run_options`);
- ``--set PATH=VALUE`` reaches any field (``hyper.alpha=0.5``, ``planner.form=bayes``,
  ``filter.resampling=systematic``, ``steps=20``), and ``--config run.yaml`` loads a tree;
- ``config.json`` of a run is :meth:`RunConfig.to_dict` and resume reads it back with
  :meth:`RunConfig.from_dict`;
- every value is validated on construction (:class:`~spcoae_torch.errors.UserError` naming
  the field).

:func:`configure` builds one from the flags' short names (``particles=300, ig_form="bayes"``),
which is also how a ``config.json`` of the first format (one flat mapping) is read.
"""

from __future__ import annotations

import dataclasses
import json
import math
import types
import typing
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
import yaml

from spcoae_torch.engine import RESAMPLERS, Hyperparameters
from spcoae_torch.engine.rejuvenation import (
    DEFAULT_EVERY,
    DEFAULT_SPLIT_MERGE,
    DEFAULT_WINDOW,
)
from spcoae_torch.envs import DEFAULT_CLEARANCE, DEFAULT_SPACING, MODES
from spcoae_torch.errors import UserError
from spcoae_torch.exploration.modalities import check_modalities
from spcoae_torch.models.quadratic_forms import symmetric_positive_definite
from spcoae_torch.planners import planner_spec, planners
from spcoae_torch.settings import check_choices, option, option_flag

#: The format of :meth:`RunConfig.to_dict` (a flat mapping without it is the first format).
VERSION = 2
#: The hyperparameter sets by name (``--hyper``).
PRESETS = {"experiment1": Hyperparameters.experiment1, "experiment2": Hyperparameters.experiment2}
#: How a person or a program answers "What kind of place is this?".
TEACHERS = ("simulated", "prompt")


def _positive_int(value: Any, name: str, *, optional: bool = False) -> None:
    if value is None and optional:
        return
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ValueError(f"{name} must be a positive integer, got {value!r}")


def check_device(device: Any) -> None:
    """Raise ``ValueError`` unless ``device`` is ``cpu``, ``cuda`` or ``cuda:N`` and there."""
    head, _, index = str(device).partition(":")
    if head not in ("cpu", "cuda") or (index and not index.isdigit()) or (head == "cpu" and index):
        raise ValueError(f"--device must be cpu, cuda or cuda:N, got {device!r}")
    if head == "cuda" and not torch.cuda.is_available():
        raise ValueError("--device cuda: no CUDA device is available here")


def _number(value: Any, name: str, *, low: float = -math.inf, optional: bool = False) -> None:
    if value is None and optional:
        return
    ok = not isinstance(value, bool) and isinstance(value, int | float) and math.isfinite(value)
    if not ok or value < low:
        bound = f" >= {low:g}" if low > -math.inf else ""
        raise ValueError(f"{name} must be a finite number{bound}, got {value!r}")


@dataclass(frozen=True)
class EnvConfig:
    """Where the robot explores (:func:`spcoae_torch.envs.load_environment`)."""

    name: str = option(
        "default",
        "default, default:SEED, flat6, office[:SEED], a ROS map YAML or a SIGVerse home "
        "folder or name",
        flag="env",
    )
    mode: str = option("grid", "SIGVerse mode", flag="mode", choices=MODES)
    spacing: float = option(
        DEFAULT_SPACING, "candidate lattice step in metres (the paper's rule)", flag="spacing"
    )
    clearance: float = option(
        DEFAULT_CLEARANCE,
        "a candidate needs this many metres of free space around it (the paper's rule)",
        flag="clearance",
    )
    data_root: str | None = option(
        None,
        "the shared data root (datasets/sigverse_3ldk, datasets/room_sentences); default "
        "$SPCOAE_DATA, or ../shared in a source checkout",
        flag="data-root",
    )

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.strip():
            raise ValueError(f"env.name must be a non-empty string, got {self.name!r}")
        check_choices(self)
        for name in ("spacing", "clearance"):
            _number(getattr(self, name), f"env.{name} (--{name})")
            if getattr(self, name) <= 0:
                raise ValueError(f"env.{name} (--{name}) must be > 0, got {getattr(self, name)}")
        # A path is stored resolved, so that a run resumes from any working directory.
        path = Path(self.name)
        if path.suffix.lower() in (".yaml", ".yml") or path.is_dir():
            object.__setattr__(self, "name", str(path.expanduser().resolve()))
        if self.data_root is not None:
            object.__setattr__(self, "data_root", str(Path(self.data_root).expanduser().resolve()))


@dataclass(frozen=True)
class HyperConfig:
    """The paper's hyperparameters h (R is the filter's ``particles``); ``preset`` names the
    set the values started from (``--hyper``), each value can then be changed."""

    preset: str = option("experiment1", "hyperparameter set", flag="hyper", choices=tuple(PRESETS))
    alpha: float = option(1.0, "α, concentration of π", cli=False)
    beta: float = option(0.01, "β, concentration of the word distributions", cli=False)
    gamma: float = option(0.1, "γ, concentration of the W_l", cli=False)
    m0: tuple[float, ...] = option((0.0, 0.0), "m0, prior mean of the positions", cli=False)
    kappa0: float = option(0.001, "κ0, NIW prior strength of the mean", cli=False)
    V0: tuple[tuple[float, ...], ...] = option(
        ((1.5, 0.0), (0.0, 1.5)), "V0, NIW prior scale matrix", cli=False
    )
    nu0: float = option(4.0, "ν0, NIW degrees of freedom", cli=False)
    K: int = option(10, "K, position distributions (weak limit)", cli=False)
    L: int = option(10, "L, spatial concepts (weak limit)", cli=False)

    def __post_init__(self) -> None:
        check_choices(self)
        for name in ("alpha", "beta", "gamma", "kappa0"):
            value = getattr(self, name)
            _number(value, f"hyper.{name}")
            if value <= 0:
                raise ValueError(f"hyper.{name} must be > 0, got {value}")
        _positive_int(self.K, "hyper.K")
        _positive_int(self.L, "hyper.L")
        dim = len(self.m0)
        if dim != 2:  # the positions are the map's (x, y)
            raise ValueError(f"hyper.m0 must have 2 values (x, y), got {self.m0}")
        for i, value in enumerate(self.m0):
            _number(value, f"hyper.m0[{i}]")
        if len(self.V0) != dim or any(len(row) != dim for row in self.V0):
            raise ValueError(f"hyper.V0 must be {dim} x {dim} like hyper.m0, got {self.V0}")
        for i, row in enumerate(self.V0):
            for j, value in enumerate(row):
                _number(value, f"hyper.V0[{i}][{j}]")
        if not symmetric_positive_definite(torch.tensor(self.V0, dtype=torch.float64)):
            raise ValueError(f"hyper.V0 must be symmetric positive definite, got {self.V0}")
        _number(self.nu0, "hyper.nu0")
        if self.nu0 <= dim - 1:
            raise ValueError(f"hyper.nu0 must be > D - 1 = {dim - 1}, got {self.nu0}")

    @classmethod
    def from_preset(cls, preset: str, **values: Any) -> HyperConfig:
        """The values of ``preset`` (:data:`PRESETS`), changed by ``values``."""
        if preset not in PRESETS:
            raise ValueError(f"hyper.preset must be one of {', '.join(PRESETS)}, got {preset!r}")
        base = dataclasses.asdict(PRESETS[preset]())
        base.pop("R")
        return cls(preset=preset, **{**base, **values})

    def hyperparameters(self, particles: int) -> Hyperparameters:
        """The engine's :class:`~spcoae_torch.engine.Hyperparameters` with ``R = particles``."""
        values = dataclasses.asdict(self)
        values.pop("preset")
        return Hyperparameters(**values, R=particles)


@dataclass(frozen=True)
class ModelConfig:
    """The model beside the hyperparameters: optional modalities and pseudo-utterances."""

    modalities: tuple[str, ...] = option(
        (),
        "an optional modality added to position + words: NAME[:KEY=VALUE]..., e.g. vision "
        "(SIGVerse teaching mode's image features) or vision:total=0.25; repeatable",
        flag="modality",
    )
    pseudo_length: int | str = option(
        1,
        "words per pseudo-utterance of the planners (an int, or 'observed')",
        cli=False,
    )

    def __post_init__(self) -> None:
        try:
            object.__setattr__(self, "modalities", tuple(check_modalities(self.modalities)))
        except UserError as error:
            raise ValueError(str(error)) from None
        if self.pseudo_length != "observed":
            _positive_int(self.pseudo_length, "model.pseudo_length")


@dataclass(frozen=True)
class FilterConfig:
    """The Rao-Blackwellized particle filter (Algorithm 1)."""

    particles: int = option(1000, "particles R", flag="particles", spec="R")
    resampling: str = option(
        "multinomial", "resampling scheme", choices=tuple(RESAMPLERS), cli=False
    )
    ess_threshold: float | None = option(
        None,
        "resample only when the ESS drops below this fraction of R (default: every step)",
        cli=False,
    )
    device: str = option("cpu", "cpu, cuda or cuda:N", flag="device")
    dtype: str = option(
        "auto",
        "floating-point precision of the particles' statistics and the planners: auto "
        "(float64 on the CPU, float32 on a GPU), float64 or float32",
        choices=("auto", "float64", "float32"),
        flag="dtype",
    )
    rejuvenate: int = option(
        0,
        "resample-move rejuvenation: Gibbs sweeps over past observations after resampling "
        "(0 with --rejuvenate-split-merge 0: the paper's filter)",
        flag="rejuvenate",
    )
    rejuvenate_window: int = option(
        DEFAULT_WINDOW,
        "observations each rejuvenation sweep moves: the latest half and a random draw of "
        "the older ones",
        flag="rejuvenate-window",
    )
    rejuvenate_every: int = option(
        DEFAULT_EVERY, "rejuvenate after every N-th step", flag="rejuvenate-every"
    )
    rejuvenate_split_merge: int = option(
        DEFAULT_SPLIT_MERGE,
        "split-merge proposals per particle and rejuvenation, over the whole history "
        "(concepts, position distributions and places in turn)",
        flag="rejuvenate-split-merge",
    )

    def torch_dtype(self) -> torch.dtype:
        """The precision :attr:`dtype` names (``auto``: float64 on the CPU, else float32)."""
        if self.dtype == "auto":
            return torch.float64 if self.device == "cpu" else torch.float32
        return getattr(torch, self.dtype)

    def __post_init__(self) -> None:
        _positive_int(self.particles, "filter.particles (--particles)")
        if (
            isinstance(self.rejuvenate, bool)
            or not isinstance(self.rejuvenate, int)
            or self.rejuvenate < 0
        ):
            raise ValueError(
                f"filter.rejuvenate (--rejuvenate) must be an integer >= 0, got {self.rejuvenate!r}"
            )
        _positive_int(self.rejuvenate_window, "filter.rejuvenate_window (--rejuvenate-window)")
        _positive_int(self.rejuvenate_every, "filter.rejuvenate_every (--rejuvenate-every)")
        if (
            isinstance(self.rejuvenate_split_merge, bool)
            or not isinstance(self.rejuvenate_split_merge, int)
            or self.rejuvenate_split_merge < 0
        ):
            raise ValueError(
                "filter.rejuvenate_split_merge (--rejuvenate-split-merge) must be an integer "
                f">= 0, got {self.rejuvenate_split_merge!r}"
            )
        check_choices(self)
        if self.ess_threshold is not None:
            _number(self.ess_threshold, "filter.ess_threshold")
            if not 0 < self.ess_threshold <= 1:
                raise ValueError(
                    f"filter.ess_threshold must be in (0, 1], got {self.ess_threshold}"
                )
        check_device(self.device)


@dataclass(frozen=True)
class PlannerConfig:
    """A registered planner (:func:`spcoae_torch.planners.planners`) and its own options."""

    name: str = "ig-cost"
    options: Any = None  # the planner's options dataclass; None: its defaults

    def __post_init__(self) -> None:
        spec = planner_spec(self.name)
        if self.options is None:
            object.__setattr__(self, "options", spec.options())
        elif not isinstance(self.options, spec.options):
            raise ValueError(
                f"planner {self.name!r} takes {spec.options.__name__}, got {self.options!r}"
            )

    @classmethod
    def from_values(cls, name: str, values: Mapping[str, Any] | None = None) -> PlannerConfig:
        """The planner ``name`` with option values (coerced to the fields' types)."""
        spec = planner_spec(name)
        hints = typing.get_type_hints(spec.options)
        known = {f.name for f in spec.fields()}
        values = dict(values or {})
        unknown = sorted(set(values) - known)
        if unknown:
            raise ValueError(
                f"planner {name!r} takes no option {', '.join(unknown)}; it takes "
                f"{', '.join(sorted(known)) or 'none'}"
            )
        coerced = {k: coerce(v, hints[k], f"planner.{k}") for k, v in values.items()}
        return cls(name, spec.make_options(coerced))

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, **_plain(dataclasses.asdict(self.options))}

    def values(self) -> dict[str, Any]:
        return {f.name: getattr(self.options, f.name) for f in dataclasses.fields(self.options)}

    def build(self) -> Any:
        """The :class:`~spcoae_torch.planners.base.Planner`."""
        return planner_spec(self.name).build(self.options)


def _section(cls: type) -> Any:
    return field(default_factory=cls)


@dataclass(frozen=True)
class RunConfig:
    """One exploration run. Defaults: the paper's Experiment I on the built-in home."""

    env: EnvConfig = _section(EnvConfig)
    hyper: HyperConfig = _section(HyperConfig)
    model: ModelConfig = _section(ModelConfig)
    filter: FilterConfig = _section(FilterConfig)
    planner: PlannerConfig = _section(PlannerConfig)
    seed: int = option(0, "random seed", flag="seed")
    steps: int | None = option(
        None, "steps T (default: every candidate once; 100 with --revisits)", flag="steps"
    )
    revisits: bool = option(False, "allow revisiting candidates (Experiment II)", flag="revisits")
    stop_below: float | None = option(
        None, "stop once the largest IG stays below this for --patience steps", flag="stop-below"
    )
    patience: int = option(3, "steps the IG must stay below --stop-below", flag="patience")
    checkpoint_every: int = option(1, "steps between checkpoints", flag="checkpoint-every")
    image_every: int = option(5, "steps between TensorBoard pictures", flag="image-every")
    teacher: str = option(
        "simulated",
        "who answers: the environment's ground truth (simulated) or a person at the terminal "
        "(prompt, --interactive)",
        flag="teacher",
        choices=TEACHERS,
    )

    def __post_init__(self) -> None:
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"seed must be an integer >= 0, got {self.seed!r}")
        _positive_int(self.steps, "steps", optional=True)
        _number(self.stop_below, "stop_below", optional=True)
        _positive_int(self.patience, "patience")
        _positive_int(self.checkpoint_every, "checkpoint_every")
        _positive_int(self.image_every, "image_every")
        check_choices(self)
        if self.teacher == "prompt" and self.model.modalities:
            raise ValueError(
                "--interactive asks a person for words only; drop the modalities "
                f"{', '.join(self.model.modalities)}"
            )

    # -- (de)serialisation ---------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """The JSON-able tree (``config.json``), with ``version``."""
        out: dict[str, Any] = {"version": VERSION}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.name == "planner":
                out[f.name] = value.to_dict()
            elif dataclasses.is_dataclass(value):
                out[f.name] = _plain(dataclasses.asdict(value))
            else:
                out[f.name] = _plain(value)
        return out

    @classmethod
    def from_dict(cls, tree: Mapping[str, Any]) -> RunConfig:
        """A configuration from a tree (:meth:`to_dict`, a ``--config`` file, or a flat
        mapping of the first format); :class:`UserError` naming a bad key or value."""
        if not isinstance(tree, Mapping):
            raise UserError(f"a run configuration must be a mapping, got {type(tree).__name__}")
        tree = dict(tree)
        version = tree.pop("version", None)
        if version is None and not any(isinstance(v, Mapping) for v in tree.values()):
            return configure(**tree)  # the first, flat format
        if version not in (None, VERSION):
            raise UserError(f"configuration version {version!r} is not known (this is {VERSION})")
        try:
            return _build(tree)
        except (TypeError, ValueError) as error:
            raise UserError(f"run configuration: {error}") from None

    def replace(self, settings: Iterable[str]) -> RunConfig:
        """This configuration with ``PATH=VALUE`` settings (``--set``) applied."""
        tree = self.to_dict()
        for text in settings:
            path, value = parse_setting(text)
            set_path(tree, path, value)
        return RunConfig.from_dict(tree)

    def flat(self) -> dict[str, Any]:
        """Every value by its dotted path (``planner.form``, ``filter.particles``, ``seed``)."""
        out: dict[str, Any] = {}

        def walk(prefix: str, value: Any) -> None:
            if isinstance(value, Mapping):
                for k, v in value.items():
                    walk(f"{prefix}.{k}" if prefix else k, v)
            else:
                out[prefix] = value

        tree = self.to_dict()
        tree.pop("version")
        walk("", tree)
        return out

    def hyperparameters(self) -> Hyperparameters:
        return self.hyper.hyperparameters(self.filter.particles)


def _plain(value: Any) -> Any:
    """Tuples as lists, recursively (JSON's shapes)."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    return value


def _build(tree: Mapping[str, Any]) -> RunConfig:
    known = {f.name for f in dataclasses.fields(RunConfig)}
    unknown = sorted(set(tree) - known)
    if unknown:
        raise ValueError(f"unknown key(s) {', '.join(unknown)}; known: {', '.join(sorted(known))}")
    hints = typing.get_type_hints(RunConfig)
    values: dict[str, Any] = {}
    for name, value in tree.items():
        if name == "planner":
            if not isinstance(value, Mapping):
                raise ValueError(f"planner must be a mapping with a name, got {value!r}")
            planner = dict(value)
            values[name] = PlannerConfig.from_values(planner.pop("name", "ig-cost"), planner)
        elif name == "hyper":
            hyper = _section_values(HyperConfig, value, name)
            values[name] = HyperConfig.from_preset(hyper.pop("preset", "experiment1"), **hyper)
        elif name in ("env", "model", "filter"):
            values[name] = hints[name](**_section_values(hints[name], value, name))
        else:
            values[name] = coerce(value, hints[name], name)
    return RunConfig(**values)


def _section_values(cls: type, value: Any, name: str) -> dict[str, Any]:
    if not isinstance(value, Mapping):
        raise ValueError(f"{name} must be a mapping, got {value!r}")
    hints = typing.get_type_hints(cls)
    unknown = sorted(set(value) - set(hints))
    if unknown:
        raise ValueError(
            f"{name} has no key {', '.join(unknown)}; it has {', '.join(sorted(hints))}"
        )
    return {k: coerce(v, hints[k], f"{name}.{k}") for k, v in value.items()}


def coerce(value: Any, hint: Any, name: str) -> Any:
    """``value`` as the type ``hint`` of the field ``name`` (``ValueError`` if it is not).

    Integers are accepted where floats are expected, lists where tuples are; strings are
    parsed for numbers and booleans (``--set`` values arrive as text).
    """
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        errors = []
        for arg in (a for a in args if a is not type(None)):
            try:
                return coerce(value, arg, name)
            except ValueError as error:
                errors.append(str(error))
        raise ValueError(errors[0] if len(errors) == 1 else f"{name}: {value!r} fits no type")
    if origin is tuple:
        if isinstance(value, str) and args[:1] == (str,):
            value = [value]
        elif isinstance(value, str):
            try:
                value = yaml.safe_load(value)
            except yaml.YAMLError:
                raise ValueError(f"{name}: {value!r} is not a list (e.g. [1, 2])") from None
        if not isinstance(value, list | tuple):
            raise ValueError(f"{name} must be a list, got {value!r}")
        inner = args[0]
        return tuple(coerce(v, inner, f"{name}[{i}]") for i, v in enumerate(value))
    if hint is bool:
        if isinstance(value, str) and value.lower() in ("true", "false", "yes", "no", "1", "0"):
            return value.lower() in ("true", "yes", "1")
        if not isinstance(value, bool):
            raise ValueError(f"{name} must be true or false, got {value!r}")
        return value
    if hint in (int, float):
        return _numeric(value, hint, name)
    if hint is str:
        if not isinstance(value, str):
            raise ValueError(f"{name} must be a string, got {value!r}")
        return value
    return value


def _numeric(value: Any, kind: type, name: str) -> int | float:
    """``value`` as an ``int`` or a ``float`` (an int is a float too; text is parsed)."""
    what = "an integer" if kind is int else "a number"
    if isinstance(value, str):
        try:
            value = kind(value)
        except ValueError:
            raise ValueError(f"{name} must be {what}, got {value!r}") from None
    accepted = int if kind is int else int | float
    if isinstance(value, bool) or not isinstance(value, accepted):
        raise ValueError(f"{name} must be {what}, got {value!r}")
    return kind(value)


def parse_setting(text: str) -> tuple[list[str], Any]:
    """``PATH=VALUE`` (``--set``) as a key path and a YAML-parsed value."""
    path, sep, raw = str(text).partition("=")
    if not sep or not path.strip():
        raise UserError(f"--set {text!r}: expected PATH=VALUE, e.g. hyper.alpha=0.5")
    try:
        value = yaml.safe_load(raw) if raw.strip() else ""
    except yaml.YAMLError:
        value = raw
    return path.strip().split("."), value


def set_path(tree: dict[str, Any], path: list[str], value: Any) -> None:
    """Set ``tree[path[0]][path[1]]... = value`` (``UserError`` for a path into a value)."""
    node = tree
    for key in path[:-1]:
        child = node.get(key)
        if child is None:
            child = node[key] = {}
        if not isinstance(child, dict):
            raise UserError(f"--set {'.'.join(path)}: {key} is a value, not a section")
        node = child
    node[path[-1]] = value


def load_config_file(path: str | Path) -> dict[str, Any]:
    """A configuration tree from a YAML or JSON file (``--config``)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as error:
        raise UserError(f"--config {path}: {error.strerror or error}") from None
    try:
        tree = json.loads(text) if path.suffix == ".json" else yaml.safe_load(text)
    except (json.JSONDecodeError, yaml.YAMLError) as error:
        raise UserError(
            f"--config {path}: not valid {path.suffix[1:] or 'YAML'}: {error}"
        ) from None
    if not isinstance(tree, dict):
        raise UserError(
            f"--config {path}: expected a mapping of sections, got {type(tree).__name__}"
        )
    return tree


# -- the short names: the flags ------------------------------------------------------------------
def short_names() -> dict[str, tuple[str, ...]]:
    """Every field that has a flag, by the flag's name with ``_`` (``ig_form``), as its path
    (``("planner", "form")``); planner options of every registered planner included."""
    names: dict[str, tuple[str, ...]] = {"planner": ("planner", "name")}
    sections = {
        "env": EnvConfig,
        "hyper": HyperConfig,
        "model": ModelConfig,
        "filter": FilterConfig,
    }
    for section, cls in sections.items():
        for f in dataclasses.fields(cls):
            names[option_flag(f).replace("-", "_")] = (section, f.name)
    for f in dataclasses.fields(RunConfig):
        if "help" in f.metadata:
            names[option_flag(f).replace("-", "_")] = (f.name,)
    for spec in planners().values():
        for f in spec.fields():
            names.setdefault(option_flag(f).replace("-", "_"), ("planner", f.name))
    # The first format's keys that are not flags.
    names.setdefault("modalities", ("model", "modalities"))
    return names


def configure(**values: Any) -> RunConfig:
    """A :class:`RunConfig` from the flags' short names (``particles=300``,
    ``ig_form="bayes"``, ``hyper="experiment2"``); ``None`` values are left at their defaults.

    A planner option the chosen planner does not take is ignored here when it holds its
    common default (the first format stored ``ig_form`` for every planner) and refused
    otherwise.
    """
    names = short_names()
    unknown = sorted(set(values) - set(names))
    if unknown:
        raise UserError(f"unknown run options {unknown}; known: {sorted(names)}")
    tree: dict[str, Any] = {}
    planner_values: dict[str, Any] = {}
    for key, value in values.items():
        if value is None:
            continue
        path = names[key]
        if path[0] == "planner" and path[1] != "name":
            planner_values[path[1]] = value
        else:
            set_path(tree, list(path), value)
    name = tree.get("planner", {}).get("name", PlannerConfig.name)
    try:
        spec = planner_spec(name)
    except ValueError as error:
        raise UserError(str(error)) from None
    taken = {f.name for f in spec.fields()}
    defaults = _common_defaults()
    refused = sorted(
        k for k, v in planner_values.items() if k not in taken and defaults.get(k, object()) != v
    )
    if refused:
        flags = ", ".join(f"--{_flag_of(k)}" for k in refused)
        raise UserError(
            f"planner {name!r} takes no {flags}; it takes "
            f"{', '.join('--' + option_flag(f) for f in spec.fields()) or 'no options'}"
        )
    tree.setdefault("planner", {"name": name}).update(
        {k: v for k, v in planner_values.items() if k in taken}
    )
    return RunConfig.from_dict({"version": VERSION, **tree})


def _common_defaults() -> dict[str, Any]:
    """Each planner option's default, where every planner that has it agrees."""
    seen: dict[str, set] = {}
    for spec in planners().values():
        for f in spec.fields():
            seen.setdefault(f.name, set()).add(repr(f.default))
    out = {}
    for spec in planners().values():
        for f in spec.fields():
            if len(seen[f.name]) == 1:
                out[f.name] = f.default
    return out


def _flag_of(field_name: str) -> str:
    for spec in planners().values():
        for f in spec.fields():
            if f.name == field_name:
                return option_flag(f)
    return field_name.replace("_", "-")
