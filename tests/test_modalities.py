"""Optional modalities by name: a run's configuration adds the component and the teacher's
entry, and the run is explored, logged, resumed and summarised like any other."""

from __future__ import annotations

import json
import warnings

import pytest
import torch

from spcoae_torch.envs import load_environment
from spcoae_torch.errors import UserError
from spcoae_torch.experiments.methods import Method, parse_method
from spcoae_torch.exploration.modalities import MODALITIES, extra_components, teacher_sources
from spcoae_torch.exploration.session import build_explorer, configure, explore
from spcoae_torch.models import VisionFeatures


def test_names_give_a_component_and_a_teacher_entry():
    (component,) = extra_components(["vision"])
    assert isinstance(component, VisionFeatures) and component.name == "vision"
    assert component.attach == "C" and component.total == 1.0
    assert extra_components(["vision"])[0] is not component  # a fresh one per model
    assert teacher_sources(["vision"]) == {"vision": "features_path"}
    assert set(MODALITIES) == {"vision", "embedding"}


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"modalities": ["sound"]}, "unknown modality 'sound'; known: vision"),
        ({"modalities": ["vision", "vision"]}, "modality given twice: vision"),
        ({"modalities": ["vision", "vision:total=2"]}, "modality given twice: vision"),
        ({"modalities": ["vision:tot=1"]}, "unknown option 'tot' \\(known: total, alpha"),
        ({"modalities": ["vision:total=x"]}, "total='x' is not a number"),
        ({"modalities": ["vision:pseudo_draws=2.5"]}, "is not an integer"),
        ({"modalities": ["vision:alpha=0"]}, "alpha must be > 0"),
        ({"ig_sampler": "fast"}, "sampler must be one of auto, component"),
    ],
)
def test_bad_options_are_refused(options, message):
    with pytest.raises(UserError, match=message):
        configure(**options)


def test_a_modality_takes_its_components_options():
    (component,) = extra_components(["vision:total=0.25:alpha=1:pseudo_draws=20"])
    assert component.total == 0.25 and component.pseudo_draws == 20
    assert float(component.alpha[0]) == 1.0 and component.name == "vision"
    assert teacher_sources(["vision:total=0.25"]) == {"vision": "features_path"}
    method = parse_method("random+vision:total=0.5")
    assert method.folder == "random+vision_total0.5"
    assert method.run_config().model.modalities == ("vision:total=0.5",)


def test_the_configuration_builds_the_model_and_the_planner():
    config = configure(modalities=["vision"], ig_sampler="pooled", particles=10)
    assert config.model.modalities == ("vision",)
    explorer = build_explorer(config, load_environment("default:11"))
    assert [c.name for c in explorer.filter.model.components] == ["position", "words", "vision"]
    assert explorer.planner.planner.sampler == "pooled"
    plain = build_explorer(configure(particles=10), load_environment("default:11"))
    assert [c.name for c in plain.filter.model.components] == ["position", "words"]


def test_methods_carry_modalities_and_the_sampler():
    method = parse_method("ig-cost:bayes+vision@R=300@sampler=pooled")
    assert method == Method(
        "ig-cost", (("form", "bayes"), ("sampler", "pooled")), 300, modalities=("vision",)
    )
    assert method.name == "ig-cost:bayes+vision@R=300@sampler=pooled"
    assert parse_method(method.name) == method
    assert method.folder == "ig-cost_bayes+vision_R300_samplerpooled"
    assert method.label == "SpCoAE with travel cost + vision (bayes, R=300, sampler=pooled)"
    config = method.run_config()
    assert (config.planner.name, config.filter.particles) == ("ig-cost", 300)
    assert (config.planner.options.form, config.planner.options.sampler) == ("bayes", "pooled")
    assert config.model.modalities == ("vision",)
    assert parse_method("random+vision").run_config().model.modalities == ("vision",)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("ig+sound", "unknown modality 'sound'"),
        ("random+vision+vision", "given twice"),
        ("random@sampler=pooled", "takes no option 'sampler'"),
        ("ig@sampler=fast", "sampler must be one of"),
    ],
)
def test_bad_method_modalities_are_refused(text, message):
    with pytest.raises(UserError, match=message):
        parse_method(text)


@pytest.fixture(scope="module")
def teaching_01(sigverse_dir):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return load_environment(str(sigverse_dir / "3LDK_01"), mode="teaching")


def test_a_vision_run_logs_learns_and_resumes(tmp_path, teaching_01):
    """SIGVerse teaching mode: the image of every point below 150 is logged and learned (one
    draw each), and a resumed run equals the uninterrupted one."""
    torch.set_num_threads(1)
    config = dict(
        env="3LDK_01",
        mode="teaching",
        planner="ig-cost",
        ig_sampler="pooled",
        modalities=["vision"],
        particles=20,
        pseudo=3,
        steps=6,
    )
    summary = explore(
        tmp_path / "whole", config, env=teaching_01, progress=False, tensorboard=False
    )
    assert summary["modalities"] == ["vision"] and summary["ig_sampler"] == "pooled"
    log = [json.loads(line) for line in (tmp_path / "whole" / "observations.jsonl").open()]
    assert len(log) == 6
    with_image = [r for r in log if r["candidate"] < 150]
    assert all(r["observation"]["vision"].endswith(f"{r['candidate']}.csv") for r in with_image)
    assert all("vision" not in r["observation"] for r in log if r["candidate"] >= 150)
    explore(
        tmp_path / "part",
        {**config, "steps": 3},
        env=teaching_01,
        progress=False,
        tensorboard=False,
    )
    resumed = explore(
        tmp_path / "part",
        {"steps": 6},
        resume=True,
        env=teaching_01,
        progress=False,
        tensorboard=False,
    )
    assert [
        json.loads(line)["candidate"] for line in (tmp_path / "part" / "observations.jsonl").open()
    ] == [r["candidate"] for r in log]
    for key in ("ari_C", "ari_i", "travel_cells", "lsr_C"):
        assert resumed[key] == summary[key], key
    state = torch.load(tmp_path / "whole" / "checkpoint.pt", weights_only=True)
    counts = state["explorer"]["filter"]["tensors"]["stats.vision.counts"]
    mass = torch.as_tensor(counts).sum((-1, -2))  # [R]: one per image learned
    torch.testing.assert_close(mass, torch.full_like(mass, float(len(with_image))))
