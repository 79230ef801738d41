"""Mutation testing of the maths modules, one module at a time (mutmut 3, not in CI).

    .venv/bin/pip install -e '.[mutation]'
    .venv/bin/python scripts/mutate.py concept_prior pmi          # these modules, at HEAD
    .venv/bin/python scripts/mutate.py all --worktree             # every module, uncommitted
    .venv/bin/python scripts/mutate.py --list                     # the modules and their tests

For each module it stages a tree under ``mutants/<module>/`` (ignored by git) and runs
``mutmut run`` there with the module's focused tests, under ``nice -n 19`` with one BLAS/OpenMP
thread, then writes ``mutants/<module>/summary.json`` and prints killed / total, timeouts and
every surviving mutant's diff (``mutmut show``).

Why a staged tree: ``models/``, ``planners/`` and ``experiments/`` are installed as
``spcoae_torch.models`` etc. through ``package-dir``. mutmut names a mutant after its file's path
(``models/bag_of_words.py`` -> ``models.bag_of_words``) while the tests import
``spcoae_torch.models.bag_of_words``, so on the repository itself every mutant would be "no
tests". The staged tree puts those folders *inside* ``spcoae_torch/``, so file paths and module
names agree, and mutmut puts its mutated copy first on ``sys.path``, ahead of the editable
install (whose finder comes last on ``sys.meta_path``): the tests import the mutants.

What is staged: ``--rev REV`` (default ``HEAD``) takes the package and the tests from that
commit (``git archive``; other people's uncommitted edits never leak in, and the summary names
the commit); ``--worktree`` takes the working tree instead (to check a change before committing
it); ``--tests-worktree`` keeps the package at ``REV`` and takes ``tests/`` from the working tree.
The mutmut settings are ``[tool.mutmut]`` of ``pyproject.toml``; this script narrows
``only_mutate`` and the test selection to one module (:data:`MODULES`).
"""

from __future__ import annotations

import argparse
import datetime
import io
import json
import os
import re
import shutil
import subprocess
import sys
import tarfile
from pathlib import Path

import tomllib
from mutmut.stats import status_by_exit_code  # the exit code -> status of mutmut itself

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "mutants"

#: The folders installed inside ``spcoae_torch`` through ``package-dir`` (pyproject.toml).
MAPPED = ("models", "planners", "experiments")

#: module -> (file in the staged tree, the tests that exercise it). The union of the files is
#: ``only_mutate`` of ``[tool.mutmut]`` in pyproject.toml (checked by :func:`check_config`).
MODULES: dict[str, tuple[str, list[str]]] = {
    "concept_prior": (
        "spcoae_torch/engine/concept_prior.py",
        [
            "tests/test_posterior_values.py",
            "tests/test_filter_exact_lk.py",
            "tests/test_entropy.py",
        ],
    ),
    "pmi": ("spcoae_torch/language/pmi.py", ["tests/test_pmi.py"]),
    "metrics": (
        "spcoae_torch/records/metrics.py",
        ["tests/test_metrics.py", "tests/test_metrics_edges.py"],
    ),
    "bag_of_words": (
        "spcoae_torch/models/bag_of_words.py",
        [
            "tests/models/test_bag_of_words_edges.py",
            "tests/models/test_sampling_distribution.py",
            "tests/test_posterior_values.py",
            "tests/test_closed_forms.py",
            "tests/models/test_components.py",
            "tests/test_empty_observations.py",
            "tests/test_entropy.py",
            "tests/test_bad_input.py",
        ],
    ),
    "gaussian_position": (
        "spcoae_torch/models/gaussian_position.py",
        [
            "tests/models/test_gaussian_position_edges.py",
            "tests/models/test_sampling_distribution.py",
            "tests/test_posterior_values.py",
            "tests/test_closed_forms.py",
            "tests/models/test_components.py",
            "tests/test_entropy.py",
            "tests/test_filter_exact_lk.py",
            "tests/test_bad_input.py",
        ],
    ),
    "filter": (
        "spcoae_torch/engine/filter.py",
        [
            "tests/test_filter_api.py",
            "tests/test_rejuvenation.py",
            "tests/test_filter_exact_lk.py",
            "tests/test_posterior_values.py",
            "tests/test_resume.py",
            "tests/test_bad_input.py",
        ],
    ),
    "resampling": (
        "spcoae_torch/engine/resampling.py",
        [
            "tests/test_resampling_definition.py",
            "tests/test_resampling_devices.py",
            "tests/test_resampling.py",
        ],
    ),
    # The planners' selections leave out test_planner_exact_reference.py (16 filters at
    # R = 20000: minutes per mutant); the independent reference covers the exact mode.
    "information_gain": (
        "spcoae_torch/planners/information_gain.py",
        [
            "tests/planners/test_independent_ig.py",
            "tests/planners/test_planner_forms.py",
            "tests/planners/test_planner_interface.py",
            "tests/planners/test_planner_generic.py",
            "tests/planners/test_planner_battery.py",
        ],
    ),
    "entropy": (
        "spcoae_torch/planners/entropy.py",
        [
            "tests/planners/test_planner_entropy.py",
            "tests/planners/test_planner_interface.py",
            "tests/planners/test_planner_generic.py",
            "tests/planners/test_planner_battery.py",
        ],
    ),
}


