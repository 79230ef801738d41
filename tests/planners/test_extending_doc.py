"""docs/extending.md's "A new planner": its first Python block, saved as one new module of the
planners package, is at once a ``spcoae explore --planner`` and an experiment method."""

from __future__ import annotations

import csv
import os
import re
from pathlib import Path

import pytest

import spcoae_torch.planners as package
from spcoae_torch.cli import main
from spcoae_torch.experiments.methods import parse_method
from spcoae_torch.planners import make_planner, planners

DOC = Path(__file__).resolve().parents[2] / "docs" / "extending.md"


def doc_planner_module() -> str:
    """The first Python code block of the section "A new planner"."""
    text = DOC.read_text(encoding="utf-8")
    section = text[text.index("\n## A new planner\n") :]
    section = section[: section.index("\n## ", 1)]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


@pytest.fixture
def saved_planner():
    """The block saved as ``planners/<tmp>.py`` (found by a fresh discovery), then removed:
    yields the name it registered."""
    before = set(planners())
    path = Path(package.__path__[0]) / f"_doc_planner_{os.getpid()}.py"
    path.write_text(doc_planner_module(), encoding="utf-8")
    try:
        added = set(planners(refresh=True)) - before
        assert len(added) == 1, added
        yield added.pop()
    finally:
        path.unlink(missing_ok=True)
        left = set(planners(refresh=True))
    assert left == before  # the registry forgets a removed module's planner


def test_the_doc_planner_is_one_file_away_from_the_commands(saved_planner, tmp_path):
    name = saved_planner
    out = tmp_path / "run"
    argv = ["explore", "--planner", name, "--env", "default:11", "--particles", "20"]
    argv += ["--steps", "3", "--quiet", "--no-tensorboard", "--out", str(out)]
    assert main(argv) == 0
    with open(out / "steps.csv", newline="") as f:
        assert len(list(csv.DictReader(f))) == 3
    method = parse_method(name)
    assert method.planner == name
    assert parse_method(f"{name}@eta=0").planner_config().build().eta == 0
    planner = make_planner(name, eta=0.01)
    assert planner.eta == 0.01
    with pytest.raises(ValueError, match="eta"):
        make_planner(name, eta=-1.0)
