"""Sentences to bags of words: the paper's five preprocessing steps (Experiment II).

A person answers "What kind of place is this?" with a sentence; the word modality takes a bag
of words. :class:`SentencePipeline` turns one into the other by the paper's steps:

(i)   non-letters removed: an apostrophe between two letters is dropped (``don't`` ->
      ``dont``, ``men's`` -> ``mens``); every other character that is not a Unicode letter
      (punctuation, digits, symbols, spaces) ends a word. "Letters" are Unicode letters (the
      categories ``L*``, with the combining marks ``M*`` that follow a letter, after NFC), so
      words in other scripts (the Japanese SIGVerse words) survive;
(ii)  hyphenated words split: a hyphen or dash between letters separates the two words
      (``built-in`` -> ``built in``);
(iii) lowercased;
      the text is then tokenised with NLTK's ``WhitespaceTokenizer`` (it needs no NLTK data;
      text in scripts written without spaces stays one word per space-separated run);
(iv)  nouns made singular, by a lemmatiser applied to every word as a noun (NLTK's WordNet
      lemmatiser, or inflect's ``singular_noun`` without WordNet's data; a word the
      lemmatiser does not know as a plural noun is kept);
(v)   stop words removed (NLTK's English list, or scikit-learn's ``ENGLISH_STOP_WORDS``
      without NLTK's data).

Steps (iv) and (v) are applied so that a stop word is never changed into a non-stop word: a
word in the stop list is dropped as it is, every other word is made singular and dropped if
its singular is a stop word (WordNet would otherwise turn ``was`` into ``wa`` and ``has``
into ``ha``, and inflect ``this`` into ``thi``). The stop list goes through steps (i) to (iii)
itself, so that ``don't`` in the list matches ``dont`` in the text.

Without NLTK's data (``stopwords``, ``wordnet``) the pipeline warns once with a
:class:`TextWarning` that names the command that installs it::

    python -m nltk.downloader stopwords wordnet
"""

from __future__ import annotations

import unicodedata
import warnings
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from functools import lru_cache
from typing import Any, Literal

#: What installs the NLTK data that the full (paper) path uses.
NLTK_DOWNLOAD = "python -m nltk.downloader stopwords wordnet"
#: Apostrophes that join the letters around them (step i).
APOSTROPHES = frozenset("'\u2019")
#: The NLTK resources of the two data-backed steps, by step.
NLTK_RESOURCES = {"stop_words": "stopwords", "lemmatiser": "wordnet"}

Auto = Literal["auto"]
Lemmatiser = Callable[[str], str]


class TextWarning(UserWarning):
    """The sentence pipeline runs without (part of) NLTK's data, on the fallback packages."""


_warned: set[str] = set()


# ---------------------------------------------------------------------- steps (i) to (iii)
def _is_letter(category: str) -> bool:
    return category[0] == "L"


def remove_non_letters(text: str) -> str:
    """Step (i): NFC, then every non-letter other than a hyphen between letters becomes a
    space, except an apostrophe between two letters, which is dropped. Hyphens between
    letters are kept for step (ii)."""
    text = unicodedata.normalize("NFC", text)
    out: list[str] = []
    n = len(text)
    for i, ch in enumerate(text):
        category = unicodedata.category(ch)
        if _is_letter(category) or (category[0] == "M" and out and out[-1] != " "):
            out.append(ch)
            continue
        between = bool(out) and out[-1] != " " and i + 1 < n and _starts_word(text[i + 1])
        if ch in APOSTROPHES and between:
            continue  # don't -> dont
        if category == "Pd" and between:
            out.append(ch)  # left for step (ii)
            continue
        if not out or out[-1] != " ":
            out.append(" ")
    return "".join(out).strip()


def _starts_word(ch: str) -> bool:
    return _is_letter(unicodedata.category(ch))


def split_hyphens(text: str) -> str:
    """Step (ii): a hyphen or dash (Unicode ``Pd``) separates the words around it."""
    return "".join(" " if unicodedata.category(ch) == "Pd" else ch for ch in text)


def lowercase(text: str) -> str:
    """Step (iii)."""
    return text.lower()


def normalise(text: str) -> str:
    """Steps (i) to (iii) on a text: letters only, words separated by single spaces."""
    return lowercase(split_hyphens(remove_non_letters(text)))


# ---------------------------------------------------------------------- data-backed parts
def nltk_stop_words(language: str = "english") -> frozenset[str] | None:
    """NLTK's stop list for ``language``, read afresh from ``nltk.data.path``; None when
    NLTK's ``stopwords`` data is not installed."""
    import nltk
    from nltk.corpus.reader import StopwordsCorpusReader

    try:
        root = nltk.data.find("corpora/stopwords")
    except LookupError:
        return None
    reader = StopwordsCorpusReader(root, [language], encoding="utf8")
    try:
        return frozenset(reader.words(language))
    except (OSError, LookupError):
        return None


