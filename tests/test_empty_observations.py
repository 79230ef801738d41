"""An empty bag of words, or no words at all, is a valid observation at every step, the first
included (before any word is known the vocabulary is empty, G = 0)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from PIL import Image
from reference import enumerate_posterior, log_evidence, niw_log_marginal
from test_filter_exact import VOCABULARY, XS, H, bags_of

from spcoae_torch import Observation, ParticleFilter, paper_model
from spcoae_torch.cli import main
from spcoae_torch.engine.concept_prior import ConceptPrior
from spcoae_torch.engine.hyperparams import Hyperparameters
from spcoae_torch.engine.model import SpatialConceptModel
from spcoae_torch.models.bag_of_words import BagOfWords
from spcoae_torch.models.gaussian_position import GaussianPosition

CPU, F64 = torch.device("cpu"), torch.float64


def growing_model(predictive: str, L: int = 2, K: int = 2) -> SpatialConceptModel:
    """The exact-enumeration model of ``test_filter_exact`` with a vocabulary that grows."""
    return SpatialConceptModel(
        [
            GaussianPosition(m0=H["m0"], kappa0=H["kappa0"], V0=H["V0"], nu0=H["nu0"]),
            BagOfWords(H["beta"], predictive=predictive),
        ],
        ConceptPrior(alpha=H["alpha"], gamma=H["gamma"], L=L, K=K),
    )


@pytest.mark.parametrize("predictive", ["paper", "polya"])
def test_empty_bag_has_log_predictive_zero_under_every_slot(predictive):
    words = BagOfWords(0.1, predictive=predictive)
    empty = words.encode([], device=CPU, dtype=F64)
    assert empty.shape == (0,)  # nothing known yet: G = 0
    stats = words.init_stats(4, 3, device=CPU, dtype=F64)
    assert torch.equal(words.log_predictive(stats, empty[None]), torch.zeros(4, 3, dtype=F64))
    x = words.encode({"a": 2, "b": 1}, device=CPU, dtype=F64)
    slot = torch.tensor([0, 1, 2, 0])
    learned = words.update(stats, x[None], slot)
    again = words.encode([], device=CPU, dtype=F64)
    assert torch.equal(words.log_predictive(learned, again[None]), torch.zeros(4, 3, dtype=F64))


@pytest.mark.parametrize("predictive", ["paper", "polya"])
def test_pseudo_utterance_before_any_word_is_the_empty_bag(predictive):
    words = BagOfWords(0.1, predictive=predictive)
    stats = words.init_stats(4, 3, device=CPU, dtype=F64)
    drawn = words.sample(stats, torch.zeros(5, 4, dtype=torch.long), torch.Generator())
    assert drawn.shape == (5, 4, 0)


@pytest.mark.parametrize("predictive", ["paper", "polya"])
def test_first_observation_empty_gives_the_position_prior_predictive(predictive):
    hyper = Hyperparameters()
    model = paper_model(hyper)
    model.component("words").predictive = predictive
    pf = ParticleFilter(model, 100, seed=0)
    pf.update(Observation(position=[0.0, 0.0], words=[]))
    expected = niw_log_marginal([[0.0, 0.0]], hyper.m0, hyper.kappa0, hyper.V0, hyper.nu0)
    assert pf.log_evidence == pytest.approx(expected, abs=1e-9)
    absent = ParticleFilter(paper_model(hyper), 100, seed=0)
    absent.update(Observation(position=[0.0, 0.0]))  # no "words" key: the modality is unobserved
    assert pf.log_evidence == pytest.approx(absent.log_evidence, abs=1e-12)
    assert torch.isfinite(pf.state.log_weights).all()


def test_absent_and_empty_words_mix_with_spoken_ones():
    pf = ParticleFilter(paper_model(), 50, seed=1)
    for n, words in enumerate([None, [], ["kitchen"], None, [], ["kitchen", "sink"]]):
        observation = {"position": [0.1 * n, 0.0]}
        if words is not None:
            observation["words"] = words
        pf.update(Observation(observation))
        assert np.isfinite(pf.log_evidence)
    assert pf.model.component("words").words == ["kitchen", "sink"]


def test_empty_bags_first_with_a_growing_vocabulary_match_enumeration():
    # Once the second bag has named every word the vocabulary stops growing, so the filter's
    # model with a growing vocabulary is the fixed-vocabulary model the enumeration uses; the
    # empty bags (first, third) have probability 1 under both, whatever G is then.
    words = [[], ["a", "b", "c"], [], ["a"], ["b", "b"]]
    assignments, log_joints = enumerate_posterior(XS, bags_of(words), L=2, K=2, **H)
    same = np.array([c[0] == c[1] for c, _ in assignments])
    share = float(np.exp(log_evidence(log_joints[same]) - log_evidence(log_joints)))
    pf = ParticleFilter(growing_model("polya"), 20000, seed=0)
    for x, bag in zip(XS, words, strict=True):
        pf.update(Observation(position=x.tolist(), words=bag))
    assert sorted(pf.model.component("words").words) == VOCABULARY
    assert pf.log_evidence == pytest.approx(log_evidence(log_joints), abs=0.03)
    w = pf.weights()
    filter_share = float((w * (pf.state.concepts[:, 0] == pf.state.concepts[:, 1])).sum())
    assert filter_share == pytest.approx(share, abs=0.02)


def tiny_map(folder: Path) -> Path:
    """A 4 m x 4 m room (free cells inside a one-cell wall) as a ROS map; returns its YAML."""
    pixels = np.full((40, 40), 254, dtype=np.uint8)
    pixels[[0, -1], :] = pixels[:, [0, -1]] = 0
    Image.fromarray(pixels).save(folder / "room.pgm", format="PPM")
    yaml_path = folder / "room.yaml"
    yaml_path.write_text(
        "image: room.pgm\nresolution: 0.1\norigin: [0.0, 0.0, 0.0]\nnegate: 0\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.196\n",
        encoding="utf-8",
    )
    return yaml_path


def test_explore_a_map_without_labels_runs(tmp_path):
    # No labels file: one place, "unlabelled", where nothing is said (every answer is []).
    yaml_path = tiny_map(tmp_path)
    out = tmp_path / "run"
    args = ["explore", "--env", str(yaml_path), "--particles", "20", "--steps", "3"]
    assert main([*args, "--quiet", "--no-tensorboard", "--out", str(out), "--threads", "1"]) == 0
    log = (out / "observations.jsonl").read_text(encoding="utf-8").splitlines()
    assert len(log) == 3 and all('"words": []' in line for line in log)
