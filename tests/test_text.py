"""The sentence pipeline: the paper's five steps, on the paper's three example sentences, both
without NLTK's data (scikit-learn's stop list, inflect) and with it (a tiny NLTK data folder
written here, so that the NLTK path is really taken)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
import warnings
from pathlib import Path

import nltk
import pytest

from spcoae_torch.language import text
from spcoae_torch.language.text import (
    SentencePipeline,
    TextWarning,
    remove_non_letters,
    split_hyphens,
)

ROOT = Path(__file__).resolve().parents[1]

#: Experiment II's example sentences (paper, "Condition").
PAPER = (
    "A low table is placed between the TV and the sofa, where one can place drinks and other "
    "refreshments.",
    "The room in which you sleep at night is called a bedroom.",
    "The bathroom is used after first filling the bathtub with hot water for washing the body.",
)
#: Their bags of words without NLTK's data: scikit-learn's list also stops "one" and "first".
FALLBACK_BAGS = (
    ["low", "table", "placed", "tv", "sofa", "place", "drink", "refreshment"],
    ["room", "sleep", "night", "called", "bedroom"],
    ["bathroom", "used", "filling", "bathtub", "hot", "water", "washing", "body"],
)
#: ... and with NLTK's English stop list and WordNet lemmatiser.
NLTK_BAGS = (
    ["low", "table", "placed", "tv", "sofa", "one", "place", "drink", "refreshment"],
    ["room", "sleep", "night", "called", "bedroom"],
    ["bathroom", "used", "first", "filling", "bathtub", "hot", "water", "washing", "body"],
)
#: Where WordNet (which knows "bus" and "people" as nouns) and inflect's rules part ways.
PROBE = "The people on the buses and the bus."


@pytest.fixture
def no_nltk_data(tmp_path, monkeypatch):
    """NLTK sees an empty data folder (as on a machine without ``nltk.download``), and the
    once-per-process warning is armed again."""
    monkeypatch.setattr(nltk.data, "path", [str(tmp_path / "empty")])
    monkeypatch.setattr(text, "_warned", set())


def write_nltk_data(root: Path, stop_words: list[str], nouns: list[str] | None = None) -> Path:
    """A tiny NLTK data folder: ``corpora/stopwords/english`` and, with ``nouns``, a WordNet
    that knows those nouns (index files with fake offsets; no synsets are ever read)."""
    (root / "corpora" / "stopwords").mkdir(parents=True)
    (root / "corpora" / "stopwords" / "english").write_text("\n".join(stop_words) + "\n")
    if nouns is not None:
        wn = root / "corpora" / "wordnet"
        wn.mkdir()
        (wn / "lexnames").write_text("00 adj.all 3\n01 adj.pert 3\n02 adv.all 4\n03 noun.Tops 1\n")
        for name in ("index.verb", "index.adj", "index.adv", "index.sense"):
            (wn / name).write_text("")
        for pos in ("noun", "verb", "adj", "adv"):
            (wn / f"data.{pos}").write_text("")
            (wn / f"{pos}.exc").write_text("")
        lines = [f"{noun} n 1 0 1 0 {k + 1:08d}\n" for k, noun in enumerate(sorted(nouns))]
        (wn / "index.noun").write_text("".join(lines))
    return root


#: The words of NLTK's English stop list that occur in the sentences above, and a contraction.
NLTK_STOP_SUBSET = [
    "a", "is", "between", "the", "and", "where", "can", "other", "in", "which", "you", "at",
    "after", "with", "for", "on", "don't",
]  # fmt: skip
NOUNS = [
    "table", "tv", "sofa", "place", "drink", "refreshment", "room", "night", "bedroom",
    "bathroom", "bathtub", "water", "body", "washing", "filling", "sleep", "people", "bus",
]  # fmt: skip


# ---------------------------------------------------------------------- the steps
def test_step_i_keeps_unicode_letters_and_joins_apostrophes():
    assert remove_non_letters("The TV, the sofa; 2 drinks!") == "The TV the sofa drinks"
    assert remove_non_letters("Don't touch Men's (shoes).") == "Dont touch Mens shoes"
    assert remove_non_letters("built-in") == "built-in"  # hyphens are step (ii)'s
    assert remove_non_letters("a - b -- c-") == "a b c"  # a dash not between letters goes
    assert remove_non_letters("リビング　キッチン、寝室。") == "リビング キッチン 寝室"
    assert remove_non_letters("हिन्दी") == "हिन्दी"  # combining vowel signs stay in the word
    assert remove_non_letters("cafe\u0301") == "café"  # NFC first


def test_step_ii_splits_hyphenated_words():
    assert split_hyphens(remove_non_letters("a built-in walk\u2013in closet")) == (
        "a built in walk in closet"
    )


def test_steps_are_recorded_in_order(no_nltk_data):
    steps = SentencePipeline.fallback().steps("Two built-in Sofas, don't they?")
    assert steps.letters == "Two built-in Sofas dont they"
    assert steps.split == "Two built in Sofas dont they"
    assert steps.lowered == "two built in sofas dont they"
    assert steps.tokens == ["two", "built", "in", "sofas", "dont", "they"]
    assert steps.singular == ["two", "built", "in", "sofa", "dont", "they"]
    assert steps.words == ["built", "sofa", "dont"]


# ---------------------------------------------------------------------- without NLTK's data
@pytest.mark.parametrize("k", range(3))
def test_paper_sentences_without_nltk_data(no_nltk_data, k):
    with pytest.warns(TextWarning):
        pipeline = SentencePipeline()
    assert pipeline.sources == {
        "tokenizer": "nltk whitespace",
        "stop_words": "scikit-learn",
        "lemmatiser": "inflect",
    }
    assert pipeline(PAPER[k]) == FALLBACK_BAGS[k]
    assert SentencePipeline.fallback()(PAPER[k]) == FALLBACK_BAGS[k]


def test_the_fallback_warns_once_naming_the_download(no_nltk_data):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        SentencePipeline()
        SentencePipeline()
    ours = [w for w in caught if issubclass(w.category, TextWarning)]
    assert len(ours) == 1
    assert "python -m nltk.downloader stopwords wordnet" in str(ours[0].message)
    with pytest.raises(LookupError, match="nltk.downloader stopwords wordnet"):
        SentencePipeline.from_nltk()


def test_fallback_singulars_and_stop_words(no_nltk_data):
    pipeline = SentencePipeline.fallback()
    assert pipeline("Knives, dishes and shelves in the kitchens.") == [
        "knife",
        "dish",
        "shelf",
        "kitchen",
    ]
    # a stop word is never singularised into a non-stop word ("was" -> "wa", "this" -> "thi")
    assert pipeline("This was his and it has its own.") == []
    assert pipeline(PROBE) == ["person", "bus", "bu"]  # inflect's rules, no lexicon


def test_japanese_words_survive_and_split_on_whitespace(no_nltk_data):
    pipeline = SentencePipeline.fallback()
    assert pipeline("玄関 廊下") == ["玄関", "廊下"]
    assert pipeline("リビング、キッチン") == ["リビング", "キッチン"]


# ---------------------------------------------------------------------- configurable
def test_own_stop_words_and_lemmatiser(no_nltk_data):
    seen = []

    def upper(word: str) -> str:
        seen.append(word)
        return word.upper()

    pipeline = SentencePipeline(stop_words=["The", "don't", "no-one"], lemmatiser=upper)
    assert pipeline.sources["stop_words"] == "user" and pipeline.sources["lemmatiser"] == "user"
    assert pipeline.stop_words == {"the", "dont", "no", "one"}  # normalised like the text
    assert pipeline("The dogs don't bark; no-one hears them.") == [
        "DOGS",
        "BARK",
        "HEARS",
        "THEM",
    ]
    assert "the" not in seen  # stop words skip step (iv)


def test_lemmatiser_object_none_and_tokenizer(no_nltk_data):
    class Lemmatizer:  # NLTK's interface
        def lemmatize(self, word: str) -> str:
            return word.rstrip("s")

    assert SentencePipeline(stop_words=None, lemmatiser=Lemmatizer())("cats sit") == [
        "cat",
        "sit",
    ]
    plain = SentencePipeline(stop_words=(), lemmatiser=None, tokenizer=lambda s: s.split("o"))
    assert plain("Two dogs") == ["tw", " d", "gs"]
    assert plain.sources == {"tokenizer": "user", "stop_words": "none", "lemmatiser": "none"}


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"stop_words": "english"}, "stop_words"),
        ({"lemmatiser": "wordnet"}, "lemmatiser"),
        ({"lemmatiser": 3}, "callable"),
        ({"stop_words": [1]}, "stop word"),
    ],
)
def test_bad_options(no_nltk_data, kwargs, message):
    with pytest.raises(ValueError, match=message):
        SentencePipeline(**kwargs)


def test_a_sentence_must_be_a_string(no_nltk_data):
    with pytest.raises(ValueError, match="must be a str"):
        SentencePipeline.fallback()(["a", "list"])


# ---------------------------------------------------------------------- with NLTK's data
def test_nltk_stop_list_is_used_when_installed(tmp_path, monkeypatch):
    """Only the stop list installed: NLTK's list, inflect for singulars, a warning naming
    wordnet alone."""
    root = write_nltk_data(tmp_path / "nltk_data", NLTK_STOP_SUBSET + ["sofa"])
    monkeypatch.setattr(nltk.data, "path", [str(root)])
    monkeypatch.setattr(text, "_warned", set())
    with pytest.warns(TextWarning, match=r"nltk\.downloader wordnet$"):
        pipeline = SentencePipeline()
    assert pipeline.sources["stop_words"] == "nltk"
    assert pipeline.sources["lemmatiser"] == "inflect"
    assert pipeline.missing_nltk_data == ("wordnet",)
    assert "dont" in pipeline.stop_words  # "don't" normalised like the text
    bag = list(NLTK_BAGS[0])
    bag.remove("sofa")  # the tiny list's own word proves which list was read
    assert pipeline(PAPER[0]) == bag


def test_paper_sentences_on_nltk_path(tmp_path):
    """NLTK's stop list and WordNet lemmatiser (a fresh interpreter with ``NLTK_DATA``, as a
    user would set it, so that the process-wide WordNet loader starts empty)."""
    root = write_nltk_data(tmp_path / "nltk_data", NLTK_STOP_SUBSET, NOUNS)
    script = textwrap.dedent(
        f"""
        import json, warnings
        warnings.simplefilter("error")
        from spcoae_torch.language.text import SentencePipeline
        auto, strict = SentencePipeline(), SentencePipeline.from_nltk()
        sentences = {json.dumps(list(PAPER) + [PROBE])}
        print(json.dumps({{
            "sources": [auto.sources, strict.sources],
            "bags": [auto(s) for s in sentences],
            "strict": [strict(s) for s in sentences],
        }}))
        """
    )
    env = {**os.environ, "NLTK_DATA": str(root)}
    result = subprocess.run(
        [sys.executable, "-c", script], env=env, cwd=ROOT, capture_output=True, text=True
    )
    assert result.returncode == 0, result.stderr
    out = json.loads(result.stdout)
    nltk_sources = {
        "tokenizer": "nltk whitespace",
        "stop_words": "nltk",
        "lemmatiser": "nltk wordnet",
    }
    assert out["sources"] == [nltk_sources, nltk_sources]
    assert out["bags"] == out["strict"] == [*NLTK_BAGS, ["people", "bus", "bus"]]
