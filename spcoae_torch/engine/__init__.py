"""The engine: the spatial concept model and the Rao-Blackwellized particle filter.

- :class:`Hyperparameters`: the paper's priors (Experiment I and II sets).
- :class:`ConceptPrior`: the weak-limit Dirichlet-process prior over ``(C_n, i_n)``.
- :class:`SpatialConceptModel`: the prior composed with the components (``models``).
- :class:`ParticleState`: every particle at once, the particle dimension leading.
- :class:`ParticleFilter`: Algorithm 1 (sample, weight, resample); :data:`RESAMPLERS`;
  optional resample-move rejuvenation (:mod:`.rejuvenation`); :class:`ZeroWeightError`, an
  observation no particle can explain.
- :class:`GibbsSampler`: the batch posterior of a whole data set (collapsed Gibbs with
  split-merge moves, :mod:`.gibbs`), and :func:`log_joint`, the collapsed p(C, i, X).
- :func:`paper_model`: position + words, as in the paper.
"""

from spcoae_torch.engine.concept_prior import ConceptPrior
from spcoae_torch.engine.factory import paper_model
from spcoae_torch.engine.filter import ParticleFilter, StepResult, ZeroWeightError
from spcoae_torch.engine.gibbs import GibbsSampler, log_joint
from spcoae_torch.engine.hyperparams import Hyperparameters
from spcoae_torch.engine.model import SpatialConceptModel
from spcoae_torch.engine.particles import ParticleState
from spcoae_torch.engine.resampling import RESAMPLERS, get_resampler

__all__ = [
    "RESAMPLERS",
    "ConceptPrior",
    "GibbsSampler",
    "Hyperparameters",
    "ParticleFilter",
    "ParticleState",
    "SpatialConceptModel",
    "StepResult",
    "ZeroWeightError",
    "get_resampler",
    "log_joint",
    "paper_model",
]
