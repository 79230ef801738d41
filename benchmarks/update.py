"""Time one particle-filter update (Algorithm 1) after 100 observations, K = L = 10.

    python benchmarks/update.py [--json] [--repeats N] [--particles 10 100 1000 10000]
                                [--dtype float64 float32] [--compile]

Each row: the median over ``--repeats`` updates of the time of one update (sampling,
weighting and multinomial resampling of all particles), on the CPU and, when present, CUDA;
``--dtype`` adds a row per precision (default: float64 on the CPU, float32 on CUDA).
``--compile`` adds rows with the model's ``sample_assignment`` (Eq. qn and the draw of
(C_n, i_n), about half of an update) through ``torch.compile`` with dynamic shapes (the number
of the filter's lineages changes from step to step), its compile time apart; where no compiler
works the row says so.
"""

from __future__ import annotations

import time

import torch
from common import WORDS, devices, emit, learned_filter, median_seconds, parser

from spcoae_torch.observation import Observation


def main() -> None:
    p = parser(__doc__)
    p.add_argument("--particles", type=int, nargs="+", default=[10, 100, 1000, 10000])
    p.add_argument("--observations", type=int, default=100)
    p.add_argument("--dtype", nargs="+", choices=["float64", "float32"], default=None)
    p.add_argument("--compile", action="store_true", help="add torch.compile rows")
    args = p.parse_args()
    rows = []
    for device in devices():
        default = "float64" if device.type == "cpu" else "float32"
        for name in args.dtype or [default]:
            dtype = getattr(torch, name)
            for R in args.particles:
                for compiled in (False, True) if args.compile else (False,):
                    rows.append(row(args, device, dtype, R, compiled))
    emit(rows, ["R", "device", "dtype", "compiled", "threads", "ms", "us_per_particle"], args.json)


def row(args, device: torch.device, dtype: torch.dtype, R: int, compiled: bool) -> dict:
    """One timed row; ``compiled``: ``sample_assignment`` through ``torch.compile`` (compiled
    and checked against the eager draw from the same seed before the timing)."""
    pf = learned_filter(args.observations, R, device, dtype)
    obs = Observation(position=[0.5, -0.5], words=[WORDS[3]])
    status = "no"
    if compiled:
        eager = pf.model.sample_assignment
        start = time.perf_counter()
        try:
            pf.model.sample_assignment = torch.compile(eager, dynamic=True)
            state, encoded = pf.state, {k: v[None] for k, v in pf.encode(obs).items()}
            drawn = [
                draw(state.n_ci, state.stats, encoded, torch.Generator(device).manual_seed(0))
                for draw in (pf.model.sample_assignment, eager)
            ]
            same = all(torch.equal(a, b) for a, b in zip(*(d[:2] for d in drawn), strict=True))
            same = same and torch.allclose(drawn[0][2], drawn[1][2])
            status = f"yes ({time.perf_counter() - start:.0f} s to compile, same: {same})"
        except Exception as error:  # noqa: BLE001 - no compiler here: say so, time eager
            pf.model.sample_assignment = eager
            status = f"unavailable ({type(error).__name__}), eager"
    seconds = median_seconds(lambda: pf.update(obs), repeats=args.repeats, device=device)
    return {
        "R": R,
        "K": 10,
        "L": 10,
        "observations": args.observations,
        "device": device.type,
        "dtype": str(dtype).removeprefix("torch."),
        "compiled": status,
        "threads": torch.get_num_threads(),
        "median_s": seconds,
        "ms": seconds * 1e3,
        "us_per_particle": seconds * 1e6 / R,
    }


if __name__ == "__main__":
    main()
