"""A run as a robot lives it: the reported pose, the ESS before resampling, no scores without a
ground truth, a failed start that leaves nothing, a resume from anywhere with its own teacher."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pytest
from test_empty_observations import tiny_map

from spcoae_torch import Explorer, ParticleFilter, load_environment, make_planner, paper_model
from spcoae_torch.cli import main
from spcoae_torch.exploration.config import RunConfig
from spcoae_torch.exploration.explorer import PoseWarning
from spcoae_torch.exploration.session import explore

ENV = "default:11"
QUIET = ["--quiet", "--no-tensorboard", "--threads", "1"]


@pytest.fixture(scope="module")
def env():
    return load_environment(ENV)


def test_tell_takes_the_pose_the_robot_reports(env):
    explorer = Explorer(ParticleFilter(paper_model(), 30, seed=0), make_planner("nearest"), env)
    decision = explorer.ask()
    short = (env.start + decision.position) / 2  # stopped half way, on the path
    short = decision.path[len(decision.path) // 2]
    explorer.tell({"position": short, "words": ["hall"]}, decision)
    np.testing.assert_array_equal(explorer.state.position, short)
    # The next decision's travel costs start where the robot is, not at the destination.
    np.testing.assert_allclose(
        explorer.ask().utilities[~explorer.state.visited],
        -env.travel_costs(short)[~explorer.state.visited],
    )


def test_a_pose_off_the_free_space_is_snapped_and_said(env):
    explorer = Explorer(ParticleFilter(paper_model(), 30, seed=0), make_planner("nearest"), env)
    decision = explorer.ask()
    wall = np.array([env.map.origin[0] - 1.0, env.map.origin[1] - 1.0])  # off the map
    with pytest.warns(PoseWarning, match="off the free space"):
        explorer.tell({"position": wall, "words": ["hall"]}, decision)
    assert bool(env.map.is_free(explorer.state.position[None])[0])
    assert np.isfinite(env.travel_costs(explorer.state.position)).all()


def test_the_ess_is_recorded_before_resampling(tmp_path):
    summary = explore(
        tmp_path / "r",
        {"env": ENV, "planner": "random", "particles": 50, "steps": 8},
        progress=False,
        tensorboard=False,
    )
    assert summary["steps"] == 8
    rows = [r.split(",") for r in (tmp_path / "r" / "steps.csv").read_text().splitlines()]
    ess = [float(v) for v in np.array(rows[1:])[:, rows[0].index("ess")]]
    assert all(0 < e <= 50 + 1e-9 for e in ess)
    assert min(ess) < 49.9  # after resampling every step it would always be R


def test_a_map_without_labels_scores_nothing(tmp_path):
    yaml_path = tiny_map(tmp_path)
    out = tmp_path / "r"
    code = main(["explore", "--env", str(yaml_path), "--particles", "20", "--steps", "3",
                 "--out", str(out), "--quiet", "--threads", "1"])  # fmt: skip
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    assert "ari_C_padded" not in summary and "nms_C" not in summary
    assert summary["ground_truth"].startswith("none")
    header = (out / "steps.csv").read_text().splitlines()[0].split(",")
    assert not [c for c in header if c.startswith("ari")] and "ess" in header
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(str(out / "tensorboard"), size_guidance={"tensors": 0})
    events.Reload()
    assert not [t for t in events.Tags()["scalars"] if "ari" in t]
    assert "run/ground_truth/text_summary" in events.Tags()["tensors"]


@pytest.mark.parametrize(
    "bad",
    [["--env", "nosuch"], ["--modality", "vision"], ["--env", "default:11", "--hyper", "x"]],
)
def test_a_failed_start_writes_nothing_and_the_retry_runs(tmp_path, bad):
    out = tmp_path / "r"
    with warnings.catch_warnings(), pytest.raises(SystemExit, match="2"):
        warnings.simplefilter("ignore")
        code = main(["explore", *bad, "--out", str(out), *QUIET])
        raise SystemExit(code)
    assert not out.exists()
    args = ["explore", "--env", ENV, "--planner", "random", "--particles", "10", "--steps", "2"]
    assert main([*args, "--out", str(out), *QUIET]) == 0


def test_resume_works_from_another_directory(tmp_path, monkeypatch):
    maps = tmp_path / "maps"
    maps.mkdir()
    tiny_map(maps)
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    args = ["explore", "--env", "../maps/room.yaml", "--particles", "10", "--steps", "2"]
    assert main([*args, "--out", "r", *QUIET]) == 0
    stored = RunConfig.from_dict(json.loads((work / "r" / "config.json").read_text()))
    assert stored.env.name == str(maps / "room.yaml")  # absolute, resolved
    monkeypatch.chdir(tmp_path)
    assert main(["explore", "--resume", "work/r", "--steps", "3", *QUIET]) == 0
    assert len((work / "r" / "observations.jsonl").read_text().splitlines()) == 3


def test_resume_keeps_the_teacher_and_a_switch_is_explicit(tmp_path, monkeypatch):
    out = tmp_path / "r"
    answers = iter(["kitchen", "hall", "bedroom"])
    monkeypatch.setattr("builtins.input", lambda prompt="": next(answers))
    base = ["explore", "--env", ENV, "--planner", "nearest", "--particles", "10"]
    assert main([*base, "--steps", "1", "--interactive", "--out", str(out), *QUIET]) == 0
    assert RunConfig.from_dict(json.loads((out / "config.json").read_text())).teacher == "prompt"
    # Resumed without any flag: the person is asked again, not the simulated teacher.
    assert main(["explore", "--resume", str(out), "--steps", "2", *QUIET]) == 0
    log = [json.loads(line) for line in (out / "observations.jsonl").read_text().splitlines()]
    assert [r["observation"]["words"] for r in log] == [["kitchen"], ["hall"]]
    # A switch to the simulated teacher says so in the flag and is recorded.
    assert main(["explore", "--resume", str(out), "--steps", "3", "--teacher", "simulated",
                 *QUIET]) == 0  # fmt: skip
    assert json.loads((out / "config.json").read_text())["teacher"] == "simulated"
    env = load_environment(ENV)
    third = json.loads((out / "observations.jsonl").read_text().splitlines()[2])
    assert third["observation"]["words"] == env.words[third["candidate"]]


def test_bad_values_are_parse_errors(capsys, tmp_path):
    for bad in (["--patience", "0"], ["--device", "gpu"], ["--steps", "-1"], ["--eta", "-2"]):
        with pytest.raises(SystemExit) as stop:
            main(["explore", *bad, "--out", str(tmp_path / "r")])
        assert stop.value.code == 2
        err = capsys.readouterr().err
        assert "Traceback" not in err and err.count("error:") == 1, bad
        assert err.splitlines()[-1].startswith("spcoae explore: error: "), bad
    assert not Path(tmp_path / "r").exists()
