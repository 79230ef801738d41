"""Real sentences about rooms, and a teacher who answers with them (Experiment II).

- :func:`load_sentences`: the room-sentence corpus (``$SPCOAE_SENTENCES`` or
  ``../shared/datasets/room_sentences``; COCO captions that name one room type), or, with a
  :class:`SentenceWarning`, the small built-in set where the corpus is absent.
- :func:`room_type_mapping` / :func:`room_type_of`: place names (``bedroom_B``, ``リビング``)
  to the corpus's room types, from the data file ``spcoae_torch/language/data/room_types.json``.
- :class:`SentenceTeacher`: at each visit of a candidate, a different sentence about the room
  type of its place, drawn without replacement (seeded), turned into a bag of words by a
  :class:`~spcoae_torch.language.text.SentencePipeline`.
"""

from __future__ import annotations

import json
import re
import unicodedata
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any, Literal

import numpy as np

from spcoae_torch.envs.environment import Environment
from spcoae_torch.envs.teacher import Teacher
from spcoae_torch.errors import UserError
from spcoae_torch.language.text import SentencePipeline, default_pipeline
from spcoae_torch.observation import Observation
from spcoae_torch.paths import data_root_search, room_sentences_root

#: The corpus file inside the room-sentence folder.
CORPUS_FILE = "coco_val2017_room_captions.json"
#: ``_A`` ... ``_Z``, ``_27``...: the suffix :func:`~spcoae_torch.envs.unique_names` adds.
_UNIQUE_SUFFIX = re.compile(r"[_\- ](?:[A-Z]|\d+)$")


class SentenceError(UserError, ValueError):
    """A sentence corpus or room-type mapping that cannot be used; the message says why."""


class SentenceWarning(UserWarning):
    """The real room-sentence corpus is absent and the built-in sentences stand in."""


# ---------------------------------------------------------------------- the corpus
@dataclass(frozen=True)
class Caption:
    """One sentence about a room.

    Attributes:
        room_type: the corpus's room type (``kitchen``, ``toilet/restroom``...).
        text: the sentence as written.
        image_id: the image it describes (captions of one image overlap); None when the
            sentence stands alone.
        id: its id in the corpus.
    """

    room_type: str
    text: str
    image_id: int | str | None = None
    id: int | str | None = None


@dataclass(eq=False)
class SentenceCorpus:
    """Sentences by room type.

    Attributes:
        captions: room type -> its captions, in the corpus's order.
        source: the file read, or ``built-in``.
        builtin: whether these are the built-in stand-in sentences.
    """

    captions: dict[str, list[Caption]]
    source: str
    builtin: bool = False

    @property
    def room_types(self) -> list[str]:
        """The room types, in the corpus's order."""
        return list(self.captions)

    def __len__(self) -> int:
        return sum(len(c) for c in self.captions.values())

    def n_images(self, room_type: str) -> int:
        """How many different images (or lone sentences) a room type's captions describe."""
        return len({_image_key(c, i) for i, c in enumerate(self.captions[room_type])})

    @classmethod
    def from_json(cls, path: str | Path, *, builtin: bool = False) -> SentenceCorpus:
        """Read a corpus file: a JSON object ``room type -> [{"caption", "image_id", "id"}]``
        (the built-in file wraps that object in ``{"sentences": ...}``).

        Raises:
            SentenceError: the file cannot be read or has another shape.
        """
        path = Path(path)
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
            raise SentenceError(f"{path}: cannot read the sentence corpus: {error}") from None
        return cls.from_dict(data, str(path), builtin=builtin)

    @classmethod
    def from_dict(cls, data: Any, source: str, *, builtin: bool = False) -> SentenceCorpus:
        """A corpus from its JSON value (see :meth:`from_json`); ``source`` names it in
        messages."""
        if isinstance(data, dict) and isinstance(data.get("sentences"), dict):
            data = data["sentences"]
        if not isinstance(data, dict) or not data:
            raise SentenceError(f"{source}: expected an object 'room type -> list of captions'")
        captions: dict[str, list[Caption]] = {}
        for room_type, items in data.items():
            if not isinstance(room_type, str) or not room_type.strip():
                raise SentenceError(f"{source}: a room type must be a non-empty name")
            if not isinstance(items, list):
                raise SentenceError(f"{source}: {room_type!r} must map to a list of captions")
            out = [_caption(item, k, room_type, source) for k, item in enumerate(items)]
            if out:
                captions[room_type] = out
        if not captions:
            raise SentenceError(f"{source}: no captions")
        return cls(captions, source, builtin)

    @classmethod
    def builtin_set(cls) -> SentenceCorpus:
        """The small built-in set (a few sentences per room type, written for the project)."""
        text = resources.files("spcoae_torch.language").joinpath("data", "builtin_sentences.json")
        data = json.loads(text.read_text(encoding="utf-8"))
        return cls.from_dict(data, "built-in", builtin=True)