def check_config() -> dict:
    """``[tool.mutmut]`` of pyproject.toml, after checking it lists exactly :data:`MODULES`."""
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["mutmut"]
    listed = set(config.get("only_mutate", []))
    ours = {path for path, _ in MODULES.values()}
    if listed != ours:
        raise SystemExit(
            f"pyproject.toml [tool.mutmut] only_mutate {sorted(listed)} differs from "
            f"scripts/mutate.py MODULES {sorted(ours)}: keep them the same"
        )
    return config


def stage(stage_dir: Path, rev: str | None, tests_worktree: bool) -> str:
    """Lay out the tree to mutate in ``stage_dir``; returns what was staged (a commit or
    ``worktree``)."""
    if stage_dir.exists():
        shutil.rmtree(stage_dir)
    stage_dir.mkdir(parents=True)
    parts = ["spcoae_torch", *MAPPED, "tests", "pyproject.toml"]
    if rev is None:
        for part in parts:
            source = ROOT / part
            if source.is_dir():
                shutil.copytree(
                    source, stage_dir / part, ignore=shutil.ignore_patterns("__pycache__")
                )
            else:
                shutil.copy2(source, stage_dir / part)
        staged = "worktree (based on " + git("rev-parse", "HEAD") + ")"
    else:
        commit = git("rev-parse", rev)
        archive = subprocess.run(
            ["git", "-C", str(ROOT), "archive", "--format=tar", commit, *parts],
            check=True,
            capture_output=True,
        ).stdout
        with tarfile.open(fileobj=io.BytesIO(archive)) as tar:
            tar.extractall(stage_dir, filter="data")
        staged = commit
        if tests_worktree:
            shutil.rmtree(stage_dir / "tests")
            shutil.copytree(
                ROOT / "tests", stage_dir / "tests", ignore=shutil.ignore_patterns("__pycache__")
            )
            staged += " (tests from the working tree)"
    for folder in MAPPED:  # package-dir: models/ -> spcoae_torch/models/
        shutil.move(stage_dir / folder, stage_dir / "spcoae_torch" / folder)
    return staged


def write_config(stage_dir: Path, base: dict, path: str, tests: list[str]) -> None:
    """The staged pyproject.toml with ``[tool.mutmut]`` narrowed to one module."""
    pyproject = stage_dir / "pyproject.toml"
    text = pyproject.read_text()
    text = re.sub(r"(?ms)^\[tool\.mutmut\]\n.*?(?=^\[|\Z)", "", text)
    settings = dict(base)
    settings["source_paths"] = ["spcoae_torch"]
    settings["only_mutate"] = [path]
    settings["pytest_add_cli_args_test_selection"] = tests
    lines = ["[tool.mutmut]"]
    lines += [f"{key} = {json.dumps(value)}" for key, value in settings.items()]
    pyproject.write_text(text.rstrip() + "\n\n" + "\n".join(lines) + "\n")


