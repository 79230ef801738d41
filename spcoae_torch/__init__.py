"""spcoae-torch: SpCoAE spatial concept formation with active exploration (PyTorch + Pyro).

The names most users need are importable from here: ``ParticleFilter``, ``Observation``,
``Hyperparameters``, ``paper_model`` (loaded lazily, so that ``models/`` can import the
package's small helpers without a cycle).
"""

from importlib import import_module
from importlib.metadata import PackageNotFoundError, version
from typing import Any

try:
    __version__ = version("spcoae-torch")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"

_EXPORTS = {
    "ParticleFilter": "spcoae_torch.smc",
    "Observation": "spcoae_torch.observation",
    "Hyperparameters": "spcoae_torch.hyperparams",
    "paper_model": "spcoae_torch.factory",
    "SpatialConceptModel": "spcoae_torch.model",
}

__all__ = ["__version__", *_EXPORTS]


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'spcoae_torch' has no attribute {name!r}")
