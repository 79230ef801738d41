"""The typed run configuration: defaults once, validation on construction, --config and --set,
config.json round trips, and the flags generated from the dataclasses."""

import dataclasses
import json

import pytest

from spcoae_torch.cli import main
from spcoae_torch.cli.run_options import add_run_arguments, run_config_from_args
from spcoae_torch.engine import Hyperparameters
from spcoae_torch.errors import UserError
from spcoae_torch.exploration.config import PlannerConfig, RunConfig, configure
from spcoae_torch.planners import planner_names, planner_spec


def parse(*argv):
    import argparse

    parser = argparse.ArgumentParser()
    add_run_arguments(parser)
    return run_config_from_args(parser.parse_args(list(argv)))


def test_defaults_are_the_papers_experiment_one():
    config = RunConfig()
    assert config.hyperparameters() == Hyperparameters()  # α, β, γ, m0, κ0, V0, ν0, K, L, R
    assert config.planner.name == "ig-cost"
    assert config.planner.options.num_pseudo == 10 and config.planner.options.eta == 0.005
    assert (config.env.name, config.env.mode, config.seed) == ("default", "grid", 0)


def test_round_trip_through_json():
    config = parse("--planner", "ig", "--ig-form", "bayes", "--set", "hyper.alpha=0.5")
    tree = json.loads(json.dumps(config.to_dict()))
    assert RunConfig.from_dict(tree) == config
    assert tree["planner"] == {"name": "ig", **dataclasses.asdict(config.planner.options)}
    assert tree["hyper"]["alpha"] == 0.5


def test_presets_then_fields():
    config = parse("--hyper", "experiment2", "--set", "hyper.beta=0.3", "--set", "hyper.K=4")
    expected = dataclasses.replace(Hyperparameters.experiment2(), beta=0.3, K=4)
    assert config.hyperparameters() == expected
    assert config.hyper.preset == "experiment2"


def test_precedence_defaults_file_flags_set(tmp_path):
    file = tmp_path / "run.yaml"
    file.write_text("planner: {name: ig, form: conditional, num_pseudo: 4}\nseed: 7\nsteps: 9\n")
    config = parse("--config", str(file), "--seed", "8", "--set", "steps=11")
    assert (config.planner.name, config.planner.options.form) == ("ig", "conditional")
    assert config.planner.options.num_pseudo == 4
    assert (config.seed, config.steps) == (8, 11)  # flags over the file, --set over flags
    other = parse("--config", str(file), "--planner", "random")
    assert other.planner == PlannerConfig("random")  # a new planner starts from its defaults


def test_every_registered_planner_gets_its_options():
    for name in planner_names():
        config = parse("--planner", name)
        assert isinstance(config.planner.options, planner_spec(name).options)
        assert RunConfig.from_dict(config.to_dict()) == config


@pytest.mark.parametrize(
    ("settings", "message"),
    [
        ({"particles": 0}, "particles"),
        ({"steps": 0}, "steps must be a positive integer"),
        ({"patience": 0}, "patience must be a positive integer"),
        ({"device": "gpu"}, "--device must be cpu, cuda or cuda:N"),
        ({"mode": "indoor"}, "mode must be one of grid, spoken, teaching"),
        ({"hyper": "experiment3"}, "hyper.preset must be one of"),
        ({"ig_form": "fast"}, "form must be one of"),
        ({"eta": -1.0}, "eta must be a finite number >= 0"),
        ({"planner": "greedy"}, "unknown planner 'greedy'"),
        ({"pseudo": 2.5}, "num_pseudo must be an integer"),
        ({"seed": -1}, "seed must be an integer >= 0"),
        ({"teacher": "robot"}, "teacher must be one of simulated, prompt"),
    ],
)
def test_bad_values_are_refused_naming_the_field(settings, message):
    with pytest.raises(UserError, match=message):
        configure(**settings)


@pytest.mark.parametrize(
    ("setting", "message"),
    [
        ("hyper.alpha=-1", "hyper.alpha must be > 0"),
        ("hyper.V0=[[1, 0]]", "hyper.V0 must be 2 x 2"),
        ("hyper.V0=[[1, 0], [0, -1]]", "hyper.V0 must be symmetric positive definite"),
        ("hyper.V0=[[1, 2], [0, 1]]", "hyper.V0 must be symmetric positive definite"),
        ("hyper.V0=[[1, 0], [0, 0]]", "hyper.V0 must be symmetric positive definite"),
        ("hyper.V0=[[1, 0], [0, nan]]", r"hyper.V0\[1\]\[1\] must be a finite number"),
        ("hyper.V0=[[1,0],[0,1", r"hyper.V0: '\[\[1,0\],\[0,1' is not a list"),
        ("hyper.m0=[nan, 0]", r"hyper.m0\[0\] must be a finite number"),
        ("hyper.m0=[0, 0, 0]", r"hyper.m0 must have 2 values \(x, y\)"),
        ("hyper.nu0=1", "hyper.nu0 must be > D - 1"),
        ("hyper.gama=1", "hyper has no key gama"),
        ("filter.resampling=best", "resampling must be one of"),
        ("filter.dtype=float16", "dtype must be one of auto, float64, float32"),
        ("planner.form=x", "form must be one of"),
        ("planner.eta=fast", "planner.eta must be a number"),
        ("colour=red", "unknown key"),
        ("alpha", "expected PATH=VALUE"),
    ],
)
def test_bad_settings_are_refused(setting, message):
    with pytest.raises(UserError, match=message):
        RunConfig().replace([setting])


