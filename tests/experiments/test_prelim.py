"""A miniature of the preliminary experiment (three cheap patterns, two trials, few steps):
every output, the table's columns, the patterns' R and J, and the paper's letters."""

from __future__ import annotations

import json

import pytest
import torch
from miniature import rows_of, run_once

from spcoae_torch.cli import main
from spcoae_torch.errors import UserError
from spcoae_torch.experiments.prelim import PATTERNS, TABLE_COLUMNS, parse_patterns, run_prelim

MINI = dict(home="default:11", patterns="C,G,H", trials=2, steps=5, progress=False)


@pytest.fixture(scope="module")
def mini(tmp_path_factory):
    return run_once(tmp_path_factory, "prelim", run_prelim, **MINI)


def test_every_output_is_written(mini):
    out, _ = mini
    for name in (
        "plan.json",
        "table.csv",
        "table.md",
        "curves.csv",
        "figures/E-H.png",  # G and H of E-H
        "figures/C-G.png",
        "figures/all.png",
        "pictures.png",
    ):
        assert (out / name).is_file(), name
    assert not (out / "figures" / "A-E.png").exists()  # neither A nor E was run
    for pattern in "CGH":
        for trial in (0, 1):
            run = out / "runs" / "default-11" / pattern / f"trial{trial}"
            config = json.loads((run / "config.json").read_text())
            assert (config["filter"]["particles"], config["planner"]["num_pseudo"]) == (
                PATTERNS[pattern]
            )
            assert config["seed"] == trial and config["planner"]["name"] == "ig"
            assert json.loads((run / "summary.json").read_text())["steps"] == 5


def test_table(mini):
    out, table = mini
    rows = rows_of(out / "table.csv")
    assert list(rows[0]) == TABLE_COLUMNS
    assert [(r["pattern"], int(r["R"]), int(r["J"])) for r in rows] == [
        ("C", 10, 1),
        ("G", 10, 10),
        ("H", 1, 10),
    ]
    assert all(int(r["runs"]) == 2 for r in rows)
    assert all(float(r["seconds_total_mean"]) > float(r["seconds_per_step_mean"]) > 0 for r in rows)
    assert "| C | 10 | 1 |" in (out / "table.md").read_text()
    curves = rows_of(out / "curves.csv")
    assert len(curves) == 3 * 5 and "seconds_mean" in curves[0]


def test_the_command_aggregates_again(mini, capsys):
    out, _ = mini
    argv = ["prelim", "--home", "default:11", "--patterns", "C,G,H", "--trials", "2"]
    argv += ["--steps", "5", "--out", str(out), "--aggregate-only", "--no-pictures", "--quiet"]
    assert main(argv) == 0
    assert "| G | 10 | 10 |" in capsys.readouterr().out


def test_the_papers_patterns():
    assert list(PATTERNS) == list("ABCDEFGHKL")  # the paper skips I and J
    assert PATTERNS["E"] == (1000, 10) and PATTERNS["K"] == (1500, 10)
    assert PATTERNS["L"] == (500, 10) and PATTERNS["D"] == (1, 1)
    assert parse_patterns("a, e,A") == ["A", "E"]
    assert parse_patterns(None) == list(PATTERNS)
    for bad in ("I", "J", ""):
        with pytest.raises(UserError):
            parse_patterns(bad)


def test_on_a_sigverse_home(tmp_path, sigverse_dir):
    torch.set_num_threads(1)
    rows = run_prelim(
        tmp_path,
        home=str(sigverse_dir / "3LDK_03"),
        patterns="G,H",
        trials=1,
        steps=3,
        progress=False,
    )
    assert [r["pattern"] for r in rows] == ["G", "H"]
    assert (tmp_path / "runs" / "3LDK_03" / "H" / "trial0" / "summary.json").is_file()
    assert (tmp_path / "figures" / "E-H.png").is_file()
