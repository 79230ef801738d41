"""The batch-posterior ceiling of Experiment I, one per home.

Every full run of a home in Experiment I (every candidate observed once, no revisits) learns
the same data set in another order: each candidate's position with the words its place is
given (grid mode: one unique name per place). The filter of every method approximates the
same posterior p(C_1:N, i_1:N | X) at the last step, so the batch posterior of that data set,
the collapsed Gibbs sampler with split-merge moves of :mod:`spcoae_torch.engine.gibbs` run by
:func:`~spcoae_torch.exploration.batch_posterior.posterior_of_run`, gives the final ARI that
the model itself supports: the ceiling. A method's final ARI above it is luck of one order;
far below it is the filter's loss (path degeneracy; see the filter's rejuvenation).

Half the chains start at the ground truth and half at random labels. The ceiling is the
expected ARI of the random-start chains alone (a chain started at the answer and stuck there
would lift it), and only when the chains agree: the split R-hat of the log joint over all
chains at most :data:`RHAT_MAX`; otherwise ``ari_C``/``ari_i`` are empty and ``converged`` is
false (sample longer: ``--ceiling-sweeps``). ``ceiling.csv`` has a row per home: the run whose
observations were used (the first full run by method folder and trial), the ceiling, the
expected ARIs of the random-start and of the truth-start chains, the convergence check (split
R-hat, spread of the chains' mean log joints), the best log joint and the ground truth's, and
the sampler's settings and seconds. Each home's row is cached in ``ceiling/<home>.json`` with
the settings and the run it came from, so that aggregating again (``--aggregate-only``, a
resumed sweep) does not sample again.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from spcoae_torch.errors import UserError
from spcoae_torch.experiments.homes import Home
from spcoae_torch.experiments.results import RunResult, select, write_csv
from spcoae_torch.exploration.batch_posterior import posterior_of_run

CEILING_COLUMNS = [
    "home",
    "observations",
    "ari_C",
    "ari_i",
    "converged",
    "ari_C_random_starts",
    "ari_i_random_starts",
    "ari_C_truth_starts",
    "ari_i_truth_starts",
    "rhat_log_joint",
    "spread_log_joint",
    "best_log_joint",
    "truth_log_joint",
    "chains",
    "sweeps",
    "seed",
    "seconds",
    "run",
]
#: The largest split R-hat of the log joint at which the chains count as agreeing (Gelman
#: et al.'s customary 1.1).
RHAT_MAX = 1.1


@dataclass(frozen=True)
class CeilingSettings:
    """The batch posterior's chains, sweeps per chain (the first half burn-in) and seed;
    the defaults are ``spcoae posterior``'s."""

    chains: int = 8
    sweeps: int = 200
    seed: int = 0

    def __post_init__(self) -> None:
        for name, low in (("chains", 2), ("sweeps", 1)):  # a random-start chain: two at least
            if getattr(self, name) < low:
                raise UserError(f"ceiling {name} must be >= {low}, got {getattr(self, name)}")


#: ``spcoae posterior``'s settings.
DEFAULT_CEILING = CeilingSettings()


def full_run(results: list[RunResult], home: str) -> RunResult | None:
    """The first run of ``home`` (by method folder, then trial) that observed every candidate
    once, or ``None`` when no run did (``--steps`` capped them)."""
    full = [
        r
        for r in select(results, home=home)
        if "candidates" in r.summary
        and r.summary.get("steps") == r.summary["candidates"]
        and r.summary.get("ground_truth") is True
    ]
    return min(full, key=lambda r: (r.group, r.trial), default=None)


def home_ceiling(run: RunResult, out: Path, settings: CeilingSettings) -> dict[str, Any]:
    """The ``ceiling.csv`` row of ``run``'s home, from its cache when the run and the settings
    are those cached."""
    cache = out / "ceiling" / f"{run.home}.json"
    key = {"run": str(run.folder), **asdict(settings)}
    if cache.exists():
        cached = json.loads(cache.read_text(encoding="utf-8"))
        if cached.get("key") == key:
            return cached["row"]
    report = posterior_of_run(
        run.folder,
        chains=settings.chains,
        sweeps=settings.sweeps,
        seed=settings.seed,
        with_filter=False,
    )
    batch = report["batch_posterior"]
    check = batch["convergence"]
    by_start = {
        f"ari_{x}_{start}_starts": mean_over(check["chains"], f"ari_{x}", start)
        for x in ("C", "i")
        for start in ("random", "truth")
    }
    rhat = check.get("rhat_log_joint")
    converged = rhat is not None and rhat <= RHAT_MAX
    row = {
        "home": run.home,
        "observations": report["observations"],
        "ari_C": by_start["ari_C_random_starts"] if converged else None,
        "ari_i": by_start["ari_i_random_starts"] if converged else None,
        "converged": converged,
        **by_start,
        "rhat_log_joint": rhat,
        "spread_log_joint": check.get("spread_log_joint"),
        "best_log_joint": batch["best_log_joint"],
        "truth_log_joint": batch.get("truth_log_joint"),
        "chains": settings.chains,
        "sweeps": settings.sweeps,
        "seed": settings.seed,
        "seconds": batch["seconds"],
        "run": str(run.folder.relative_to(out)) if run.folder.is_relative_to(out) else "",
    }
    cache.parent.mkdir(parents=True, exist_ok=True)
    cache.write_text(json.dumps({"key": key, "row": row}, indent=1), encoding="utf-8")
    return row


def mean_over(chains: list[dict[str, Any]], key: str, start: str) -> float | None:
    """The mean of ``key`` over the chains that started at ``start``, or ``None``."""
    values = [c[key] for c in chains if c.get("start") == start and key in c]
    return sum(values) / len(values) if values else None


def write_ceilings(
    results: list[RunResult], homes: list[Home], out: Path, settings: CeilingSettings
) -> dict[str, dict[str, Any]]:
    """``ceiling.csv``: the batch-posterior row of every home with a full run; returns the
    rows by home name."""
    rows = {}
    for home in homes:
        run = full_run(results, home.name)
        if run is not None:
            rows[home.name] = home_ceiling(run, out, settings)
    write_csv(out / "ceiling.csv", list(rows.values()), CEILING_COLUMNS)
    return rows
