"""Time one particle-filter update (Algorithm 1) after 100 observations, K = L = 10.

    python benchmarks/update.py [--json] [--repeats N] [--particles 10 100 1000 10000]

Each row: the median over ``--repeats`` updates of the time of one update (sampling,
weighting and multinomial resampling of all particles), on the CPU and, when present, CUDA.
"""

from __future__ import annotations

import torch
from common import WORDS, devices, emit, learned_filter, median_seconds, parser

from spcoae_torch.observation import Observation


def main() -> None:
    p = parser(__doc__)
    p.add_argument("--particles", type=int, nargs="+", default=[10, 100, 1000, 10000])
    p.add_argument("--observations", type=int, default=100)
    args = p.parse_args()
    rows = []
    for device in devices():
        dtype = torch.float64 if device.type == "cpu" else torch.float32
        for R in args.particles:
            pf = learned_filter(args.observations, R, device, dtype)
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
