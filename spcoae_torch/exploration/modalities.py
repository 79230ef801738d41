"""Optional modalities a run may add to the paper's position + words, by name (glue code).

A run's configuration lists them (``"modalities": ["vision"]``, ``spcoae explore --modality
vision``, a method ``ig-cost+vision``); each name gives the component added to the model
(:func:`spcoae_torch.engine.factory.paper_model`'s ``extra``) and the per-candidate entry of the
environment (:attr:`Environment.extras`) that the teacher reads for it. A name may carry the
component's numeric options, ``NAME[:KEY=VALUE]...`` (``vision:total=0.25:alpha=1``). Adding
a modality to the commands is one entry of :data:`MODALITIES`; the engine, the planners and the
experiments take the component as they take any other.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

from spcoae_torch.errors import UserError
from spcoae_torch.models.base import Component
from spcoae_torch.models.sentence_embedding import SentenceEmbedding
from spcoae_torch.models.vision_features import VisionFeatures


@dataclass(frozen=True)
class OptionalModality:
    """One optional modality: its observation key, the environment entry that holds each
    candidate's value (:data:`SENTENCE`: the sentence a sentence teacher says), how to make
    its component and the options ``make`` takes (numbers > 0, or ``str``)."""

    name: str
    source: str
    make: Callable[..., Component]
    description: str
    options: dict[str, type] = field(default_factory=dict)


#: The ``source`` of a modality observed from the sentence the teacher says, not from an
#: environment entry (Experiment II's teacher, :class:`~spcoae_torch.experiments.exp2.Speaker`).
SENTENCE = "sentence"


def sentence_embedding(corpus: str | None = None, **options: float | int) -> SentenceEmbedding:
    """:class:`SentenceEmbedding` with its PCA fitted on every caption of the room-sentence
    corpus at ``corpus`` (default: :func:`~spcoae_torch.language.sentences.load_sentences`'s)."""
    from spcoae_torch.language.sentences import load_sentences

    captions = load_sentences(corpus).captions.values()
    return SentenceEmbedding([c.text for room in captions for c in room], **options)


#: The optional modalities, by the name a configuration gives.
MODALITIES: dict[str, OptionalModality] = {
    "vision": OptionalModality(
        name="vision",
        source="features_path",
        make=lambda **options: VisionFeatures(name="vision", **options),
        description="GoogLeNet class probabilities of the camera image (SIGVerse teaching mode), "
        "Dirichlet-multinomial on C, one image weighing as one draw",
        options={"total": float, "alpha": float, "pseudo_draws": int},
    ),
    "embedding": OptionalModality(
        name="embedding",
        source=SENTENCE,
        make=sentence_embedding,
        description="all-MiniLM-L6-v2 embedding of the sentence said (spcoae exp2), whitened "
        "PCA to dim dimensions fitted on the sentence corpus, a Gaussian per concept with an "
        "NIW prior; needs the [language] extra",
        options={"dim": int, "kappa0": float, "nu0": float, "within": float, "corpus": str},
    ),
}


def parse_modality(text: str) -> tuple[OptionalModality, dict[str, float | int | str]]:
    """``NAME[:KEY=VALUE]...`` -> the modality and its options; :class:`UserError` naming what
    is wrong."""
    name, _, rest = text.partition(":")
    if name not in MODALITIES:
        raise UserError(f"unknown modality {name!r}; known: {', '.join(MODALITIES)}")
    modality = MODALITIES[name]
    options: dict[str, float | int | str] = {}
    for item in filter(None, rest.split(":")):
        key, _, value = item.partition("=")
        kind = modality.options.get(key)
        if kind is None:
            known = ", ".join(modality.options) or "none"
            raise UserError(f"modality {text!r}: unknown option {key!r} (known: {known})")
        if kind is str:
            if not value:
                raise UserError(f"modality {text!r}: {key} is empty")
            options[key] = value
            continue
        try:
            number = kind(value)
        except ValueError:
            what = "an integer" if kind is int else "a number"
            raise UserError(f"modality {text!r}: {key}={value!r} is not {what}") from None
        if not number > 0:
            raise UserError(f"modality {text!r}: {key} must be > 0")
        options[key] = number
    return modality, options


def check_modalities(names: Iterable[str]) -> list[str]:
    """``names`` as a list, each valid (:func:`parse_modality`) and given once;
    :class:`UserError` otherwise."""
    names = list(names)
    keys = [parse_modality(n)[0].name for n in names]
    repeated = sorted({k for k in keys if keys.count(k) > 1})
    if repeated:
        raise UserError(f"modality given twice: {', '.join(repeated)}")
    return names


def extra_components(names: Iterable[str]) -> list[Component]:
    """A fresh component for each named modality, with its options, in order."""
    made = []
    for text in check_modalities(names):
        modality, options = parse_modality(text)
        try:
            made.append(modality.make(**options))
        except ValueError as error:  # the component's own check of a value
            raise UserError(f"modality {text!r}: {error}") from None
    return made


def teacher_sources(names: Iterable[str]) -> dict[str, str]:
    """``{observation key: environment entry}`` for the teacher's ``include``."""
    sources = {}
    for text in check_modalities(names):
        modality = parse_modality(text)[0]
        sources[modality.name] = modality.source
    return sources
