"""Mutation testing of the maths modules, one module at a time (mutmut 3, not in CI).

    .venv/bin/pip install -e '.[mutation]'
    .venv/bin/python scripts/mutate.py concept_prior pmi          # these modules, at HEAD
    .venv/bin/python scripts/mutate.py all --worktree             # every module, uncommitted
    .venv/bin/python scripts/mutate.py --list                     # the modules and their tests
    .venv/bin/python scripts/mutate.py information_gain --rerun   # the last run's not killed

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
it); ``--tests-worktree`` keeps the package at ``REV`` and takes ``tests/`` from the working tree,
``--tests-rev T`` from commit ``T``. The mutmut settings are ``[tool.mutmut]`` of
``pyproject.toml``; this script narrows ``only_mutate`` and the test selection to one module
(:data:`MODULES`).

``--rerun`` re-runs, by name, only the mutants that the module's last run (its
``summary.json``) did not kill, in a freshly staged tree with the tests of ``--rev`` (or the
working tree's with ``--tests-worktree``, or those of ``--tests-rev``): for checking new tests
against the survivors without the whole run. The module's file must be the same as in the last
run (else the mutants' names would mean other mutations; the script refuses), and the new
summary keeps the last run's verdicts for the mutants it killed (mutmut itself resets every
verdict when the test selection changes). ``--select TEST...`` runs other tests than the
module's (a quicker subset for a re-run, say). Each summary records the run's wall time.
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
import time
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
            "tests/models/test_word_draws.py",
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
            "tests/models/test_student_t_draws.py",
            "tests/test_entropy.py",
            "tests/test_filter_exact_lk.py",
            "tests/test_bad_input.py",
        ],
    ),
    "quadratic_forms": (
        "spcoae_torch/models/quadratic_forms.py",
        [
            "tests/models/test_student_t_density.py",
            "tests/models/test_student_t_draws.py",
            "tests/models/test_gaussian_position_edges.py",
            "tests/models/test_components.py",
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
    # The planners' selections are their quickest tests that check values: a surviving mutant
    # runs every selected test that reaches it, about a minute each with the whole planner
    # suite on this shared 2-core machine. Left out: test_planner_exact_reference.py (16
    # filters at R = 20000), and test_planner_forms.py, test_planner_generic.py and
    # test_planner_battery.py (the samplers against each other, the third modality, the toys
    # and the particle order: checks of the same code at coarser tolerances).
    "information_gain": (
        "spcoae_torch/planners/information_gain.py",
        [
            "tests/planners/test_ig_seeded_paths.py",
            "tests/planners/test_independent_ig.py",
            "tests/planners/test_planner_interface.py",
        ],
    ),
    "entropy": (
        "spcoae_torch/planners/entropy.py",
        [
            "tests/planners/test_entropy_planner_values.py",
            "tests/planners/test_planner_entropy.py",
            "tests/planners/test_planner_interface.py",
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


def extract(stage_dir: Path, rev: str, parts: list[str]) -> str:
    """``parts`` as of commit ``rev`` into ``stage_dir`` (``git archive``); returns the commit."""
    commit = git("rev-parse", rev)
    archive = subprocess.run(
        ["git", "-C", str(ROOT), "archive", "--format=tar", commit, *parts],
        check=True,
        capture_output=True,
    ).stdout
    with tarfile.open(fileobj=io.BytesIO(archive)) as tar:
        tar.extractall(stage_dir, filter="data")
    return commit


def copy_worktree(stage_dir: Path, parts: list[str]) -> None:
    for part in parts:
        source = ROOT / part
        if source.is_dir():
            shutil.copytree(source, stage_dir / part, ignore=shutil.ignore_patterns("__pycache__"))
        else:
            shutil.copy2(source, stage_dir / part)


def stage(stage_dir: Path, rev: str | None, tests: str | None) -> str:
    """Lay out the tree to mutate in ``stage_dir``: the package of commit ``rev`` (``None``:
    the working tree) and the tests of the same, or of ``tests`` (a commit, or ``"worktree"``).
    Returns what was staged (commits, or ``worktree``)."""
    if stage_dir.exists():
        shutil.rmtree(stage_dir)
    stage_dir.mkdir(parents=True)
    package = ["spcoae_torch", *MAPPED, "pyproject.toml"]
    if rev is None:
        copy_worktree(stage_dir, [*package, "tests"])
        staged = "worktree (based on " + git("rev-parse", "HEAD") + ")"
    else:
        staged = extract(stage_dir, rev, package)
        if tests is None:
            extract(stage_dir, rev, ["tests"])
        elif tests == "worktree":
            copy_worktree(stage_dir, ["tests"])
            staged += " (tests from the working tree)"
        else:
            staged += f" (tests of {extract(stage_dir, tests, ['tests'])})"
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


def exit_codes(stage_dir: Path, path: str) -> dict[str, int | None]:
    """mutmut's exit code of every mutant of ``path`` (``None``: not run), from its ``.meta``."""
    meta = stage_dir / "mutants" / (path + ".meta")
    return json.loads(meta.read_text())["exit_code_by_key"] if meta.exists() else {}


