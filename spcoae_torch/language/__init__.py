"""Language: sentence preprocessing, sentence corpora and their teacher, PMI words.

- :class:`SentencePipeline` / :func:`default_pipeline`: lower case, punctuation and stop words
  removed, singular nouns (NLTK's data when installed, a fallback without it).
- :func:`load_sentences`, :class:`SentenceTeacher`: Experiment II's room sentences.
- :func:`pmi_table`, :func:`top_words`: the words that name a position distribution.
"""

from spcoae_torch.language.pmi import pmi_table, top_words
from spcoae_torch.language.sentences import SentenceTeacher, load_sentences
from spcoae_torch.language.text import SentencePipeline, default_pipeline

__all__ = [
    "SentencePipeline",
    "SentenceTeacher",
    "default_pipeline",
    "load_sentences",
    "pmi_table",
    "top_words",
]
