"""The package's layers: one installed namespace, no import cycle between subpackages, eager
public exports, a data root that says where it looked."""

import ast
import os
import subprocess
import sys
from pathlib import Path

import networkx as nx
import pytest
import tomllib

import spcoae_torch
from spcoae_torch import paths

ROOT = Path(__file__).resolve().parents[1]
#: Where each subpackage's source lies in the checkout (models/, planners/, experiments/ are
#: mapped into the namespace by pyproject.toml's package-dir).
SOURCES = {
    "spcoae_torch.models": ROOT / "models",
    "spcoae_torch.planners": ROOT / "planners",
    "spcoae_torch.experiments": ROOT / "experiments",
}
LEAVES = {"errors", "rng", "observation", "paths", "settings"}


def _modules() -> dict[str, Path]:
    """Every module of the package by dotted name."""
    found: dict[str, Path] = {}
    roots = {"spcoae_torch": ROOT / "spcoae_torch", **SOURCES}
    for package, folder in roots.items():
        for file in folder.rglob("*.py"):
            parts = file.relative_to(folder).with_suffix("").parts
            name = ".".join((package, *parts)).removesuffix(".__init__")
            found[name] = file
    return found


def _unit(module: str) -> str:
    """The layer a module belongs to: its subpackage, or the leaf module itself."""
    parts = module.split(".")
    return ".".join(parts[:2]) if len(parts) > 1 else module


def _imports(file: Path) -> set[str]:
    names: set[str] = set()
    for node in ast.walk(ast.parse(file.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
            names.update(f"{node.module}.{alias.name}" for alias in node.names)
        elif isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
    return names


def test_every_package_folder_is_installed():
    """pyproject lists every folder with an ``__init__.py`` (a new subpackage is not lost)."""
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    packages = {n for n in _modules() if (_modules()[n].name == "__init__.py")}
    assert packages == set(config["packages"])
    assert {k: ROOT / v for k, v in config["package-dir"].items()} == SOURCES


def test_no_top_level_names_but_spcoae_torch():
    """The code imports ``models``, ``planners``, ``experiments`` only through the namespace."""
    offenders = [
        f"{file.relative_to(ROOT)}: {name}"
        for file in [*_modules().values(), *ROOT.joinpath("tests").rglob("*.py")]
        for name in _imports(file)
        if name.split(".")[0] in ("models", "planners", "experiments")
    ]
    assert not offenders


def test_installed_namespace_maps_the_design_folders(tmp_path):
    """From outside the checkout, ``spcoae_torch.models`` is ``models/`` and ``models`` is
    not importable (a robot project's own ``models`` package is not shadowed)."""
    code = (
        "import importlib.util as u, spcoae_torch.models as m, spcoae_torch.planners as p;"
        "print(m.__file__); print(p.__file__);"
        "print([u.find_spec(n) for n in ('models', 'planners', 'experiments')])"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, check=True
    ).stdout.splitlines()
    assert out == [
        str(ROOT / "models/__init__.py"),
        str(ROOT / "planners/__init__.py"),
        "[None, None, None]",
    ]


def test_subpackages_form_no_cycle():
    """The graph of imports between layers (subpackages and leaf modules) is acyclic, and the
    leaf modules import nothing of the package."""
    modules = _modules()
    graph = nx.DiGraph()
    for name, file in modules.items():
        if name == "spcoae_torch":
            continue  # the package's own __init__ only re-exports the layers
        for target in _imports(file):
            if target.startswith("spcoae_torch.") and target in modules:
                a, b = _unit(name), _unit(target)
                if a != b:
                    graph.add_edge(a, b)
    cycles = list(nx.simple_cycles(graph))
    assert not cycles, cycles
    leaves_importing = [e for e in graph.edges if e[0].removeprefix("spcoae_torch.") in LEAVES]
    assert not leaves_importing
    assert ("spcoae_torch.engine", "spcoae_torch.models") in graph.edges  # the graph is real


def test_public_names_are_exported_eagerly():
    for name in ("ParticleFilter", "Explorer", "load_environment", "make_planner", "Observation"):
        assert name in spcoae_torch.__all__
        assert getattr(spcoae_torch, name).__module__.startswith("spcoae_torch.")
    assert (
        "ParticleFilter"
        in subprocess.run(
            [
                sys.executable,
                "-c",
                "import pydoc, spcoae_torch; print(pydoc.render_doc(spcoae_torch))",
            ],
            capture_output=True,
            text=True,
            check=True,
        ).stdout
    )


def test_data_root_order(monkeypatch, tmp_path):
    monkeypatch.delenv("SPCOAE_SIGVERSE", raising=False)
    monkeypatch.setenv("SPCOAE_DATA", str(tmp_path / "env"))
    assert paths.sigverse_root() == tmp_path / "env" / "datasets" / "sigverse_3ldk"
    paths.set_data_root(tmp_path / "flag")
    try:
        assert paths.sigverse_root() == tmp_path / "flag" / "datasets" / "sigverse_3ldk"
        assert "--data-root" in paths.data_root_search()
    finally:
        paths.set_data_root(None)
    monkeypatch.delenv("SPCOAE_DATA")
    assert paths.source_checkout()  # the tests run from the checkout
    assert paths.data_root() == ROOT.parent / "shared"


def test_missing_home_says_where_it_looked(monkeypatch, tmp_path):
    from spcoae_torch.envs import EnvError, load_environment

    monkeypatch.delenv("SPCOAE_SIGVERSE", raising=False)
    monkeypatch.setenv("SPCOAE_DATA", str(tmp_path))
    with pytest.raises(EnvError, match=r"\$SPCOAE_DATA \(" + str(tmp_path).replace("/", ".")):
        load_environment("3LDK_09")
    assert os.environ["SPCOAE_DATA"] == str(tmp_path)
