"""A miniature of Experiment I (one home, two methods, two trials, few particles and steps):
every output, the table's columns, seeds paired by trial, resume, the process pool, parsing of
methods and homes, and the statistics."""

from __future__ import annotations

import csv
import json
import os

import numpy as np
import pytest
import torch
from miniature import rows_of, run_once
from scipy import stats as scipy_stats

from spcoae_torch.cli import main
from spcoae_torch.errors import UserError
from spcoae_torch.experiments.aggregate import TABLE_COLUMNS, TESTED, table_markdown
from spcoae_torch.experiments.exp1 import plan_exp1, run_exp1
from spcoae_torch.experiments.homes import Home, resolve_homes
from spcoae_torch.experiments.methods import Method, parse_method, parse_methods
from spcoae_torch.experiments.runner import run_all, status
from spcoae_torch.experiments.stats import STATS_COLUMNS, pairwise, welch

HOME = "home=default:11"  # the generated home of seed 11: 6 rooms, 44 candidates
MINI = dict(
    homes=HOME, methods="ig-cost,random", trials=2, particles=20, pseudo=2, steps=6, progress=False
)


@pytest.fixture(scope="module")
def mini(tmp_path_factory):
    return run_once(tmp_path_factory, "exp1", run_exp1, **MINI)


def test_every_output_is_written(mini):
    out, _ = mini
    for name in (
        "plan.json",
        "table.csv",
        "table.md",
        "table_by_home.csv",
        "curves.csv",
        "curves/default-11.png",
        "efficiency.png",
        "stats.csv",
        "place_pairs.csv",
        "place_pairs_summary.csv",
        "pictures/default-11.png",
    ):
        assert (out / name).is_file(), name
    for method in ("ig-cost", "random"):
        for trial in (0, 1):
            run = out / "runs" / "default-11" / method / f"trial{trial}"
            for name in ("config.json", "observations.jsonl", "checkpoint.pt", "steps.csv"):
                assert (run / name).is_file(), (run, name)
            assert json.loads((run / "summary.json").read_text())["steps"] == 6


def test_place_pairs_cover_every_pair_of_places(mini):
    from spcoae_torch.envs import load_environment
    from spcoae_torch.experiments.place_pairs import PAIR_COLUMNS

    out, _ = mini
    rows = rows_of(out / "place_pairs.csv")
    assert list(rows[0]) == PAIR_COLUMNS
    places = load_environment("default:11").n_places
    for method in ("ig-cost", "random"):
        mine = [r for r in rows if r["method"] == method]
        assert len(mine) == places * (places + 1) // 2
        assert all(r["runs"] == "2" for r in mine)
        assert all(r["shared_word"] == "True" for r in mine if r["place_a"] == r["place_b"])
        values = [float(r["same_C_mean"]) for r in mine if r["same_C_mean"]]
        assert values and all(0 <= v <= 1 for v in values)


def test_table_has_the_papers_columns(mini):
    out, table = mini
    rows = rows_of(out / "table.csv")
    assert list(rows[0]) == TABLE_COLUMNS
    assert [r["method"] for r in rows] == ["ig-cost", "random"]
    assert [r["label"] for r in rows] == ["SpCoAE with travel cost", "Random"]
    assert all(int(r["runs"]) == 2 and int(r["homes"]) == 1 for r in rows)
    for stem in ("ari_C", "ari_i", "travel"):
        assert all(r[f"{stem}_mean"] != "" and r[f"{stem}_std"] != "" for r in rows)
    finals = [
        json.loads((out / "runs/default-11/ig-cost" / f"trial{k}/summary.json").read_text())
        for k in (0, 1)
    ]
    assert table[0]["ari_C_mean"] == pytest.approx(np.mean([s["ari_C_padded"] for s in finals]))
    assert table[0]["travel_std"] == pytest.approx(
        np.std([s["travel_cells_per_step"] for s in finals], ddof=1)
    )
    text = (out / "table.md").read_text()
    assert "SpCoAE with travel cost" in text and "Travel distance [cells/step]" in text
    assert len(rows_of(out / "table_by_home.csv")) == 2


def test_curves_and_stats(mini):
    out, _ = mini
    curves = rows_of(out / "curves.csv")
    assert len(curves) == 2 * 6  # one home: by step, per method
    assert {"ari_C_mean", "ari_C_padded_std", "cumulative_cells_mean"} <= set(curves[0])
    stats = rows_of(out / "stats.csv")
    assert list(stats[0]) == STATS_COLUMNS
    assert [r["metric"] for r in stats] == list(TESTED)  # one pair of methods per metric


