"""Experiment I's batch-posterior ceiling per home: every full run of a home learns the same
data set, the ceiling is the random-start chains' expected ARI of ``posterior_of_run`` on it
when the chains agree (empty when they do not), every method's row of the home carries it,
the cache is used only for the same run and settings, and capped runs have none."""

from __future__ import annotations

import json

import pytest
from miniature import rows_of

from spcoae_torch.errors import UserError
from spcoae_torch.experiments import ceiling as ceiling_module
from spcoae_torch.experiments.ceiling import CEILING_COLUMNS, RHAT_MAX, CeilingSettings
from spcoae_torch.experiments.exp1 import plan_exp1, run_exp1
from spcoae_torch.experiments.homes import resolve_homes
from spcoae_torch.experiments.methods import parse_methods
from spcoae_torch.experiments.results import load_results
from spcoae_torch.exploration.batch_posterior import posterior_of_run

HOME = "home=default:11"  # 44 candidates
SETTINGS = CeilingSettings(chains=2, sweeps=40, seed=3)
OPTIONS = dict(
    homes=HOME, methods="random,nearest", trials=1, particles=20, pseudo=2, progress=False
)
RUNS = "runs/default-11"


@pytest.fixture(scope="module")
def full(tmp_path_factory):
    out = tmp_path_factory.mktemp("ceiling")
    run_exp1(out, **OPTIONS, pictures=False, ceiling=SETTINGS)
    return out


def test_every_full_run_learns_the_same_data_set_in_another_order(full):
    def records(method):
        path = full / RUNS / method / "trial0" / "observations.jsonl"
        lines = [json.loads(line) for line in path.read_text().splitlines()]
        return [(r["candidate"], json.dumps(r["observation"], sort_keys=True)) for r in lines]

    nearest, random = records("nearest"), records("random")
    assert nearest != random and sorted(nearest) == sorted(random)
    assert len({candidate for candidate, _ in nearest}) == 44


def test_the_ceiling_is_the_random_start_chains_expected_ari(full):
    (row,) = rows_of(full / "ceiling.csv")
    assert list(row) == CEILING_COLUMNS
    # "nearest" sorts before "random": its trial 0 gave the data set
    assert row["run"] == f"{RUNS}/nearest/trial0" and row["observations"] == "44"
    report = posterior_of_run(full / row["run"], chains=2, sweeps=40, seed=3, with_filter=False)
    report = report["batch_posterior"]
    chains = report["convergence"]["chains"]
    assert [c["start"] for c in chains] == ["truth", "random"]
    rhat = report["convergence"]["rhat_log_joint"]
    assert row["converged"] == "True" and rhat <= RHAT_MAX
    for x in ("C", "i"):
        assert float(row[f"ari_{x}"]) == pytest.approx(chains[1][f"ari_{x}"], rel=1e-5)
        assert float(row[f"ari_{x}_truth_starts"]) == pytest.approx(chains[0][f"ari_{x}"], rel=1e-5)
    assert float(row["rhat_log_joint"]) == pytest.approx(rhat, rel=1e-5)
    assert float(row["best_log_joint"]) >= float(row["truth_log_joint"]) - 1e-6
    by_home = rows_of(full / "table_by_home.csv")
    assert {r["method"] for r in by_home} == {"random", "nearest"}
    for r in by_home:
        assert r["ceiling_ari_C"] == row["ari_C"] and r["ceiling_ari_i"] == row["ari_i"]


def test_chains_that_do_not_agree_give_no_ceiling(full, tmp_path):
    # four sweeps keep too few draws for a split R-hat: the chains are not known to agree
    runs = plan_exp1(full, resolve_homes(HOME), parse_methods("nearest"), particles=20, pseudo=2)
    run = ceiling_module.full_run(load_results(runs[:1]), "default-11")
    row = ceiling_module.home_ceiling(run, tmp_path, CeilingSettings(chains=2, sweeps=4))
    assert row["converged"] is False and row["ari_C"] is None and row["ari_i"] is None
    assert row["ari_C_random_starts"] is not None


def test_aggregating_again_uses_the_cache_and_other_settings_sample_again(full, monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("sampled again")

    monkeypatch.setattr(ceiling_module, "posterior_of_run", refuse)
    before = (full / "ceiling.csv").read_text()
    run_exp1(full, **OPTIONS, pictures=False, aggregate_only=True, ceiling=SETTINGS)
    assert (full / "ceiling.csv").read_text() == before
    with pytest.raises(AssertionError, match="sampled again"):
        run_exp1(
            full,
            **OPTIONS,
            pictures=False,
            aggregate_only=True,
            ceiling=CeilingSettings(chains=2, sweeps=5, seed=3),
        )


def test_capped_runs_have_no_ceiling(tmp_path):
    run_exp1(tmp_path, **{**OPTIONS, "methods": "nearest"}, steps=3, pictures=False)
    assert rows_of(tmp_path / "ceiling.csv") == []
    (row,) = rows_of(tmp_path / "table_by_home.csv")
    assert row["ceiling_ari_C"] == "" and row["ceiling_ari_i"] == ""


def test_bad_settings_are_refused():
    with pytest.raises(UserError, match="ceiling sweeps"):
        CeilingSettings(sweeps=0)
    with pytest.raises(UserError, match="ceiling chains must be >= 2"):
        CeilingSettings(chains=1)