def nltk_lemmatiser() -> Lemmatiser | None:
    """NLTK's WordNet lemmatiser as a noun lemmatiser (``WordNetLemmatizer().lemmatize`` with
    ``pos="n"``); None when NLTK's ``wordnet`` data is not installed. Loads WordNet now."""
    import nltk
    from nltk.stem import WordNetLemmatizer

    try:
        nltk.data.find("corpora/wordnet")
    except LookupError:
        return None
    lemmatizer = WordNetLemmatizer()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "multilingual functions are not available"
        try:
            lemmatizer.lemmatize("rooms")
        except (LookupError, OSError):
            return None
    return lemmatizer.lemmatize


def fallback_stop_words() -> frozenset[str]:
    """scikit-learn's English stop list (318 words, maintained with scikit-learn)."""
    from sklearn.feature_extraction.text import ENGLISH_STOP_WORDS

    return frozenset(ENGLISH_STOP_WORDS)


def fallback_lemmatiser() -> Lemmatiser:
    """inflect's rule-based ``singular_noun`` (a word it does not take for a plural noun is
    kept). Known slips, as for any rule without a lexicon: ``bus`` -> ``bu``, ``various``
    -> ``variou``."""
    import inflect

    engine = inflect.engine()

    def singular(word: str) -> str:
        result = engine.singular_noun(word)
        return result if isinstance(result, str) and result else word

    return singular


# ---------------------------------------------------------------------- the pipeline
@dataclass(frozen=True)
class SentenceSteps:
    """What each step made of one sentence (for tests, logs and the curious).

    Attributes:
        sentence: the input.
        letters: after step (i).
        split: after step (ii).
        lowered: after step (iii).
        tokens: the words of ``lowered`` (NLTK's whitespace tokeniser).
        singular: ``tokens`` after step (iv) (stop words left as they are).
        words: the bag of words, after step (v), in the order spoken.
    """

    sentence: str
    letters: str
    split: str
    lowered: str
    tokens: list[str]
    singular: list[str]
    words: list[str]


