"""``spcoae posterior RUN``: the batch posterior of a run's observations beside its filter."""

from __future__ import annotations

import json

import pytest

from spcoae_torch.cli.main import main
from spcoae_torch.engine.gibbs import log_joint
from spcoae_torch.engine.observation_log import encode_observations
from spcoae_torch.exploration.batch_posterior import finite, posterior_of_run
from spcoae_torch.exploration.session import restore_explorer
from spcoae_torch.observation import Observation

RUN = ["--env", "default:11", "--particles", "30", "--pseudo", "2"]
RUN += ["--steps", "8", "--quiet", "--no-tensorboard"]


@pytest.fixture(scope="module")
def run_folder(tmp_path_factory):
    out = tmp_path_factory.mktemp("posterior") / "r"
    assert main(["explore", *RUN, "--rejuvenate", "1", "--out", str(out)]) == 0
    return out


def test_posterior_prints_the_batch_posterior_beside_the_filter(run_folder, capsys):
    capsys.readouterr()
    args = ["posterior", str(run_folder), "--chains", "4", "--sweeps", "6", "--seed", "2"]
    assert main(args) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["observations"] == 8 and report["word_predictive"] == "paper"
    batch, filt = report["batch_posterior"], report["filter"]
    assert batch["chains"] == 4 and batch["sweeps"] == 6 and batch["burn_in"] == 3
    assert [c["start"] for c in batch["convergence"]["chains"]] == ["truth"] * 2 + ["random"] * 2
    for side in (batch, filt):
        assert -1.0 <= side["expected_ari_C"] <= 1.0 and -1.0 <= side["expected_ari_i"] <= 1.0
        assert side["best_log_joint"] < 0
    assert batch["best_log_joint"] >= batch["mean_log_joint"]
    assert filt["particles"] == 30 and filt["observations"] == 8 and filt["rejuvenate"] == 1
    assert 1 <= filt["distinct_histories"] <= 30
    # the filter's log joints are those of the same function on the same data
    pf = restore_explorer(run_folder).filter
    records = [json.loads(line) for line in (run_folder / "observations.jsonl").open()]
    log = encode_observations(pf.model, [Observation(r["observation"]) for r in records])
    joints = log_joint(pf.model, log, pf.state.concepts, pf.state.positions)
    assert filt["best_log_joint"] == pytest.approx(float(joints.max()), abs=1e-9)


def test_posterior_is_seeded(run_folder):
    a = posterior_of_run(run_folder, chains=2, sweeps=3, seed=5)
    b = posterior_of_run(run_folder, chains=2, sweeps=3, seed=5)
    a["batch_posterior"].pop("seconds"), b["batch_posterior"].pop("seconds")
    assert finite(a) == finite(b)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--chains", "0"], "--chains"),
        (["--sweeps", "0"], "--sweeps"),
        (["--burn-in", "9", "--sweeps", "5"], "--burn-in"),
        (["--seed", "-1"], "--seed"),
    ],
)
def test_bad_options_exit_2(run_folder, capsys, args, message):
    assert main(["posterior", str(run_folder), *args]) == 2
    assert message in capsys.readouterr().err


def test_a_folder_without_a_run_exits_2(tmp_path, capsys):
    assert main(["posterior", str(tmp_path / "none")]) == 2
    assert "no run" in capsys.readouterr().err


def test_the_filter_section_can_be_left_out(run_folder):
    with_filter = posterior_of_run(run_folder, chains=2, sweeps=3, seed=5)
    without = posterior_of_run(run_folder, chains=2, sweeps=3, seed=5, with_filter=False)
    assert without["filter"] is None and with_filter["filter"] is not None
    for report in (with_filter, without):
        report["batch_posterior"].pop("seconds")
    assert finite(without["batch_posterior"]) == finite(with_filter["batch_posterior"])
