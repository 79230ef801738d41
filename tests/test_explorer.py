"""The exploration loop: ask/tell, stopping, revisits, outputs, resume, bad input."""

from __future__ import annotations

import csv
import json
import shutil

import numpy as np
import pytest
import torch

from spcoae_torch.engine import ParticleFilter
from spcoae_torch.engine.factory import paper_model
from spcoae_torch.envs import load_environment
from spcoae_torch.errors import UserError
from spcoae_torch.exploration.collectors import (
    InformationGainSpread,
    columns_of,
    default_collectors,
)
from spcoae_torch.exploration.explorer import ExplorationOver, Explorer
from spcoae_torch.exploration.run_store import LOG
from spcoae_torch.exploration.session import explore
from spcoae_torch.planners.registry import make_planner

ENV = "default:11"  # 6 rooms, 44 candidates


@pytest.fixture(scope="module")
def env():
    return load_environment(ENV)


def make_explorer(env, planner="nearest", R=40, **kw):
    pf = ParticleFilter(paper_model(), R, seed=0)
    return Explorer(pf, make_planner(planner), env, **kw)


def test_ask_tell_moves_the_robot_along_the_path(env):
    explorer = make_explorer(env)
    decision = explorer.ask()
    assert decision.utilities.shape == (env.n_candidates,)
    np.testing.assert_allclose(decision.path[0], env.start, atol=env.map.resolution)
    np.testing.assert_allclose(
        decision.path[-1], env.candidates[decision.index], atol=env.map.resolution
    )
    step = explorer.tell(env.teacher().answer(decision.index))
    assert step.number == 1 and explorer.state.visited[decision.index]
    np.testing.assert_array_equal(explorer.state.position, env.candidates[decision.index])
    assert explorer.state.travel_cells == pytest.approx(decision.travel_cells)
    assert decision.travel_m == pytest.approx(decision.travel_cells * env.map.resolution)


def test_without_revisits_every_candidate_once_then_stop(env):
    explorer = make_explorer(env)
    steps = explorer.run(env.teacher(), steps=10_000)
    assert len(steps) == env.n_candidates
    assert sorted(s.decision.index for s in steps) == list(range(env.n_candidates))
    with pytest.raises(ExplorationOver):
        explorer.ask()


def test_revisits_are_allowed_when_asked(env):
    explorer = make_explorer(env, planner="ig", revisits=True)
    steps = explorer.run(env.teacher(), steps=env.n_candidates + 5)
    assert len(steps) == env.n_candidates + 5
    assert len({s.decision.index for s in steps}) < len(steps)


def test_with_revisits_a_tie_goes_to_a_candidate_not_yet_visited(env):
    # After one observation every particle agrees: the IG is 0 everywhere to rounding, a
    # tie. The first tie would be the candidate just visited, again and again (the robot
    # stayed at its first candidate for 100 steps in 3 of 10 Experiment II seeds).
    explorer = make_explorer(env, planner="ig", revisits=True)
    steps = explorer.run(env.teacher(), steps=2)
    assert all(float(s.decision.information_gain.abs().max()) < 1e-9 for s in steps)
    assert steps[0].decision.index != steps[1].decision.index
    # A visited candidate is still chosen when it is strictly the best.
    utilities = torch.zeros(env.n_candidates, dtype=torch.float64)
    utilities[steps[0].decision.index] = 1.0
    unvisited = torch.as_tensor(~explorer.state.visited)
    assert explorer.planner.select(utilities, prefer=unvisited) == steps[0].decision.index


def expected_stop(bests, threshold, patience):
    """The steps a run takes under the IG stopping rule, by its definition: it stops after the
    step at which the largest IG has been below ``threshold`` ``patience`` times in a row;
    ``(steps, whether it stopped)``."""
    streak = 0
    for n, best in enumerate(bests, 1):
        streak = streak + 1 if best < threshold else 0
        if streak >= patience:
            return n, True
    return len(bests), False


def test_ig_stopping_rule(env):
    free = make_explorer(env, planner="ig", R=30)  # the same decisions, no rule
    bests = [s.decision.max_information_gain for s in free.run(env.teacher(), steps=12)]
    # thresholds at every IG the run saw (its first steps have none: no word is known yet)
    cases = {(t, p): expected_stop(bests, t, p) for t in bests for p in (1, 2, 3, 4)}
    assert len(set(cases.values())) > 2  # the rule's outcome depends on the threshold
    reset = [(t, p) for (t, p), (n, stopped) in cases.items() if p < n and stopped]
    assert reset  # a step above the threshold restarted the streak before the stop
    for threshold, patience in [min(cases, key=cases.get), max(cases, key=cases.get), reset[0]]:
        explorer = make_explorer(env, planner="ig", R=30, stop_below=threshold, patience=patience)
        steps = explorer.run(env.teacher(), steps=12)
        assert (len(steps), explorer.should_stop()) == cases[threshold, patience]


def test_the_ig_columns_are_the_spread_over_the_allowed_candidates(env):
    explorer = make_explorer(env, planner="ig", R=30)
    for step in explorer.run(env.teacher(), steps=3):
        ig = step.decision.information_gain.numpy()[np.asarray(step.decision.allowed)]
        got = InformationGainSpread().fetch(explorer, step)
        want = [ig.max(), ig.min(), ig.mean(), ig.std(ddof=1)]
        np.testing.assert_allclose([got[c] for c in InformationGainSpread.columns], want)
    nearest = make_explorer(env)
    step = nearest.run(env.teacher(), steps=1)[0]
    assert all(np.isnan(v) for v in InformationGainSpread().fetch(nearest, step).values())