def test_first_format_is_read():
    """A flat config.json of the first format (one mapping of the flags' names) still loads,
    so that a run recorded before this format can be resumed."""
    flat = {
        "env": "default",
        "mode": "grid",
        "planner": "random",
        "ig_form": "paper",
        "ig_sampler": "auto",
        "steps": None,
        "particles": 30,
        "pseudo": 10,
        "eta": 0.005,
        "seed": 2,
        "device": "cpu",
        "hyper": "experiment2",
        "revisits": False,
        "stop_below": None,
        "patience": 3,
        "checkpoint_every": 1,
        "image_every": 5,
        "pseudo_length": 1,
        "resampling": "multinomial",
        "modalities": [],
    }
    config = RunConfig.from_dict(flat)
    assert config.planner == PlannerConfig("random")
    assert (config.filter.particles, config.seed, config.hyper.preset) == (30, 2, "experiment2")


def test_paths_are_stored_resolved(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    config = configure(env="maps/home.yaml", data_root="data")
    assert config.env.name == str(tmp_path / "maps" / "home.yaml")
    assert config.env.data_root == str(tmp_path / "data")


def test_the_command_line_refuses_bad_values_at_parse_time(tmp_path, capsys):
    with pytest.raises(SystemExit) as stop:
        main(["explore", "--device", "gpu", "--out", str(tmp_path / "r")])
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert "--device must be cpu, cuda or cuda:N" in err and "Traceback" not in err
    assert not (tmp_path / "r").exists()


def test_set_reaches_the_run(tmp_path):
    out = tmp_path / "r"
    code = main(
        [
            "explore",
            "--env",
            "default:11",
            "--planner",
            "random",
            "--particles",
            "10",
            "--steps",
            "2",
            "--set",
            "hyper.alpha=0.25",
            "--set",
            "filter.resampling=systematic",
            "--quiet",
            "--no-tensorboard",
            "--out",
            str(out),
        ]
    )
    assert code == 0
    stored = RunConfig.from_dict(json.loads((out / "config.json").read_text()))
    assert stored.hyper.alpha == 0.25 and stored.filter.resampling == "systematic"


def test_experiment_settings_reach_every_run(tmp_path):
    from spcoae_torch.experiments.exp1 import plan_exp1
    from spcoae_torch.experiments.homes import resolve_homes
    from spcoae_torch.experiments.methods import parse_methods

    runs = plan_exp1(
        tmp_path,
        resolve_homes("home=default:11"),
        parse_methods("ig:bayes,random"),
        trials=2,
        pseudo=3,
        settings=["hyper.gamma=0.5", "filter.resampling=residual"],
    )
    assert len(runs) == 4
    assert {(r.config.hyper.gamma, r.config.filter.resampling) for r in runs} == {(0.5, "residual")}
    assert [r.config.planner.name for r in runs] == ["ig", "ig", "random", "random"]
    assert runs[0].config.planner.options.num_pseudo == 3  # the experiment's J
    assert [r.config.seed for r in runs] == [0, 1, 0, 1]


def test_candidate_density_is_an_option_of_runs_and_experiments(tmp_path):
    from spcoae_torch.envs import lattice_candidates, load_environment
    from spcoae_torch.experiments.exp1 import plan_exp1
    from spcoae_torch.experiments.homes import Density, resolve_homes
    from spcoae_torch.experiments.methods import parse_methods
    from spcoae_torch.experiments.runner import expected_steps

    dense = parse("--env", "default:11", "--spacing", "0.4", "--clearance", "0.4")
    assert (dense.env.spacing, dense.env.clearance) == (0.4, 0.4)
    env = load_environment("default:11", spacing=0.4, clearance=0.4)
    paper = load_environment("default:11")
    # The lattice rule itself, recomputed: the denser lattice has more points.
    assert env.n_candidates == len(lattice_candidates(env.map, spacing=0.4, clearance=0.4))
    assert env.n_candidates > 3 * paper.n_candidates
    runs = plan_exp1(
        tmp_path,
        resolve_homes("home=default:11"),
        parse_methods("random"),
        trials=1,
        density=Density(0.4, 0.4),
    )
    assert (runs[0].config.env.spacing, runs[0].config.env.clearance) == (0.4, 0.4)
    assert expected_steps(runs) == env.n_candidates
    with pytest.raises(UserError, match="env.spacing"):
        configure(spacing=0.0)


def test_the_precision_reaches_the_filter():
    """``--dtype``: auto is float64 on the CPU; float32 is built as asked."""
    import torch

    from spcoae_torch.envs import load_environment
    from spcoae_torch.exploration.session import build_explorer

    env = load_environment("default:11")
    for flags, dtype in (((), torch.float64), (("--dtype", "float32"), torch.float32)):
        explorer = build_explorer(parse("--particles", "5", *flags), env)
        assert explorer.filter.dtype == dtype
        assert explorer.filter.state.n_ci.dtype == dtype
