"""Room sentences: the corpus and its built-in stand-in, place names to room types, and the
sentence teacher (seeded draws without replacement, one caption per image, resume)."""

from __future__ import annotations

import collections
import io
import json
import warnings
from pathlib import Path

import numpy as np
import pytest
import torch
from shared_data import HOMES, need

from spcoae_torch.envs import load_environment
from spcoae_torch.language.sentences import (
    CORPUS_FILE,
    SentenceCorpus,
    SentenceError,
    SentenceTeacher,
    SentenceWarning,
    load_sentences,
    place_room_types,
    room_type_mapping,
    room_type_of,
)
from spcoae_torch.language.text import SentencePipeline
from spcoae_torch.paths import room_sentences_root, sigverse_root

#: The corpus's table (shared/datasets/room_sentences/README.md): captions, images.
CORPUS_TABLE = {
    "bathroom": (598, 184),
    "kitchen": (498, 170),
    "living room": (303, 123),
    "bedroom": (83, 52),
    "office/study": (74, 52),
    "dining room": (45, 40),
    "toilet/restroom": (44, 35),
    "entrance/foyer": (21, 16),
    "hallway/corridor": (10, 7),
    "closet": (5, 5),
    "laundry": (3, 2),
}


@pytest.fixture(scope="module")
def pipeline():
    return SentencePipeline.fallback()


@pytest.fixture(scope="module")
def flat():
    return load_environment("flat6")


@pytest.fixture(scope="module")
def builtin():
    return SentenceCorpus.builtin_set()


def corpus_of(groups: dict[str, list[tuple[int | None, str]]]) -> SentenceCorpus:
    """A corpus from ``room type -> [(image_id, caption)]``."""
    data = {
        t: [{"image_id": i, "id": f"{t}-{k}", "caption": c} for k, (i, c) in enumerate(items)]
        for t, items in groups.items()
    }
    return SentenceCorpus.from_dict(data, "test")


# ---------------------------------------------------------------------- the corpus
def test_builtin_sentences_cover_every_room_type_of_the_mapping(builtin):
    data = json.loads(
        (
            Path(__file__).parents[1] / "spcoae_torch" / "language" / "data" / "room_types.json"
        ).read_text()
    )
    assert builtin.builtin and builtin.source == "built-in"
    assert set(builtin.room_types) == set(data["room_types"]) == set(CORPUS_TABLE)
    assert set(room_type_mapping().values()) <= set(data["room_types"])
    for t in builtin.room_types:
        assert len(builtin.captions[t]) >= 3, t
    texts = [c.text for cs in builtin.captions.values() for c in cs]
    assert len(set(texts)) == len(texts)
    assert "The room in which you sleep at night is called a bedroom." in texts


def test_missing_corpus_falls_back_with_a_warning(tmp_path, monkeypatch):
    monkeypatch.setenv("SPCOAE_SENTENCES", str(tmp_path / "nowhere"))
    assert room_sentences_root() == tmp_path / "nowhere"
    with pytest.warns(SentenceWarning, match="SPCOAE_SENTENCES"):
        corpus = load_sentences()
    assert corpus.builtin
    with pytest.raises(SentenceError, match="not at"):
        load_sentences(fallback=False)


def test_a_corpus_folder_or_file_is_read(tmp_path):
    data = {"kitchen": [{"image_id": 1, "id": 7, "caption": "A kitchen."}]}
    (tmp_path / CORPUS_FILE).write_text(json.dumps(data))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for where in (tmp_path, tmp_path / CORPUS_FILE):
            corpus = load_sentences(where)
            assert not corpus.builtin and corpus.room_types == ["kitchen"]
            assert corpus.captions["kitchen"][0].image_id == 1


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("{", "cannot read"),
        ("[]", "room type"),
        ('{"kitchen": "A kitchen."}', "list of captions"),
        ('{"kitchen": [{"image_id": 1}]}', "no 'caption'"),
        ('{"kitchen": []}', "no captions"),
    ],
)
def test_malformed_corpus(tmp_path, content, message):
    (tmp_path / CORPUS_FILE).write_text(content)
    with pytest.raises(SentenceError, match=message):
        load_sentences(tmp_path)


def test_the_shared_corpus_matches_its_readme():
    root = need(room_sentences_root() / CORPUS_FILE, "the room-sentence corpus")
    corpus = load_sentences(root.parent, fallback=False)
    table = {t: (len(corpus.captions[t]), corpus.n_images(t)) for t in corpus.room_types}
    assert table == CORPUS_TABLE


# ---------------------------------------------------------------------- room types
@pytest.mark.parametrize(
    ("place", "room_type"),
    [
        ("living_room", "living room"),
        ("bedroom_B", "bedroom"),
        ("Bedroom-A", "bedroom"),
        ("washroom", "bathroom"),
        ("entrance_corridor", "entrance/foyer"),
        ("office_27", "office/study"),
        ("寝室", "bedroom"),
        ("トイレ", "toilet/restroom"),
        ("玄関 廊下", "entrance/foyer"),
    ],
)
def test_room_type_of(place, room_type):
    assert room_type_of(place) == room_type