def previous_killed(previous: dict, codes: dict[str, int | None], names: list[str]) -> list[str]:
    """The mutants that the last run killed: all of this run's but the re-run ``names``."""
    rerun = set(names)
    killed = [n for n in codes if n not in rerun]
    if len(killed) != previous["killed"] or not rerun <= set(codes):
        raise SystemExit("--rerun: the mutants differ from the last run's; run the whole module")
    return killed


def summarise(
    stage_dir: Path,
    module: str,
    path: str,
    staged: str,
    tests: list[str],
    seconds: int,
    kept: dict[str, str],
) -> dict:
    """Counts per status from mutmut's ``.meta`` file (``kept``: verdicts carried over from
    the last run, by name), and the survivors' diffs."""
    codes = exit_codes(stage_dir, path)
    counts: dict[str, int] = {}
    by_status: dict[str, list[str]] = {}
    for name, code in sorted(codes.items()):
        status = kept[name] if name in kept else status_by_exit_code[code]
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
        "tests": tests,
        "date": datetime.datetime.now().isoformat(timespec="seconds"),
        "seconds": seconds,
        "carried_over": len(kept),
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


def previous_run(stage_dir: Path, path: str) -> tuple[dict, bytes]:
    """The last run's summary and the mutated file it staged (for ``--rerun``)."""
    summary_path = stage_dir / "summary.json"
    if not summary_path.exists():
        raise SystemExit(f"--rerun: no {summary_path}; run the module once first")
    return json.loads(summary_path.read_text()), (stage_dir / path).read_bytes()


def source_of(path: str, rev: str | None) -> bytes:
    """The file that is staged at ``path`` (``spcoae_torch/planners/x.py`` is ``planners/x.py``
    of the repository), as of commit ``rev`` or (``None``) in the working tree."""
    parts = Path(path).parts
    inside = Path(*parts[1:]) if parts[0] == "spcoae_torch" and parts[1] in MAPPED else Path(path)
    if rev is None:
        return (ROOT / inside).read_bytes()
    return subprocess.run(
        ["git", "-C", str(ROOT), "show", f"{rev}:{inside.as_posix()}"],
        check=True,
        capture_output=True,
    ).stdout


def run_module(module: str, args: argparse.Namespace, base: dict) -> dict:
    path, tests = MODULES[module]
    tests = args.select or tests
    stage_dir = OUT / module
    previous, previous_file = previous_run(stage_dir, path) if args.rerun else (None, b"")
    names: list[str] = []
    if previous is not None:
        names = sorted(n for group in previous["not_killed"].values() for n in group)
        if not names:
            print(f"[{module}] the last run killed every mutant: nothing to re-run")
            return previous
        if source_of(path, None if args.worktree else args.rev) != previous_file:
            raise SystemExit(
                f"--rerun: {path} differs from the one the last run mutated "
                f"({previous['staged']}); run the whole module instead"
            )
    if args.only:
        if previous is not None:
            raise SystemExit("--only and --rerun: choose one")
        names = list(args.only)
    tests_from = "worktree" if args.tests_worktree else args.tests_rev
    staged = stage(stage_dir, None if args.worktree else args.rev, tests_from)
    if previous is not None:
        staged = f"{previous['staged']}; its {len(names)} not killed re-run with {staged}"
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
    command += ["--max-children", str(args.children), *names]
    log = stage_dir / "mutmut.log"
    start = time.monotonic()
    with open(log, "w") as handle:
        result = subprocess.run(
            ["nice", "-n", "19", *command],
            cwd=stage_dir,
            env=env,
            stdout=handle,
            stderr=subprocess.STDOUT,
        )
    seconds = round(time.monotonic() - start)
    if result.returncode != 0:
        print(f"[{module}] mutmut exited with {result.returncode}; see {log}")
    kept = {}
    if previous is not None:  # the last run's verdicts of the mutants not re-run
        codes = exit_codes(stage_dir, path)
        kept = {n: "killed" for n in previous_killed(previous, codes, names)}
    summary = summarise(stage_dir, module, path, staged, tests, seconds, kept)
    print(
        f"[{module}] killed {summary['killed']} / {summary['total']} "
        f"({summary['counts']}) in {seconds} s; summary in {stage_dir / 'summary.json'}"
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
    tests = parser.add_mutually_exclusive_group()
    tests.add_argument(
        "--tests-worktree", action="store_true", help="with --rev: tests from the working tree"
    )
    tests.add_argument("--tests-rev", help="with --rev: tests from this commit")
    parser.add_argument("--children", type=int, default=1, help="parallel mutants (default 1)")
    parser.add_argument(
        "--rerun", action="store_true", help="re-run only the last run's mutants not killed"
    )
    parser.add_argument(
        "--select", nargs="+", metavar="TEST", help="these tests instead of the module's own"
    )
    parser.add_argument(
        "--only",
        nargs="+",
        metavar="PATTERN",
        help="only the mutants whose names match these fnmatch patterns (e.g. the functions a "
        "change touched: 'spcoae_torch.models.quadratic_forms.x_mahalanobis__mutmut_*')",
    )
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