def _caption(item: Any, k: int, room_type: str, source: str) -> Caption:
    """Caption ``k`` of ``room_type`` from its JSON value, checked."""
    text = item.get("caption") if isinstance(item, dict) else None
    if not isinstance(text, str) or not text.strip():
        shown = repr(item) if len(repr(item)) <= 80 else repr(item)[:77] + "..."
        raise SentenceError(
            f"{source}: caption {k} of {room_type!r} has no 'caption' text: {shown}"
        )
    for key in ("image_id", "id"):
        value = item.get(key)
        if isinstance(value, bool) or not isinstance(value, int | str | type(None)):
            raise SentenceError(
                f"{source}: caption {k} of {room_type!r}: {key!r} must be an integer or a "
                f"string, got {value!r}"
            )
    return Caption(room_type, text, item.get("image_id"), item.get("id"))


def corpus_file(root: str | Path | None = None) -> Path:
    """The corpus's JSON file: ``root`` itself when it is one, else ``root/CORPUS_FILE``
    (default root: ``$SPCOAE_SENTENCES`` or ``../shared/datasets/room_sentences``)."""
    path = Path(root) if root is not None else room_sentences_root()
    return path if path.suffix.lower() == ".json" else path / CORPUS_FILE


def load_sentences(root: str | Path | None = None, *, fallback: bool = True) -> SentenceCorpus:
    """The room-sentence corpus.

    Args:
        root: the corpus folder (or its JSON file); default: ``$SPCOAE_SENTENCES`` or
            ``../shared/datasets/room_sentences``.
        fallback: where the corpus is absent, return the built-in sentences with a
            :class:`SentenceWarning` (they let a command run; results use the real corpus);
            False raises instead.

    Raises:
        SentenceError: the corpus is absent (without ``fallback``) or malformed.
    """
    file = corpus_file(root)
    if file.is_file():
        return SentenceCorpus.from_json(file)
    message = (
        f"the room-sentence corpus is not at {file} (pass --data-root, set SPCOAE_DATA or "
        f"SPCOAE_SENTENCES; {data_root_search()})"
    )
    if not fallback:
        raise SentenceError(message)
    corpus = SentenceCorpus.builtin_set()
    warnings.warn(
        f"{message}: using the {len(corpus)} built-in sentences instead, enough to run but "
        "not for results",
        SentenceWarning,
        stacklevel=2,
    )
    return corpus


# ---------------------------------------------------------------------- room types
def _key(name: str) -> str:
    """How place names are compared: NFC, lowercase, ``_`` and ``-`` as spaces."""
    text = unicodedata.normalize("NFC", str(name)).lower().replace("_", " ").replace("-", " ")
    return " ".join(text.split())


