"""models of spcoae-torch: the component interface and the modalities built on it.

- :class:`~models.base.Component`: the interface (see ``docs/extending.md`` to add one).
- :class:`~models.gaussian_position.GaussianPosition`: positions, NIW prior, on ``i``.
- :class:`~models.bag_of_words.BagOfWords`: words, Dirichlet prior, on ``C``.
- :class:`~models.vision_features.VisionFeatures`: image features, Dirichlet prior, on ``C``.
"""

from models.bag_of_words import BagOfWords
from models.base import Component
from models.gaussian_position import GaussianPosition
from models.vision_features import VisionFeatures

__all__ = ["BagOfWords", "Component", "GaussianPosition", "VisionFeatures"]
