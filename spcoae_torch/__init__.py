"""spcoae-torch: SpCoAE spatial concept formation with active exploration (PyTorch + Pyro).

The package shows its layers, each a subpackage that imports only the ones above it here:

- leaf modules: :mod:`~spcoae_torch.errors`, :mod:`~spcoae_torch.rng` (random draws),
  :mod:`~spcoae_torch.observation`, :mod:`~spcoae_torch.paths` (where shared data lies);
- :mod:`~spcoae_torch.envs`: maps, candidate points, travel costs, teachers;
- :mod:`~spcoae_torch.models`: the components, one modality each;
- :mod:`~spcoae_torch.engine`: the model and the particle filter;
- :mod:`~spcoae_torch.planners`: where to go next (Algorithms 2 and 3, baselines);
- :mod:`~spcoae_torch.language`: sentences, their preprocessing, PMI words;
- :mod:`~spcoae_torch.records`: ARIs, NMS/LSR, pictures;
- :mod:`~spcoae_torch.exploration`: the explorer (ask/tell) and a run kept in a folder;
- :mod:`~spcoae_torch.experiments`: the paper's experiments, composed from the above;
- :mod:`~spcoae_torch.cli`: the ``spcoae`` command.

The names most users need are exported here.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("spcoae-torch")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"

from spcoae_torch.engine import (  # noqa: E402 - after the version, which the CLI reads
    Hyperparameters,
    ParticleFilter,
    SpatialConceptModel,
    paper_model,
)
from spcoae_torch.envs import Environment, load_environment  # noqa: E402
from spcoae_torch.exploration import Explorer, explore  # noqa: E402
from spcoae_torch.observation import Observation  # noqa: E402
from spcoae_torch.planners import make_planner  # noqa: E402

__all__ = [
    "Environment",
    "Explorer",
    "Hyperparameters",
    "Observation",
    "ParticleFilter",
    "SpatialConceptModel",
    "__version__",
    "explore",
    "load_environment",
    "make_planner",
    "paper_model",
]