class SentencePipeline:
    """A sentence -> its bag of words (a list of str, repeats kept, order spoken).

    Args:
        stop_words: ``"auto"`` (default): NLTK's English stop list where NLTK's data is
            installed, else scikit-learn's; or your own words (normalised by steps i-iii; a
            stop word that normalises to several words stops each of them); None or ``()``
            for none.
        lemmatiser: ``"auto"`` (default): NLTK's WordNet lemmatiser where WordNet's data is
            installed, else inflect's ``singular_noun``; or your own: a callable ``str ->
            str`` or an object with ``lemmatize(word)`` (e.g. NLTK's ``WordNetLemmatizer()``);
            None to keep words as they are.
        tokenizer: ``str -> list[str]`` for the normalised text (default: NLTK's
            ``WhitespaceTokenizer().tokenize``, which needs no NLTK data).
        warn: warn (once per process) when an ``"auto"`` part falls back.

    Attributes:
        stop_words: the normalised stop list.
        sources: which implementation each part uses, e.g. ``{"tokenizer": "nltk whitespace",
            "stop_words": "nltk", "lemmatiser": "nltk wordnet"}``.

    Example:
        ``SentencePipeline()("The room in which you sleep at night is called a bedroom.")``
        gives ``["room", "sleep", "night", "called", "bedroom"]``.
    """

    def __init__(
        self,
        stop_words: Iterable[str] | Auto | None = "auto",
        lemmatiser: Lemmatiser | Any | Auto | None = "auto",
        tokenizer: Callable[[str], list[str]] | None = None,
        *,
        warn: bool = True,
    ) -> None:
        missing: list[str] = []
        self.sources: dict[str, str] = {}
        if tokenizer is None:
            from nltk.tokenize import WhitespaceTokenizer

            tokenizer = WhitespaceTokenizer().tokenize
            self.sources["tokenizer"] = "nltk whitespace"
        else:
            self.sources["tokenizer"] = "user"
        self.tokenize = tokenizer

        if isinstance(stop_words, str):
            if stop_words != "auto":
                raise ValueError(
                    f"stop_words must be 'auto', None or an iterable of words, not the "
                    f"string {stop_words!r}"
                )
            words = nltk_stop_words()
            if words is None:
                missing.append(NLTK_RESOURCES["stop_words"])
                words, self.sources["stop_words"] = fallback_stop_words(), "scikit-learn"
            else:
                self.sources["stop_words"] = "nltk"
        else:
            words = frozenset(stop_words or ())
            self.sources["stop_words"] = "user" if words else "none"
        self.stop_words: frozenset[str] = self._normalise_stop_words(words)

        if isinstance(lemmatiser, str):
            if lemmatiser != "auto":
                raise ValueError(
                    f"lemmatiser must be 'auto', None or a callable, not {lemmatiser!r}"
                )
            function = nltk_lemmatiser()
            if function is None:
                missing.append(NLTK_RESOURCES["lemmatiser"])
                function, self.sources["lemmatiser"] = fallback_lemmatiser(), "inflect"
            else:
                self.sources["lemmatiser"] = "nltk wordnet"
        elif lemmatiser is None:
            function, self.sources["lemmatiser"] = None, "none"
        elif callable(getattr(lemmatiser, "lemmatize", None)):
            function, self.sources["lemmatiser"] = lemmatiser.lemmatize, "user"
        elif callable(lemmatiser):
            function, self.sources["lemmatiser"] = lemmatiser, "user"
        else:
            raise ValueError(f"lemmatiser must be callable or have .lemmatize, got {lemmatiser!r}")
        self._singular: Callable[[str], str] | None = (
            lru_cache(maxsize=65536)(function) if function is not None else None
        )
        self.missing_nltk_data: tuple[str, ...] = tuple(missing)
        if missing and warn:
            _warn_fallback(missing)

    # -- constructors ---------------------------------------------------------------------
    @classmethod
    def from_nltk(cls, language: str = "english") -> SentencePipeline:
        """The paper's path: NLTK's stop list and WordNet lemmatiser; raises LookupError
        naming the download command when NLTK's data is missing."""
        words, lemmatiser = nltk_stop_words(language), nltk_lemmatiser()
        missing = [
            name for name, found in (("stopwords", words), ("wordnet", lemmatiser)) if found is None
        ]
        if missing:
            raise LookupError(
                f"NLTK's data is missing ({', '.join(missing)}); install it with: "
                f"python -m nltk.downloader {' '.join(missing)}"
            )
        pipeline = cls(stop_words=words, lemmatiser=lemmatiser)
        pipeline.sources.update(stop_words="nltk", lemmatiser="nltk wordnet")
        return pipeline

    @classmethod
    def fallback(cls) -> SentencePipeline:
        """The path without NLTK's data (scikit-learn's stop list, inflect), with no warning."""
        pipeline = cls(stop_words=fallback_stop_words(), lemmatiser=fallback_lemmatiser())
        pipeline.sources.update(stop_words="scikit-learn", lemmatiser="inflect")
        return pipeline

    # -- use ------------------------------------------------------------------------------
    def __call__(self, sentence: str) -> list[str]:
        """The bag of words of ``sentence``: ``[n]`` words, in order, repeats kept."""
        return self.steps(sentence).words

    def steps(self, sentence: str) -> SentenceSteps:
        """Every step's result for ``sentence`` (see :class:`SentenceSteps`)."""
        if not isinstance(sentence, str):
            raise ValueError(f"a sentence must be a str, got {sentence!r}")
        letters = remove_non_letters(sentence)
        split = split_hyphens(letters)
        lowered = lowercase(split)
        tokens = [token for token in self.tokenize(lowered) if token]
        singular = [token if token in self.stop_words else self.singular(token) for token in tokens]
        words = [
            word
            for token, word in zip(tokens, singular, strict=True)
            if token not in self.stop_words and word and word not in self.stop_words
        ]
        return SentenceSteps(sentence, letters, split, lowered, tokens, singular, words)

    def singular(self, word: str) -> str:
        """Step (iv) on one word (unchanged without a lemmatiser)."""
        if self._singular is None:
            return word
        result = self._singular(word)
        return result if isinstance(result, str) and result else word

    def describe(self) -> dict[str, Any]:
        """What this pipeline is made of, for a run's record: the sources, the stop list's
        size, and the NLTK data it lacks."""
        return {
            **self.sources,
            "n_stop_words": len(self.stop_words),
            "missing_nltk_data": list(self.missing_nltk_data),
        }

    def __repr__(self) -> str:
        parts = ", ".join(f"{k}={v}" for k, v in self.sources.items())
        return f"SentencePipeline({parts}, {len(self.stop_words)} stop words)"

    def _normalise_stop_words(self, words: Iterable[str]) -> frozenset[str]:
        out: set[str] = set()
        for word in words:
            if not isinstance(word, str):
                raise ValueError(f"a stop word must be a str, got {word!r}")
            out.update(self.tokenize(normalise(word)))
        out.discard("")
        return frozenset(out)


def _warn_fallback(missing: list[str]) -> None:
    key = " ".join(missing)
    if key in _warned:
        return
    _warned.add(key)
    used = {"stopwords": "scikit-learn's English stop list", "wordnet": "inflect's singular nouns"}
    warnings.warn(
        f"NLTK's data for the sentence pipeline is not installed ({', '.join(missing)}): "
        f"using {' and '.join(used[m] for m in missing)} instead. The paper's path (NLTK's stop "
        f"list and WordNet lemmatiser) needs: python -m nltk.downloader {' '.join(missing)}",
        TextWarning,
        stacklevel=3,
    )


@lru_cache(maxsize=1)
def default_pipeline() -> SentencePipeline:
    """One shared ``SentencePipeline()`` (auto), built on first use."""
    return SentencePipeline()
