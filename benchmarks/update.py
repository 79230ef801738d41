"""Time one particle-filter update (Algorithm 1) after 100 observations, K = L = 10.

    python benchmarks/update.py [--json] [--repeats N] [--particles 10 100 1000 10000]

Each row: the median over ``--repeats`` updates of the time of one update (sampling,
weighting and multinomial resampling of all particles), on the CPU and, when present, CUDA.
"""

from __future__ import annotations

import torch
from common import devices, emit, median_seconds, parser

from spcoae_torch.engine import ParticleFilter
from spcoae_torch.engine.factory import paper_model
from spcoae_torch.observation import Observation

WORDS = [f"place{g}" for g in range(10)]


def filter_after(n: int, R: int, device: torch.device, dtype: torch.dtype) -> ParticleFilter:
    """A filter that has learned ``n`` observations of 10 places with 10 words."""
    pf = ParticleFilter(paper_model(), R, device=device, dtype=dtype, seed=0)
    g = torch.Generator().manual_seed(0)
    centres = torch.randn(10, 2, generator=g, dtype=torch.float64) * 3
    for step in range(n):
        place = step % 10
        x = centres[place] + 0.3 * torch.randn(2, generator=g, dtype=torch.float64)
        pf.update(Observation(position=x.tolist(), words=[WORDS[place]]))
    return pf


def main() -> None:
    p = parser(__doc__)
    p.add_argument("--particles", type=int, nargs="+", default=[10, 100, 1000, 10000])
    p.add_argument("--observations", type=int, default=100)
    args = p.parse_args()
    rows = []
    for device in devices():
        dtype = torch.float64 if device.type == "cpu" else torch.float32
        for R in args.particles:
            pf = filter_after(args.observations, R, device, dtype)
            obs = Observation(position=[0.5, -0.5], words=[WORDS[3]])
            seconds = median_seconds(
                lambda pf=pf, obs=obs: pf.update(obs), repeats=args.repeats, device=device
            )
            rows.append(
                {
                    "R": R,
                    "K": 10,
                    "L": 10,
                    "observations": args.observations,
                    "device": device.type,
                    "dtype": str(dtype).removeprefix("torch."),
                    "threads": torch.get_num_threads(),
                    "median_s": seconds,
                    "ms": seconds * 1e3,
                    "us_per_particle": seconds * 1e6 / R,
                }
            )
    emit(rows, ["R", "device", "dtype", "threads", "ms", "us_per_particle"], args.json)


if __name__ == "__main__":
    main()
