"""Resample-move rejuvenation: the time of a filter step, and what it buys.

    python benchmarks/rejuvenation.py [--json] [--repeats N]            # the time table
    python benchmarks/rejuvenation.py --accuracy [--homes default:1 default:2] [--spacing 0.4]
                                      [--seeds 3] [--posterior]          # accuracy vs time

**Time** (Experiment I scale: R = 1000, K = L = 10, 100 observations of 10 places with 10
words already learned, with the setting of the row). A row's "ms per step" is the median over
``--repeats`` of the time of ``every`` consecutive updates divided by ``every``: the step's
cost with the rejuvenation it carries on average. Both the wall time and the thread's CPU time
are given (the CPU time is what the work costs when other jobs share the cores), and each as a
multiple of the paper's filter (``rejuvenate = 0``) measured in the same interleaved loop.

**Accuracy** (``--accuracy``): the filter (R = 1000) fed every candidate of a home once, in a
random order (the issue's protocol: the data, not the planner), with each setting: the final
weighted ARI of C and i over the observations, the mean log joint of its particles (and their
spread), the CPU seconds per step; with ``--posterior`` the batch posterior of the same data
set (collapsed Gibbs with split-merge, half the chains from the truth) as the ceiling, once per
home (the data set, every candidate, does not depend on the order).
"""

from __future__ import annotations

import statistics
import time

import numpy as np
import torch
from common import WORDS, devices, emit, learned_filter, parser

from spcoae_torch.engine import ParticleFilter
from spcoae_torch.engine.factory import paper_model
from spcoae_torch.engine.rejuvenation import DEFAULT_EVERY, DEFAULT_WINDOW
from spcoae_torch.observation import Observation

#: (sweeps, window, every, split-merge) of the time table; (0, -, -, 0) is the paper's filter.
SETTINGS = [(0, 0, 1, 0)] + [(s, w, 1, 0) for s in (1, 2) for w in (10, 20, 50)]
SETTINGS += [(1, DEFAULT_WINDOW, DEFAULT_EVERY, 0), (1, 10, 10, 0), (2, 20, 10, 0)]
SETTINGS += [(1, 10, 10, 1), (1, DEFAULT_WINDOW, 10, 1), (1, DEFAULT_WINDOW, DEFAULT_EVERY, 1)]


def learned(n: int, R: int, device: torch.device, dtype: torch.dtype, setting) -> ParticleFilter:
    """:func:`~common.learned_filter` (the data of benchmarks/update.py) with the rejuvenation
    ``setting``."""
    sweeps, window, every, split_merge = setting
    kw = {"rejuvenate": sweeps, "rejuvenate_window": max(window, 1), "rejuvenate_every": every}
    kw["rejuvenate_split_merge"] = split_merge
    return learned_filter(n, R, device, dtype, **kw)


def time_table(args) -> None:
    rows = []
    for device in devices():
        dtype = torch.float64 if device.type == "cpu" else torch.float32
        filters = {
            s: learned(args.observations, args.particles, device, dtype, s) for s in SETTINGS
        }
        obs = Observation(position=[0.5, -0.5], words=[WORDS[3]])
        wall: dict[tuple, list[float]] = {s: [] for s in SETTINGS}
        cpu: dict[tuple, list[float]] = {s: [] for s in SETTINGS}
        for repeat in range(args.repeats + 1):  # interleaved, so that load hits every row alike
            for s, pf in filters.items():
                every = s[2]
                if device.type == "cuda":
                    torch.cuda.synchronize(device)
                w0, c0 = time.perf_counter(), time.thread_time()
                for _ in range(every):
                    pf.update(obs)
                if device.type == "cuda":
                    torch.cuda.synchronize(device)
                if repeat:  # the first round is a warm-up
                    wall[s].append((time.perf_counter() - w0) / every)
                    cpu[s].append((time.thread_time() - c0) / every)
        base_wall = statistics.median(wall[SETTINGS[0]])
        base_cpu = statistics.median(cpu[SETTINGS[0]])
        for s in SETTINGS:
            sweeps, window, every, split_merge = s
            ms_wall, ms_cpu = statistics.median(wall[s]) * 1e3, statistics.median(cpu[s]) * 1e3
            rows.append(
                {
                    "sweeps": sweeps,
                    "window": window if sweeps else "-",
                    "every": every if sweeps or split_merge else "-",
                    "split_merge": split_merge,
                    "R": args.particles,
                    "observations": args.observations,
                    "device": device.type,
                    "threads": torch.get_num_threads(),
                    "ms_wall": ms_wall,
                    "x_wall": ms_wall / (base_wall * 1e3),
                    "ms_cpu": ms_cpu,
                    "x_cpu": ms_cpu / (base_cpu * 1e3),
                }
            )
    columns = ["sweeps", "window", "every", "split_merge", "device", "ms_wall", "x_wall"]
    columns += ["ms_cpu", "x_cpu"]
    emit(rows, columns, args.json)


