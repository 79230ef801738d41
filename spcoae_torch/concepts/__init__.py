"""Using what was learned: the concept map of a run, its file, and its queries.

- :class:`ConceptMap`: ``ConceptMap.load(path)`` (a ``concepts.yaml``) or
  ``ConceptMap.from_run(RUN)``; :meth:`~ConceptMap.where` (words -> a goal point on the map)
  and :meth:`~ConceptMap.what` (a point -> words, concept, position distribution), in numpy.
- The file format: ``docs/concept_map.md`` and its JSON Schema ``docs/concept_map.schema.json``.
"""

from spcoae_torch.concepts.concept_map import (
    ConceptMap,
    ConceptMapError,
    OffMapError,
    UnknownWordError,
    What,
    Where,
)

__all__ = ["ConceptMap", "ConceptMapError", "OffMapError", "UnknownWordError", "What", "Where"]
