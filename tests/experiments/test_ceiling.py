"""Experiment I's batch-posterior ceiling per home: the value is ``posterior_of_run``'s on the
home's first full run, every method's row of the home carries it, the cache is used only for
the same run and settings, and capped runs (not every candidate) have none."""

from __future__ import annotations

import pytest
from miniature import rows_of

from spcoae_torch.errors import UserError
from spcoae_torch.experiments import ceiling as ceiling_module
from spcoae_torch.experiments.ceiling import CEILING_COLUMNS, CeilingSettings
from spcoae_torch.experiments.exp1 import run_exp1
from spcoae_torch.exploration.batch_posterior import posterior_of_run

HOME = "home=default:11"  # 44 candidates
SMALL = CeilingSettings(chains=2, sweeps=4, seed=3)
OPTIONS = dict(
    homes=HOME, methods="random,nearest", trials=1, particles=20, pseudo=2, progress=False
)


@pytest.fixture(scope="module")
def full(tmp_path_factory):
    out = tmp_path_factory.mktemp("ceiling")
    run_exp1(out, **OPTIONS, pictures=False, ceiling=SMALL)
    return out


def test_the_ceiling_is_the_batch_posterior_of_the_first_full_run(full):
    (row,) = rows_of(full / "ceiling.csv")
    assert list(row) == CEILING_COLUMNS
    # "nearest" sorts before "random": its trial 0 gave the data set
    assert row["run"] == "runs/default-11/nearest/trial0" and row["observations"] == "44"
    report = posterior_of_run(full / row["run"], chains=2, sweeps=4, seed=3)
    batch = report["batch_posterior"]
    for key in ("expected_ari_C", "expected_ari_i", "best_log_joint", "truth_log_joint"):
        assert float(row[key]) == pytest.approx(batch[key], rel=1e-5), key
    assert -1 <= float(row["expected_ari_C"]) <= 1 and float(row["best_log_joint"]) < 0
    by_home = rows_of(full / "table_by_home.csv")
    assert {r["method"] for r in by_home} == {"random", "nearest"}
    for r in by_home:
        assert r["ceiling_ari_C"] == row["expected_ari_C"]
        assert r["ceiling_ari_i"] == row["expected_ari_i"]


def test_aggregating_again_uses_the_cache_and_other_settings_sample_again(full, monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("sampled again")

    monkeypatch.setattr(ceiling_module, "posterior_of_run", refuse)
    before = (full / "ceiling.csv").read_text()
    run_exp1(full, **OPTIONS, pictures=False, aggregate_only=True, ceiling=SMALL)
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
