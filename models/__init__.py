"""Components: the interface and the modalities built on it (one modality each).

- :class:`~spcoae_torch.models.base.Component`: the interface (``docs/extending.md`` adds one).
- :class:`~spcoae_torch.models.gaussian_position.GaussianPosition`: positions, NIW prior, on ``i``.
- :class:`~spcoae_torch.models.bag_of_words.BagOfWords`: words, Dirichlet prior, on ``C``.
- :class:`~spcoae_torch.models.vision_features.VisionFeatures`: image features, Dirichlet
  prior, on ``C``.
"""

from spcoae_torch.models.bag_of_words import BagOfWords
from spcoae_torch.models.base import Component
from spcoae_torch.models.gaussian_position import GaussianPosition
from spcoae_torch.models.vision_features import VisionFeatures

__all__ = ["BagOfWords", "Component", "GaussianPosition", "VisionFeatures"]
