"""Sequential Monte Carlo: the Rao-Blackwellized particle filter and its resamplers."""

from spcoae_torch.smc.filter import ParticleFilter, StepResult
from spcoae_torch.smc.resampling import RESAMPLERS, get_resampler

__all__ = ["ParticleFilter", "StepResult", "RESAMPLERS", "get_resampler"]
