"""spcoae-torch: SpCoAE spatial concept formation with active exploration (PyTorch + Pyro)."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("spcoae-torch")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"

__all__ = ["__version__"]
