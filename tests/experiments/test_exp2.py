"""A miniature of Experiment II: outputs, revisits, a vocabulary grown online.

It reads the room-sentence corpus from the shared data. Where the corpus is absent the
experiment falls back to the built-in sentences with a ``SentenceWarning``; with
``SPCOAE_REQUIRE_DATA`` set (as in CI) that fallback is an error here, as a missing SIGVerse
home is (tests/shared_data.py), so the test cannot pass silently without the corpus.
"""

from __future__ import annotations

import json
import warnings

import pytest
import torch
from shared_data import data_required, need

from spcoae_torch.envs import load_environment
from spcoae_torch.experiments.exp2 import naming_words, run_experiment2, stopping_step
from spcoae_torch.language.sentences import (
    CORPUS_FILE,
    SentenceError,
    SentenceWarning,
    load_sentences,
    place_room_types,
)
from spcoae_torch.paths import room_sentences_root


@pytest.fixture(scope="module")
def mini(tmp_path_factory):
    torch.set_num_threads(1)
    if data_required():
        need(room_sentences_root() / CORPUS_FILE, "the room-sentence corpus")
    out = tmp_path_factory.mktemp("exp2") / "run"
    with warnings.catch_warnings():
        if data_required():  # the built-in sentences must not stand in for the corpus
            warnings.simplefilter("error", SentenceWarning)
        result = run_experiment2(
            out,
            steps=15,
            particles=40,
            pseudo=3,
            snapshots=(5, 10, 15),
            progress=False,
            tensorboard=False,
        )
    return out, result


def test_the_sentences_said_are_the_corpus_s(mini):
    """Every sentence heard is a caption of the real corpus (not of the built-in set)."""
    out, _ = mini
    corpus_file = need(room_sentences_root() / CORPUS_FILE, "the room-sentence corpus")
    corpus = load_sentences(corpus_file.parent, fallback=False)
    assert not corpus.builtin
    captions = {c.text for room in corpus.captions.values() for c in room}
    log = [json.loads(line) for line in open(out / "observations.jsonl")]
    assert log and all(r["sentence"] in captions for r in log)


def test_outputs(mini):
    out, result = mini
    for name in (
        "learning.png",
        "ig.png",
        "pmi.json",
        "experiment2.json",
        "steps.csv",
        "summary.json",
        "final.png",
        "observations.jsonl",
    ):
        assert (out / name).exists(), name
    assert result["steps"] == 15 and result["snapshots"] == [5, 10, 15]
    pmi = json.loads((out / "pmi.json").read_text())
    assert sorted(map(int, pmi)) == list(range(1, 16))
    assert all(len(words) <= 5 for step in pmi.values() for words in step.values())
    assert "stopping_step" in json.loads((out / "experiment2.json").read_text())


def test_revisits_and_sentences(mini):
    out, _ = mini
    log = [json.loads(line) for line in open(out / "observations.jsonl")]
    candidates = [r["candidate"] for r in log]
    assert len(set(candidates)) < len(candidates), "Experiment II revisits candidates"
    said: dict[int, str] = {}
    for r in log:  # each candidate has its own sentence, said again on a revisit
        assert said.setdefault(r["candidate"], r["sentence"]) == r["sentence"]
    assert len(set(said.values())) == len(said), "a different sentence at each candidate"
    assert all(r["observation"]["words"] for r in log)


def test_vocabulary_grew_online(mini):
    out, result = mini
    log = [json.loads(line) for line in open(out / "observations.jsonl")]
    seen: set[str] = set()
    sizes = []
    for r in log:
        seen |= set(r["observation"]["words"])
        sizes.append(len(seen))
    assert sizes[0] < sizes[-1] == result["vocabulary"]


def test_stopping_step():
    assert stopping_step([5.0, 0.5, 0.4, 0.3, 2.0], threshold=1.0, patience=3) == 4
    assert stopping_step([5.0, 0.5, 2.0, 0.3], threshold=1.0, patience=2) is None
    # by default 10 % of the running maximum: 0.0 at step 1 never counts as converged
    assert stopping_step([0.0, 2.0, 0.3, 0.1, 0.15, 0.1, 0.1]) == 6


def test_naming_words():
    assert naming_words("toilet/restroom") == {"toilet", "restroom"}
    assert naming_words("living_room") == {"living"}
    assert naming_words("Bedroom") == {"bedroom"}


def test_named_areas_follow_the_pmi_words(mini):
    """A named area's room-type word is among the top-5 PMI words (pmi.json, last step) of a
    distribution; an area none of whose words appear there is not named."""
    out, result = mini
    named = result["named_areas"]
    assert named and result["areas_named"] == sum(named.values())
    env = load_environment("flat6")
    types = dict(zip(env.place_names, place_room_types(env), strict=True))
    pmi = json.loads((out / "pmi.json").read_text())["15"]
    top = {w for words in pmi.values() for w, _ in words}
    for area, is_named in named.items():
        assert is_named <= bool(top & naming_words(types[area]))


def test_a_named_corpus_that_is_absent_is_an_error_not_the_built_in_sentences(tmp_path):
    with pytest.raises(SentenceError, match="the room-sentence corpus is not at"):
        run_experiment2(tmp_path / "run", sentences=tmp_path / "none.json", steps=1)
    assert not (tmp_path / "run").exists()