def summarise(stage_dir: Path, module: str, path: str, staged: str) -> dict:
    """Counts per status from mutmut's ``.meta`` file, and the survivors' diffs."""
    meta = stage_dir / "mutants" / (path + ".meta")
    codes = json.loads(meta.read_text())["exit_code_by_key"] if meta.exists() else {}
    counts: dict[str, int] = {}
    by_status: dict[str, list[str]] = {}
    for name, code in sorted(codes.items()):
        status = status_by_exit_code[code]
        counts[status] = counts.get(status, 0) + 1
        by_status.setdefault(status, []).append(name)
    survivors = {}
    for name in by_status.get("survived", []) + by_status.get("no tests", []):
        shown = subprocess.run(
            [str(Path(sys.executable).parent / "mutmut"), "show", name],
            cwd=stage_dir,
            capture_output=True,
            text=True,
        )
        survivors[name] = shown.stdout
    total = len(codes)
    killed = counts.get("killed", 0)
    summary = {
        "module": module,
        "file": path,
        "staged": staged,
        "date": datetime.datetime.now().isoformat(timespec="seconds"),
        "total": total,
        "killed": killed,
        "score": round(killed / total, 4) if total else None,
        "counts": counts,
        "not_killed": {s: names for s, names in by_status.items() if s != "killed"},
        "diffs": survivors,
    }
    (stage_dir / "summary.json").write_text(json.dumps(summary, indent=1, ensure_ascii=False))
    return summary


def git(*args: str) -> str:
    return subprocess.run(
        ["git", "-C", str(ROOT), *args], check=True, capture_output=True, text=True
    ).stdout.strip()


def run_module(module: str, args: argparse.Namespace, base: dict) -> dict:
    path, tests = MODULES[module]
    stage_dir = OUT / module
    staged = stage(stage_dir, None if args.worktree else args.rev, args.tests_worktree)
    missing = [t for t in tests if not (stage_dir / t.split("::")[0]).exists()]
    tests = [t for t in tests if t not in missing]
    if missing:
        print(f"[{module}] not in the staged tree, left out: {missing}")
    write_config(stage_dir, base, path, tests)
    env = dict(os.environ)
    env.update(OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", PYTHONDONTWRITEBYTECODE="1")
    env.setdefault("SPCOAE_DATA", str(ROOT.parent / "shared"))
    env.pop("SPCOAE_REQUIRE_DATA", None)
    print(f"[{module}] {path} at {staged}: mutmut run with {tests}", flush=True)
    command = [str(Path(sys.executable).parent / "mutmut"), "run"]
    command += ["--max-children", str(args.children)]
    log = stage_dir / "mutmut.log"
    with open(log, "w") as handle:
        result = subprocess.run(
            ["nice", "-n", "19", *command],
            cwd=stage_dir,
            env=env,
            stdout=handle,
            stderr=subprocess.STDOUT,
        )
    if result.returncode != 0:
        print(f"[{module}] mutmut exited with {result.returncode}; see {log}")
    summary = summarise(stage_dir, module, path, staged)
    print(
        f"[{module}] killed {summary['killed']} / {summary['total']} "
        f"({summary['counts']}); summary in {stage_dir / 'summary.json'}"
    )
    for name, diff in summary["diffs"].items():
        print(f"--- not killed: {name}\n{diff}")
    return summary


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("modules", nargs="*", help=f"{sorted(MODULES)} or all")
    source = parser.add_mutually_exclusive_group()
    source.add_argument("--rev", default="HEAD", help="the commit to stage (default HEAD)")
    source.add_argument("--worktree", action="store_true", help="stage the working tree")
    parser.add_argument(
        "--tests-worktree", action="store_true", help="with --rev: tests from the working tree"
    )
    parser.add_argument("--children", type=int, default=1, help="parallel mutants (default 1)")
    parser.add_argument("--list", action="store_true", help="list the modules and their tests")
    args = parser.parse_args(argv)
    base = check_config()
    if args.list or not args.modules:
        for module, (path, tests) in MODULES.items():
            print(f"{module:18} {path}\n{'':18} {' '.join(tests)}")
        return 0
    modules = list(MODULES) if args.modules == ["all"] else args.modules
    unknown = [m for m in modules if m not in MODULES]
    if unknown:
        parser.error(f"unknown modules {unknown}; choose from {sorted(MODULES)} or all")
    summaries = [run_module(module, args, base) for module in modules]
    print("\nmodule              killed / total  other")
    for s in summaries:
        other = {k: v for k, v in s["counts"].items() if k != "killed"}
        print(f"{s['module']:19} {s['killed']:6} / {s['total']:<6} {other}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