def test_seeds_are_paired_by_trial(mini):
    out, _ = mini
    for trial in (0, 1):
        seeds = {
            json.loads((out / f"runs/default-11/{m}/trial{trial}/config.json").read_text())["seed"]
            for m in ("ig-cost", "random")
        }
        assert seeds == {trial}


def test_a_finished_run_is_not_run_again_and_a_broken_one_resumes(mini):
    out, _ = mini
    runs = plan_exp1(out, resolve_homes(HOME), parse_methods("ig-cost"), trials=2, **_sizes())
    assert {status(r) for r in runs} == {"done"}
    stamp = os.stat(runs[0].folder / "summary.json").st_mtime_ns
    (runs[1].folder / "summary.json").unlink()  # as if killed before the end, and before
    (runs[1].folder / "checkpoint.pt").unlink()  # its first checkpoint: all replayed from the log
    assert status(runs[1]) == "partial"
    before = (runs[1].folder / "steps.csv").read_text()
    run_all(runs, progress=False)
    assert os.stat(runs[0].folder / "summary.json").st_mtime_ns == stamp
    after = rows_of(runs[1].folder / "steps.csv")
    expected = list(csv.DictReader(before.splitlines()))
    assert [r["candidate"] for r in after] == [r["candidate"] for r in expected]


def test_other_settings_in_the_same_folder_are_refused(mini):
    out, _ = mini
    with pytest.raises(UserError, match="other settings"):
        run_exp1(out, **{**MINI, "particles": 21})
    with pytest.raises(UserError, match="more steps"):
        run_exp1(out, **{**MINI, "steps": 3})


def test_the_command_aggregates_again(mini, capsys):
    out, _ = mini
    argv = ["exp1", "--homes", HOME, "--methods", "ig-cost,random", "--trials", "2"]
    argv += ["--particles", "20", "--pseudo", "2", "--steps", "6", "--out", str(out)]
    assert main([*argv, "--aggregate-only", "--no-pictures", "--quiet"]) == 0
    assert "SpCoAE with travel cost" in capsys.readouterr().out
    assert main([*argv[:-2], "--trials", "0", "--out", str(out)]) == 2


def test_runs_in_worker_processes(tmp_path):
    summaries = run_exp1(
        tmp_path,
        **{**MINI, "methods": "nearest", "steps": 3, "workers": 2, "pictures": False},
    )
    assert summaries[0]["runs"] == 2
    single = run_exp1(
        tmp_path / "one", **{**MINI, "methods": "nearest", "steps": 3, "pictures": False}
    )
    assert single[0]["ari_C_mean"] == pytest.approx(summaries[0]["ari_C_mean"])


def test_a_capped_run_is_extended_to_every_candidate(tmp_path):
    options = {**MINI, "methods": "nearest", "trials": 1, "pictures": False}
    run_exp1(tmp_path, **{**options, "steps": 3})
    run = tmp_path / "runs" / "default-11" / "nearest" / "trial0"
    first = rows_of(run / "steps.csv")
    table = run_exp1(tmp_path, **{**options, "steps": None})
    rows = rows_of(run / "steps.csv")
    assert len(rows) == 44 and rows[:3] == first
    assert json.loads((run / "config.json").read_text())["steps"] is None
    assert table[0]["runs"] == 1


def _sizes():
    return dict(particles=20, pseudo=2, steps=6)


# -- methods and homes --------------------------------------------------------------------------


def test_methods_name_a_planner_a_form_and_overrides():
    assert parse_method("ig") == Method("ig")
    assert parse_method("ig:paper").name == "ig"
    method = parse_method("ig-cost:bayes@R=100@eta=0.01")
    assert method == Method("ig-cost", (("form", "bayes"), ("eta", 0.01)), particles=100)
    assert method.name == "ig-cost:bayes@R=100@eta=0.01"
    assert method.folder == "ig-cost_bayes_R100_eta0.01"
    config = method.run_config(pseudo=7)
    assert (config.planner.name, config.filter.particles) == ("ig-cost", 100)
    assert config.planner.values() == {
        "form": "bayes",
        "num_pseudo": 7,  # the experiment's J where the method sets none
        "sampler": "auto",
        "mode": "sample",
        "normalise": False,
        "eta": 0.01,
    }
    assert parse_method("entropy@R=100").label == "Algorithm 3 (R=100)"
    assert parse_method("ig-min:conditional").label == "IG min (conditional)"
    assert [m.name for m in parse_methods("ig,ig-cost,random,nearest,ig-min")] == [
        "ig",
        "ig-cost",
        "random",
        "nearest",
        "ig-min",
    ]