def test_unknown_place_names_say_what_is_known():
    with pytest.raises(SentenceError, match="garage.*living room"):
        room_type_of("garage")
    with pytest.raises(SentenceError, match="garage"):
        room_type_of("garage", {"garage_door": "closet"})
    assert room_type_of("garage", {"Garage": "closet"}) == "closet"


def test_a_mapping_file(tmp_path):
    path = tmp_path / "types.json"
    path.write_text(json.dumps({"places": {"Sun_Room": "living room"}}))
    assert room_type_mapping(path) == {"sun room": "living room"}
    path.write_text("[1]")
    with pytest.raises(SentenceError, match="place name -> room type"):
        room_type_mapping(path)


@pytest.mark.parametrize("spec", ["default", "default:1", "default:2", "flat6", "office"])
def test_every_generated_place_has_a_room_type(spec):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = load_environment(spec)
    types = place_room_types(env)
    assert len(types) == env.n_places
    assert set(types) <= set(CORPUS_TABLE)


def test_flat6_areas_are_the_six_corpus_types(flat):
    assert sorted(place_room_types(flat)) == sorted(
        ["living room", "dining room", "kitchen", "bedroom", "bathroom", "toilet/restroom"]
    )


@pytest.mark.parametrize("home", HOMES)
def test_every_sigverse_place_has_a_room_type(home):
    folder = need(sigverse_root() / home, "the SIGVerse 3LDK data")
    mapping = room_type_mapping()
    for mode in ("grid", "spoken", "teaching"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            env = load_environment(folder, mode=mode)
        assert set(place_room_types(env)) <= set(CORPUS_TABLE)
        for words in env.words:  # the Japanese words said there are mapped too
            for word in words:
                assert room_type_of(word, mapping) in CORPUS_TABLE, (home, word)


def test_room_types_given_by_hand(flat):
    types = ["kitchen"] * flat.n_places
    assert place_room_types(flat, types) == types
    with pytest.raises(SentenceError, match="6 places"):
        place_room_types(flat, ["kitchen"])
    by_name = place_room_types(flat, {"bedroom": "closet"})
    assert by_name[flat.place_names.index("bedroom")] == "closet"
    assert by_name[flat.place_names.index("kitchen")] == "kitchen"


# ---------------------------------------------------------------------- the teacher
def test_answers_are_the_bag_of_words_of_a_sentence_of_the_room_type(flat, builtin, pipeline):
    teacher = SentenceTeacher(flat, builtin, pipeline=pipeline, seed=3)
    assert teacher.last_sentence is None
    by_text = {c.text: c for cs in builtin.captions.values() for c in cs}
    for a in range(flat.n_candidates):
        observation = teacher.answer(a)
        assert set(observation) == {"position", "words"}
        np.testing.assert_array_equal(observation["position"], flat.candidates[a])
        caption = by_text[teacher.last_sentence]
        place = int(flat.place_of[a])
        assert caption.room_type == teacher.room_types[place]
        assert observation["words"] == pipeline(teacher.last_sentence)
        assert all(isinstance(w, str) and w for w in observation["words"])
        record = teacher.history[-1]
        assert record["candidate"] == a and record["place"] == flat.place_names[place]
        assert record["sentence"] == teacher.last_sentence


def test_draws_without_replacement_then_reshuffles(flat, builtin, pipeline):
    teacher = SentenceTeacher(flat, builtin, pipeline=pipeline, seed=0)
    bedroom = flat.candidates_of("bedroom")[0]
    size = teacher.deck_sizes()["bedroom"]
    assert size == len(builtin.captions["bedroom"])  # lone sentences: one "image" each
    first = [teacher.answer(bedroom) and teacher.last_sentence for _ in range(size)]
    assert len(set(first)) == size and teacher.reshuffles["bedroom"] == 0
    second = [teacher.answer(bedroom) and teacher.last_sentence for _ in range(size)]
    assert teacher.reshuffles["bedroom"] == 1
    assert sorted(second) == sorted(first)  # the deck dealt again


def test_at_most_one_caption_per_image_within_a_home(flat, pipeline):
    groups = {
        "bathroom": [(1, "bath one a"), (1, "bath one b"), (2, "bath two"), (9, "bath nine")],
        "toilet/restroom": [(9, "toilet nine"), (3, "toilet three")],
        "kitchen": [(4, "kitchen four"), (4, "kitchen four b")],
        "dining room": [(5, "dining five")],
        "living room": [(6, "living six")],
        "bedroom": [(7, "bed seven"), (None, "bed alone"), (None, "bed alone too")],
    }
    corpus = corpus_of(groups)
    for seed in range(6):
        teacher = SentenceTeacher(flat, corpus, pipeline=pipeline, seed=seed)
        # image 9 is in both bathroom and toilet: it goes to the toilet (the scarcer type)
        assert teacher.deck_sizes() == {
            "bathroom": 2,
            "toilet/restroom": 2,
            "kitchen": 1,
            "dining room": 1,
            "living room": 1,
            "bedroom": 3,
        }
        bath = flat.candidates_of("bathroom")[0]
        said = {teacher.answer(bath) and teacher.last_caption.image_id for _ in range(2)}
        assert said == {1, 2}
        toilet = flat.candidates_of("toilet")[0]
        said = {teacher.answer(toilet) and teacher.last_sentence for _ in range(2)}
        assert said == {"toilet nine", "toilet three"}


def test_the_same_seed_draws_the_same_sentences(flat, builtin, pipeline):
    visits = np.random.default_rng(1).integers(flat.n_candidates, size=40)

    def said(seed: int) -> list[str]:
        teacher = SentenceTeacher(flat, builtin, pipeline=pipeline, seed=seed)
        return [teacher.answer(a) and teacher.last_sentence for a in visits]

    assert said(5) == said(5)
    assert said(5) != said(6)


def test_resume_from_state_dict_draws_the_same_sentences(flat, builtin, pipeline):
    visits = np.random.default_rng(2).integers(flat.n_candidates, size=60)
    whole = SentenceTeacher(flat, builtin, pipeline=pipeline, seed=4)
    expected = [whole.answer(a)["words"] for a in visits]
    first = SentenceTeacher(flat, builtin, pipeline=pipeline, seed=4)
    for a in visits[:25]:
        first.answer(a)
    buffer = io.BytesIO()  # as the run folder stores a checkpoint
    torch.save({"teacher": first.state_dict()}, buffer)
    json.dumps(first.state_dict())  # and plain JSON would do too
    buffer.seek(0)
    state = torch.load(buffer, weights_only=True)["teacher"]
    resumed = SentenceTeacher(flat, builtin, pipeline=pipeline, seed=99)  # the state wins
    resumed.load_state_dict(state)
    assert resumed.last_sentence == first.last_sentence
    assert [resumed.answer(a)["words"] for a in visits[25:]] == expected[25:]
    assert resumed.history == whole.history


def test_a_state_from_another_home_is_refused(flat, builtin, pipeline):
    teacher = SentenceTeacher(flat, builtin, pipeline=pipeline)
    state = teacher.state_dict()
    other = SentenceTeacher(flat, builtin, room_types=["kitchen"] * 6, pipeline=pipeline)
    with pytest.raises(ValueError, match="room types"):
        other.load_state_dict(state)
    smaller = corpus_of({t: [(None, f"{t} only")] for t in builtin.room_types})
    with pytest.raises(ValueError, match="another sentence corpus"):
        SentenceTeacher(flat, smaller, pipeline=pipeline).load_state_dict(state)


def test_revisit_same_keeps_a_candidates_sentence(flat, builtin, pipeline):
    teacher = SentenceTeacher(flat, builtin, pipeline=pipeline, revisit="same")
    a, b = flat.candidates_of("living_room")[:2]
    once = teacher.answer(a)["words"]
    assert teacher.answer(a)["words"] == once
    teacher.answer(b)
    assert teacher.last_sentence != teacher.history[0]["sentence"]
    with pytest.raises(ValueError, match="revisit"):
        SentenceTeacher(flat, builtin, pipeline=pipeline, revisit="never")


def test_a_room_type_the_corpus_lacks(flat, pipeline):
    corpus = corpus_of({"kitchen": [(1, "A kitchen.")]})
    with pytest.raises(SentenceError, match="no sentences of .*bathroom.*for bathroom"):
        SentenceTeacher(flat, corpus, pipeline=pipeline)


def test_extras_are_included_like_the_plain_teacher(flat, builtin, pipeline):
    flat_with = load_environment("flat6")
    flat_with.extras["label"] = [f"x{a}" for a in range(flat_with.n_candidates)]
    teacher = SentenceTeacher(flat_with, builtin, pipeline=pipeline, include=("label",))
    assert teacher.answer(3)["label"] == "x3"


def shared_corpus():
    root = need(room_sentences_root() / CORPUS_FILE, "the room-sentence corpus")
    return load_sentences(root.parent, fallback=False)


def test_shared_corpus_on_the_flat(flat, pipeline):
    corpus = shared_corpus()
    teacher = SentenceTeacher(flat, corpus, pipeline=pipeline, seed=0)
    sizes = teacher.deck_sizes()
    assert sizes["toilet/restroom"] == 35  # every toilet image, shared ones included
    assert sizes["bathroom"] == 184 - 31 - 2  # less those shared with the toilet, the kitchen
    ids = collections.Counter()
    for step in range(100):  # the paper's 100 steps
        teacher.answer(step % flat.n_candidates)
        ids[teacher.last_caption.image_id] += 1
    assert max(ids.values()) == 1  # no image twice in 100 answers


def test_shared_corpus_on_a_sigverse_home(sigverse_dir, pipeline):
    corpus = shared_corpus()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = load_environment(sigverse_dir / "3LDK_01", mode="grid")
    teacher = SentenceTeacher(env, corpus, pipeline=pipeline, seed=0)
    assert teacher.deck_sizes()["closet"] == 5
    assert teacher.answer(0)["words"]