def test_tell_with_bad_input_changes_nothing(env):
    explorer = make_explorer(env)
    decision = explorer.ask()
    before = explorer.state_dict()
    with pytest.raises(ValueError, match="finite"):
        explorer.tell({"position": [np.nan, 0.0], "words": ["x"]}, decision)
    after = explorer.state_dict()
    assert after["steps"] == before["steps"] and after["position"] == before["position"]
    assert after["visited"] == before["visited"]


def run_folder(tmp_path, name, **config):
    base = dict(env=ENV, planner="ig-cost", particles=30, pseudo=3, steps=6, seed=4)
    return explore(tmp_path / name, {**base, **config}, progress=False)


def test_outputs_of_a_run(tmp_path):
    summary = run_folder(tmp_path, "run", image_every=2)
    out = tmp_path / "run"
    for name in (
        "config.json",
        LOG,
        "checkpoint.pt",
        "steps.csv",
        "summary.json",
        "final.png",
        "tensorboard",
    ):
        assert (out / name).exists(), name
    keys = {
        "steps",
        "ari_C",
        "ari_i",
        "ari_C_padded",
        "ari_i_padded",
        "nms_C",
        "nms_i",
        "lsr_C",
        "lsr_i",
        "travel_cells_per_step",
        "seconds_per_step",
        "planner",
        "seed",
    }
    assert keys <= set(json.loads((out / "summary.json").read_text()))
    assert summary["steps"] == 6
    rows = list(csv.DictReader(open(out / "steps.csv")))
    assert len(rows) == 6 and list(rows[0]) == columns_of(default_collectors())
    log = [json.loads(line) for line in open(out / LOG)]
    assert [r["step"] for r in log] == [1, 2, 3, 4, 5, 6]
    assert all(set(r["observation"]) == {"position", "words"} for r in log)


def test_tensorboard_events_hold_the_metrics(tmp_path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    run_folder(tmp_path, "run", image_every=3)
    acc = EventAccumulator(
        str(tmp_path / "run" / "tensorboard"), size_guidance={"images": 0, "scalars": 0}
    )
    acc.Reload()
    tags = acc.Tags()
    for column in ("ari_C_padded", "ari_i", "cumulative_cells", "ig_max", "ess"):
        assert f"metrics/{column}" in tags["scalars"]
    steps = [e.step for e in acc.Scalars("metrics/ari_C_padded")]
    assert steps == [1, 2, 3, 4, 5, 6]
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    final = acc.Scalars("metrics/ari_C_padded")[-1].value
    assert final == pytest.approx(summary["ari_C_padded"], abs=1e-6)
    assert "map/learned" in tags["images"] and "ig/candidates" in tags["histograms"]
    assert "words/pmi/text_summary" in tags["tensors"]


def test_resume_after_a_crash_equals_the_uninterrupted_run(tmp_path):
    whole = run_folder(tmp_path, "whole", checkpoint_every=2)
    run_folder(tmp_path, "cut", checkpoint_every=2, steps=5)
    run_folder(tmp_path, "four", checkpoint_every=2, steps=4)
    cut = tmp_path / "cut"
    # As if the process died after logging step 5 with its last checkpoint at step 4.
    shutil.copy(tmp_path / "four" / "checkpoint.pt", cut / "checkpoint.pt")
    assert len(open(cut / LOG).readlines()) == 5
    assert torch.load(cut / "checkpoint.pt", weights_only=True)["explorer"]["steps"] == 4
    resumed = explore(cut, {"steps": 6}, resume=True, progress=False)
    for key in ("ari_C_padded", "ari_i_padded", "ari_C", "travel_cells_per_step", "nms_C"):
        assert resumed[key] == pytest.approx(whole[key], abs=1e-12), key
    a = list(csv.DictReader(open(tmp_path / "whole" / "steps.csv")))
    b = list(csv.DictReader(open(cut / "steps.csv")))
    for ra, rb in zip(a, b, strict=True):
        assert ra["candidate"] == rb["candidate"] and ra["ari_C_padded"] == rb["ari_C_padded"]


def test_a_folder_holding_a_run_is_refused_unless_resume_or_overwrite(tmp_path):
    run_folder(tmp_path, "run", steps=2)
    with pytest.raises(UserError, match="--resume"):
        run_folder(tmp_path, "run", steps=2)
    summary = explore(
        tmp_path / "run",
        dict(env=ENV, planner="random", particles=20, steps=3),
        overwrite=True,
        progress=False,
    )
    assert summary["steps"] == 3


def test_corrupt_checkpoint_is_reported_and_the_log_kept(tmp_path):
    run_folder(tmp_path, "run", steps=3)
    log_before = (tmp_path / "run" / LOG).read_bytes()
    (tmp_path / "run" / "checkpoint.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(UserError, match="corrupt"):
        explore(tmp_path / "run", {"steps": 4}, resume=True, progress=False)
    assert (tmp_path / "run" / LOG).read_bytes() == log_before


@pytest.mark.parametrize(
    ("config", "message"),
    [
        (dict(planner="teleport"), "teleport"),
        (dict(particles=0), "particles"),
        (dict(pseudo=-1), "pseudo"),
        (dict(steps=0), "steps"),
        (dict(env="nowhere.yaml"), "nowhere"),
    ],
)
def test_bad_options_are_user_errors(tmp_path, config, message):
    with pytest.raises(UserError, match=message):
        explore(tmp_path / "run", {"env": ENV, "particles": 20, **config}, progress=False)