# -- accuracy ------------------------------------------------------------------------------------
ACCURACY = [(0, 0, 1), (1, 10, 10), (2, 20, 10), (1, 10, 5), (1, 20, 5), (1, 10, 1), (2, 20, 1)]
ACCURACY = [(*s, 0) for s in ACCURACY] + [(1, 10, 10, 1), (1, 20, 5, 1)]


def accuracy_table(args) -> None:
    from spcoae_torch.engine.gibbs import GibbsSampler, convergence, log_joint, truth_start
    from spcoae_torch.engine.observation_log import encode_observations
    from spcoae_torch.envs.loader import load_environment
    from spcoae_torch.records.metrics import batched_ari, weighted_ari

    rows = []
    for home in args.homes:
        env = load_environment(home, spacing=args.spacing)
        truth_all = torch.as_tensor(env.place_of)
        for seed in range(args.seeds):
            order = np.random.default_rng(seed).permutation(env.n_candidates)
            data = [
                Observation(position=env.candidates[a].tolist(), words=env.words[a]) for a in order
            ]
            truth = truth_all[torch.as_tensor(order)]
            model = paper_model()
            log = encode_observations(model, data)
            if args.posterior and seed == 0:  # the data set is every candidate: one per home
                sampler = GibbsSampler(model, log, args.chains, seed=seed)
                c0, i0 = truth_start(truth, model.L, model.K)
                half = (torch.arange(args.chains) < (args.chains + 1) // 2).unsqueeze(-1)
                sampler.set_state(
                    torch.where(half, c0, sampler.concepts),
                    torch.where(half, i0, sampler.positions),
                )
                start = time.thread_time()
                samples = sampler.run(args.sweeps)
                T = samples.concepts.shape[0]
                scores = {
                    "ari_C": batched_ari(truth, samples.concepts.flatten(0, 1)).view(T, -1),
                    "ari_i": batched_ari(truth, samples.positions.flatten(0, 1)).view(T, -1),
                }
                report = convergence(samples, scores)
                rows.append(
                    {
                        "home": home,
                        "spacing": args.spacing,
                        "N": len(data),
                        "seed": seed,
                        "method": f"batch posterior ({args.chains} chains x {args.sweeps})",
                        "ari_C": report["expected_ari_C"],
                        "ari_i": report["expected_ari_i"],
                        "mean_log_joint": float(
                            np.mean([c["mean_log_joint"] for c in report["chains"]])
                        ),
                        "spread": report["spread_log_joint"],
                        "cpu_s_per_step": (time.thread_time() - start) / args.sweeps,
                    }
                )
            for sweeps, window, every, split_merge in args.settings or ACCURACY:
                kw = {"rejuvenate": sweeps, "rejuvenate_window": max(window, 1)}
                kw.update(rejuvenate_every=every, rejuvenate_split_merge=split_merge)
                pf = ParticleFilter(paper_model(), args.particles, seed=seed, **kw)
                start = time.thread_time()
                for obs in data:
                    pf.update(obs)
                seconds = (time.thread_time() - start) / len(data)
                w = pf.weights()
                joints = log_joint(model, log, pf.state.concepts, pf.state.positions)
                rows.append(
                    {
                        "home": home,
                        "spacing": args.spacing,
                        "N": len(data),
                        "seed": seed,
                        "method": "paper filter"
                        if not (sweeps or split_merge)
                        else f"rejuvenate {sweeps}/{window}/{every}/{split_merge}",
                        "ari_C": weighted_ari(truth, pf.state.concepts, w),
                        "ari_i": weighted_ari(truth, pf.state.positions, w),
                        "mean_log_joint": float((w.double() * joints).sum()),
                        "spread": float(joints.max() - joints.min()),
                        "cpu_s_per_step": seconds,
                    }
                )
                print(rows[-1], flush=True)
    columns = ["home", "spacing", "N", "seed", "method", "ari_C", "ari_i", "mean_log_joint"]
    emit(rows, [*columns, "spread", "cpu_s_per_step"], args.json)


def main() -> None:
    p = parser(__doc__)
    p.add_argument("--particles", type=int, default=1000)
    p.add_argument("--observations", type=int, default=100)
    p.add_argument("--accuracy", action="store_true", help="the accuracy table instead")
    p.add_argument("--homes", nargs="+", default=["default:1", "default:2"])
    p.add_argument("--spacing", type=float, default=0.4)
    p.add_argument("--seeds", type=int, default=3)
    p.add_argument("--posterior", action="store_true", help="add the batch posterior rows")
    p.add_argument("--chains", type=int, default=4)
    p.add_argument("--sweeps", type=int, default=100)
    p.add_argument(
        "--settings",
        nargs="+",
        type=lambda text: tuple(int(v) for v in text.split("/")),
        help="SWEEPS/WINDOW/EVERY/SPLIT_MERGE settings of the accuracy rows (default: nine)",
    )
    args = p.parse_args()
    if args.accuracy:
        accuracy_table(args)
    else:
        time_table(args)


if __name__ == "__main__":
    main()