def room_type_mapping(path: str | Path | None = None) -> dict[str, str]:
    """Place name -> room type, keys compared as :func:`room_type_of` does.

    Args:
        path: a JSON file ``{"places": {name: room type}}`` (or a bare object); default: the
            package's ``data/room_types.json``.
    """
    if path is None:
        file = resources.files("spcoae_torch.language").joinpath("data", "room_types.json")
        data = json.loads(file.read_text(encoding="utf-8"))
        source = "spcoae_torch/language/data/room_types.json"
    else:
        try:
            data = json.loads(Path(path).read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
            raise SentenceError(f"{path}: cannot read the room-type mapping: {error}") from None
        source = str(path)
    places = data.get("places", data) if isinstance(data, dict) else None
    if not isinstance(places, dict) or not all(
        isinstance(k, str) and isinstance(v, str) for k, v in places.items()
    ):
        raise SentenceError(f"{source}: expected an object 'place name -> room type'")
    return {_key(name): room_type for name, room_type in places.items()}


def room_type_of(place: str, mapping: Mapping[str, str] | None = None) -> str:
    """The room type of a place name: looked up as it is, then without its unique-name
    suffix (``bedroom_B`` -> ``bedroom``), with ``_``/``-`` read as spaces and case ignored.

    Raises:
        SentenceError: the name is not in the mapping.
    """
    table = {_key(k): v for k, v in (mapping or room_type_mapping()).items()}
    for name in (place, _UNIQUE_SUFFIX.sub("", place)):
        if _key(name) in table:
            return table[_key(name)]
    raise SentenceError(
        f"no room type for the place {place!r}: add it to the room-type mapping (or pass "
        "room_types=) -- the mapping knows: " + ", ".join(sorted(table))
    )


def place_room_types(
    env: Environment,
    room_types: Mapping[str, str] | Sequence[str] | None = None,
    mapping: Mapping[str, str] | None = None,
) -> list[str]:
    """``[L]`` the room type of each of ``env``'s places.

    Args:
        env: the environment.
        room_types: one room type per place (a sequence of ``L``), or place name -> room
            type for some places (the others are looked up in ``mapping``).
        mapping: the place-name mapping (default: :func:`room_type_mapping`).
    """
    if room_types is not None and not isinstance(room_types, Mapping):
        types = [str(t) for t in room_types]
        if len(types) != env.n_places:
            raise SentenceError(
                f"{len(types)} room types given for the {env.n_places} places of {env.name}"
            )
        return types
    given = {_key(k): v for k, v in (room_types or {}).items()}
    table = mapping if mapping is not None else room_type_mapping()
    return [given.get(_key(name)) or room_type_of(name, table) for name in env.place_names]


# ---------------------------------------------------------------------- the teacher
def _image_key(caption: Caption, index: int) -> tuple[str, Any]:
    if caption.image_id is None:
        return ("sentence", caption.id if caption.id is not None else index)
    return ("image", caption.image_id)


class SentenceTeacher(Teacher):
    """Answers at a candidate with its position and the bag of words of a real sentence about
    the room type of the candidate's place.

    Sentences are drawn without replacement from one deck per room type: at most one caption
    per image within one home (an image whose captions name several of the home's room types
    goes to the type with the fewest images), one caption drawn at random for each image, the
    deck shuffled (seeded). Places of one room type (three bedrooms) share its deck. When a
    deck runs out (revisits over 100 steps can outnumber a deck), it is shuffled again and
    dealt anew, so sentences then repeat; :attr:`reshuffles` counts this.

    Args:
        env: the environment.
        sentences: the corpus (default: :func:`load_sentences`, the built-in set with a
            warning where the corpus is absent).
        room_types: the room type of each place: ``[L]`` types, or place name -> type for
            some places (the rest from ``data/room_types.json``); default: all from it.
        pipeline: sentence -> words (default: ``SentencePipeline()``, NLTK's data where
            installed).
        seed: the seed of the decks and the draws.
        revisit: ``"new"`` (default): every visit draws the next sentence; ``"same"``: a
            candidate keeps the sentence of its first visit.
        include: extras of the environment to add to each answer (see
            :class:`~spcoae_torch.envs.Teacher`).

    Attributes:
        room_types: ``[L]`` the room type of each place.
        last_sentence: the sentence of the latest answer (None before the first).
        last_caption: its :class:`Caption`.
        history: one record per answer: ``candidate``, ``place``, ``room_type``, ``id``,
            ``image_id``, ``sentence``, ``words``.
        reshuffles: room type -> how often its deck ran out.

    Raises:
        SentenceError: a place with no room type, or a room type the corpus lacks.
    """

    def __init__(
        self,
        env: Environment,
        sentences: SentenceCorpus | None = None,
        room_types: Mapping[str, str] | Sequence[str] | None = None,
        pipeline: SentencePipeline | None = None,
        seed: int = 0,
        *,
        revisit: Literal["new", "same"] = "new",
        include: Sequence[str] | Mapping[str, str] = (),
    ) -> None:
        super().__init__(env, include=include)
        if revisit not in ("new", "same"):
            raise ValueError(f"revisit must be 'new' or 'same', got {revisit!r}")
        self.corpus = sentences if sentences is not None else load_sentences()
        self.room_types = place_room_types(env, room_types)
        lacking = sorted(set(self.room_types) - set(self.corpus.room_types))
        if lacking:
            places = [
                n for n, t in zip(env.place_names, self.room_types, strict=True) if t in lacking
            ]
            raise SentenceError(
                f"the sentence corpus ({self.corpus.source}) has no sentences of "
                f"{', '.join(lacking)} (for {', '.join(places)}); it has: "
                f"{', '.join(self.corpus.room_types)}"
            )
        self.pipeline = pipeline if pipeline is not None else default_pipeline()
        self.seed = int(seed)
        self.revisit = revisit
        self._rng = np.random.default_rng(self.seed)
        self._decks = self._deal()
        self._next = {t: 0 for t in self._decks}
        self.reshuffles: dict[str, int] = {t: 0 for t in self._decks}
        self._assigned: dict[int, tuple[str, int]] = {}
        self.history: list[dict[str, Any]] = []
        self.last_caption: Caption | None = None

    @property
    def last_sentence(self) -> str | None:
        """The sentence of the latest answer."""
        return self.last_caption.text if self.last_caption is not None else None

    def deck_sizes(self) -> dict[str, int]:
        """Room type -> how many sentences its deck holds (one per image)."""
        return {t: len(d) for t, d in self._decks.items()}

    def _deal(self) -> dict[str, list[int]]:
        """One deck per needed room type: indices into the corpus's captions of that type."""
        needed = sorted(set(self.room_types))
        images: dict[str, dict[tuple[str, Any], list[int]]] = {}
        for t in needed:
            by_image: dict[tuple[str, Any], list[int]] = {}
            for i, caption in enumerate(self.corpus.captions[t]):
                by_image.setdefault(_image_key(caption, i), []).append(i)
            images[t] = by_image
        owners: dict[tuple[str, Any], list[str]] = {}
        for t in needed:
            for key in images[t]:
                if key[0] == "image":
                    owners.setdefault(key, []).append(t)
        decks = {}
        for t in needed:
            deck = []
            for key, indices in images[t].items():
                types = owners.get(key, [t])
                if min(types, key=lambda u: (len(images[u]), u)) != t:
                    continue  # this image is dealt to a scarcer room type of the home
                deck.append(indices[int(self._rng.integers(len(indices)))])
            decks[t] = [deck[j] for j in self._rng.permutation(len(deck))]
        return decks

    def _draw(self, room_type: str) -> int:
        deck = self._decks[room_type]
        if self._next[room_type] >= len(deck):
            self._decks[room_type] = deck = [deck[j] for j in self._rng.permutation(len(deck))]
            self._next[room_type] = 0
            self.reshuffles[room_type] += 1
        index = deck[self._next[room_type]]
        self._next[room_type] += 1
        return index

    def sentence(self, a: int) -> Caption:
        """Draw the caption said at candidate ``a`` now (advances the deck unless
        ``revisit="same"`` and ``a`` was visited)."""
        a = self.env._index(a)
        room_type = self.room_types[int(self.env.place_of[a])]
        if self.revisit == "same" and a in self._assigned:
            room_type, index = self._assigned[a]
        else:
            index = self._draw(room_type)
            self._assigned.setdefault(a, (room_type, index))
        return self.corpus.captions[room_type][index]

    def words(self, a: int) -> list[str]:
        """Draw the sentence said at candidate ``a`` now and return its bag of words (a list
        of str); the sentence is then :attr:`last_sentence` and the end of :attr:`history`."""
        a = self.env._index(a)
        caption = self.sentence(a)
        words = self.pipeline(caption.text)
        self.last_caption = caption
        self.history.append(
            {
                "candidate": a,
                "place": self.env.place_names[int(self.env.place_of[a])],
                "room_type": caption.room_type,
                "id": caption.id,
                "image_id": caption.image_id,
                "sentence": caption.text,
                "words": list(words),
            }
        )
        return words

    def answer(self, a: int) -> Observation:
        """The observation at candidate ``a``: ``position`` (``[2]`` float64 metres),
        ``words`` (the bag of words of the sentence drawn, see :meth:`words`) and any
        included extras."""
        return super().answer(a)

    # -- resume ---------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        """Everything a resumed run needs to draw the same sentences (plain Python values:
        JSON and ``torch.save`` can store it)."""
        return {
            "seed": self.seed,
            "revisit": self.revisit,
            "source": self.corpus.source,
            "room_types": list(self.room_types),
            "rng": self._rng.bit_generator.state,
            "decks": {t: list(d) for t, d in self._decks.items()},
            "next": dict(self._next),
            "reshuffles": dict(self.reshuffles),
            "assigned": [[a, t, i] for a, (t, i) in self._assigned.items()],
            "history": [dict(h) for h in self.history],
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore :meth:`state_dict`'s state.

        Raises:
            ValueError: the state belongs to another home, corpus or set of room types.
        """
        if list(state["room_types"]) != self.room_types:
            raise ValueError(
                f"the teacher's state has the room types {state['room_types']}, this home "
                f"{self.room_types}"
            )
        decks = {str(t): [int(i) for i in d] for t, d in state["decks"].items()}
        fits = sorted(decks) == sorted(self._decks) and all(
            len(decks[t]) == len(self._decks[t])
            and all(0 <= i < len(self.corpus.captions[t]) for i in decks[t])
            for t in decks
        )
        if not fits:
            raise ValueError(
                "the teacher's state was dealt from another sentence corpus "
                f"({state.get('source')!r}, this one is {self.corpus.source!r})"
            )
        self.seed = int(state["seed"])
        self._rng.bit_generator.state = state["rng"]
        self._decks = decks
        self._next = {str(t): int(n) for t, n in state["next"].items()}
        self.reshuffles = {str(t): int(n) for t, n in state["reshuffles"].items()}
        self._assigned = {int(a): (str(t), int(i)) for a, t, i in state["assigned"]}
        self.history = [dict(h) for h in state["history"]]
        last = self.history[-1] if self.history else None
        self.last_caption = (
            None
            if last is None
            else Caption(last["room_type"], last["sentence"], last["image_id"], last["id"])
        )
