"""The batch posterior of a run's observations, beside the run's filter (``spcoae posterior``).

The run's ``config.json`` rebuilds the model, ``observations.jsonl`` gives the data set (every
observation the robot learned, in order), the environment gives the ground truth. The collapsed
Gibbs sampler with split-merge moves (:mod:`spcoae_torch.engine.gibbs`) runs ``chains``
chains, half started at the ground truth and half at random labels, for ``sweeps`` sweeps (the
first half burn-in). :func:`posterior_of_run` returns the report ``spcoae posterior`` prints:

- ``batch_posterior``: its expected ARI of C and i against the ground truth (over every kept
  draw of every chain), its best and mean log joint log p(C, i, X), and the convergence check:
  per chain its start, mean log joint and mean ARIs, their spread across chains and the split
  R-hat of the log joint (the chains agree when the spreads are small and R-hat is near 1;
  ``null`` when too few draws were kept to compute it);
- ``filter``: the run's particles at its checkpoint (``restore_explorer``): their weighted
  ARIs, and their log joints under the same function (best, weighted mean), the number of
  distinct histories.

The paper's word predictive is not exchangeable for bags of several words (no order-free
joint exists); the batch posterior then uses the exact Pólya predictive, for the filter's
particles too, and says so (``word_predictive``). Experiment I reports it per home as the
ceiling of its tables (:mod:`spcoae_torch.experiments.ceiling`).
"""

from __future__ import annotations

import math
import time
import warnings
from pathlib import Path
from typing import Any

import torch

from spcoae_torch.errors import UserError

POLYA_NOTE = "(the run's paper predictive has no order-free joint for bags of several words)"


def finite(value: Any) -> Any:
    """``value`` with every NaN or infinite float as ``None`` (strict JSON has neither)."""
    if isinstance(value, dict):
        return {k: finite(v) for k, v in value.items()}
    if isinstance(value, list):
        return [finite(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def posterior_of_run(
    path: str | Path,
    *,
    chains: int = 8,
    sweeps: int = 200,
    burn_in: int | None = None,
    split_merge: int | None = None,
    seed: int = 0,
    with_filter: bool = True,
) -> dict[str, Any]:
    """The report ``spcoae posterior`` prints (see the module); ``with_filter=False`` leaves
    the ``filter`` section out (``None``) without restoring the run's particles (the
    experiments' ceiling reads only the batch posterior)."""
    from spcoae_torch.engine import paper_model
    from spcoae_torch.engine.gibbs import (
        GibbsSampler,
        check_exchangeable,
        convergence,
        log_joint,
        truth_start,
    )
    from spcoae_torch.engine.observation_log import ObservationLog, encode_observations
    from spcoae_torch.exploration.config import RunConfig
    from spcoae_torch.exploration.modalities import extra_components
    from spcoae_torch.exploration.run_store import RunFolder
    from spcoae_torch.exploration.session import load_run_environment, restore_explorer
    from spcoae_torch.observation import Observation
    from spcoae_torch.records.metrics import batched_ari, weighted_ari

    folder = RunFolder(path)
    config = RunConfig.from_dict(folder.config())
    records = folder.observations()
    if not records:
        raise UserError(f"{folder.path} has no observation to learn from")
    env = load_run_environment(config)
    hyper = config.hyperparameters()

    def model_with(word_predictive: str) -> Any:
        return paper_model(
            hyper,
            word_predictive=word_predictive,  # type: ignore[arg-type]
            pseudo_length=config.model.pseudo_length,
            extra=extra_components(config.model.modalities),
        )

    observations = [Observation(r["observation"]) for r in records]
    predictive = "paper"
    model = model_with(predictive)
    log = encode_observations(model, observations)
    try:
        check_exchangeable(model, log)
    except ValueError:
        predictive = "polya"
        model = model_with(predictive)
        log = encode_observations(model, observations)
    N = len(log)
    scored = env.ground_truth and config.teacher == "simulated"
    truth = None
    if scored:
        candidates = torch.tensor([int(r["candidate"]) for r in records])
        truth = torch.as_tensor(env.place_of)[candidates]

    starts = ["random"] * chains
    if truth is not None:
        starts = ["truth" if b < (chains + 1) // 2 else "random" for b in range(chains)]
    sampler = GibbsSampler(model, log, chains, seed=seed, split_merge=split_merge)
    if truth is not None:
        c0, i0 = truth_start(truth, model.L, model.K)
        use = torch.tensor([s == "truth" for s in starts]).unsqueeze(-1)
        sampler.set_state(
            torch.where(use, c0.expand(chains, N), sampler.concepts),
            torch.where(use, i0.expand(chains, N), sampler.positions),
        )
    start = time.perf_counter()
    samples = sampler.run(sweeps, burn_in=burn_in)
    seconds = time.perf_counter() - start
    scores = None
    if truth is not None:
        T = samples.concepts.shape[0]
        scores = {
            "ari_C": batched_ari(truth, samples.concepts.flatten(0, 1)).view(T, chains),
            "ari_i": batched_ari(truth, samples.positions.flatten(0, 1)).view(T, chains),
        }
    report = convergence(samples, scores, starts)
    batch: dict[str, Any] = {
        "chains": chains,
        "sweeps": sweeps,
        "burn_in": sweeps // 2 if burn_in is None else burn_in,
        "split_merge_per_sweep": sampler.split_merge_per_sweep,
        "seed": seed,
        "seconds": round(seconds, 2),
        "best_log_joint": report["best_log_joint"],
        "mean_log_joint": float(samples.log_joint.to(torch.float64).mean()),
    }
    if truth is not None:
        batch["expected_ari_C"] = report["expected_ari_C"]
        batch["expected_ari_i"] = report["expected_ari_i"]
    batch["convergence"] = {
        key: report[key]
        for key in (
            "spread_log_joint",
            "spread_ari_C",
            "spread_ari_i",
            "rhat_log_joint",
            "accepted",
            "chains",
        )
        if key in report
    }
    if truth is not None:
        batch["truth_log_joint"] = float(
            log_joint(model, log, *(t.unsqueeze(0) for t in truth_start(truth, model.L, model.K)))
        )

    out: dict[str, Any] = {
        "run": str(folder.path),
        "observations": N,
        "word_predictive": predictive if predictive == "paper" else f"{predictive} {POLYA_NOTE}",
        "batch_posterior": batch,
    }
    if not with_filter:
        out["filter"] = None
        return out
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            pf = restore_explorer(folder.path, env).filter
    except FileNotFoundError:
        out["filter"] = None
        return out
    n = pf.num_observations
    weights = pf.weights().to(torch.float64).cpu()
    concepts, positions = pf.state.concepts.cpu(), pf.state.positions.cpu()
    part = log if n == N else ObservationLog(log.entries[:n])
    joints = log_joint(model, part, concepts, positions)
    filt: dict[str, Any] = {
        "particles": pf.num_particles,
        "observations": n,
        "rejuvenate": pf.rejuvenation.sweeps,
        "best_log_joint": float(joints.max()),
        "mean_log_joint": float((weights * joints).sum()),
        "distinct_histories": int(
            torch.unique(torch.cat([concepts, positions], 1), dim=0).shape[0]
        ),
    }
    if truth is not None and n:
        filt["expected_ari_C"] = weighted_ari(truth[:n], concepts, weights)
        filt["expected_ari_i"] = weighted_ari(truth[:n], positions, weights)
    out["filter"] = filt
    return out