@pytest.mark.parametrize(
    "text, message",
    [
        ("foo", "unknown planner"),
        ("ig:fast", "form must be one of paper, conditional, bayes"),
        ("random:bayes", "takes no :bayes"),
        ("entropy:conditional", "takes no :conditional"),
        ("nearest@eta=0.1", "takes no option 'eta'"),
        ("ig@R=0", "must be"),
        ("ig@J=0", "must be an int >= 1"),
        ("ig@Q=3", "takes no option 'Q'; it takes R, form, J, sampler"),
        ("ig@R=x", "not a number"),
    ],
)
def test_bad_methods_are_refused(text, message):
    with pytest.raises(UserError, match=message):
        parse_method(text)


def test_a_method_given_twice_is_refused():
    with pytest.raises(UserError, match="twice"):
        parse_methods("ig,ig:paper")


def test_homes():
    assert resolve_homes("default:3") == [Home(f"default-{k}", f"default:{k}") for k in range(3)]
    assert resolve_homes("home=default:11, home=flat6:2") == [
        Home("default-11", "default:11"),
        Home("flat6-2", "flat6:2"),
    ]
    with pytest.raises(UserError, match="twice"):
        resolve_homes("default:2,home=default:1")


# -- statistics ---------------------------------------------------------------------------------


def test_welch_and_bonferroni():
    rng = np.random.default_rng(0)
    samples = {"a": rng.normal(0, 1, 20), "b": rng.normal(3, 2, 20), "c": rng.normal(0, 1, 15)}
    rows = pairwise(samples, "m")
    assert [(r["method_a"], r["method_b"]) for r in rows] == [("a", "b"), ("a", "c"), ("b", "c")]
    expected = scipy_stats.ttest_ind(samples["a"], samples["b"], equal_var=False)
    assert rows[0]["p"] == pytest.approx(expected.pvalue)
    assert rows[0]["t"] == pytest.approx(expected.statistic)
    assert rows[0]["p_bonferroni"] == pytest.approx(min(1.0, 3 * expected.pvalue))
    assert rows[0]["significant"] and not rows[1]["significant"]
    assert welch([100, 100, 100], [100, 100]) == (0.0, 1.0)
    assert welch([0, 0, 0], [100, 100])[1] == 0.0


def test_table_markdown_marks_the_best():
    rows = [
        {"label": "x", "runs": 2, **_cells(0.9, 0.8, 20.0)},
        {"label": "y", "runs": 2, **_cells(0.7, 0.95, 10.0)},
    ]
    text = table_markdown(rows)
    assert "**0.900 (0.010)**" in text and "**0.950 (0.010)**" in text
    assert "**10.00 (0.01)**" in text and "| x |" in text


def _cells(c: float, i: float, travel: float) -> dict:
    return {
        "ari_C_mean": c,
        "ari_C_std": 0.01,
        "ari_i_mean": i,
        "ari_i_std": 0.01,
        "travel_mean": travel,
        "travel_std": 0.01,
    }


# -- on a SIGVerse home (skips without the shared data unless SPCOAE_REQUIRE_DATA is set) -------


def test_on_a_sigverse_home(tmp_path, sigverse_dir):
    home = sigverse_dir / "3LDK_03"
    torch.set_num_threads(1)
    rows = run_exp1(
        tmp_path,
        homes=str(home),
        methods="ig,nearest",
        trials=1,
        particles=20,
        pseudo=2,
        steps=4,
        progress=False,
    )
    assert [r["runs"] for r in rows] == [1, 1]
    assert (tmp_path / "pictures" / "3LDK_03.png").is_file()
    assert (tmp_path / "runs" / "3LDK_03" / "nearest" / "trial0" / "summary.json").is_file()


def test_a_method_particle_override_wins(tmp_path):
    from spcoae_torch.experiments.exp1 import plan_exp1
    from spcoae_torch.experiments.homes import resolve_homes
    from spcoae_torch.experiments.methods import parse_method

    runs = plan_exp1(
        tmp_path,
        resolve_homes("home=default:11"),
        [parse_method("entropy@R=100"), parse_method("ig")],
        trials=1,
        particles=1000,
    )
    assert [r.config.filter.particles for r in runs] == [100, 1000]
