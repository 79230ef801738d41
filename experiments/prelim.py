"""The preliminary experiment (paper, Appendix C): particles R and pseudo-observations J.

The paper's table of patterns has ten rows, lettered A-H, K and L (there is no I or J,
presumably to keep them apart from the index i and the number J):

======= ====== ==    ======= ====== ==
pattern R      J     pattern R      J
======= ====== ==    ======= ====== ==
A       1000   1     F       100    10
B       100    1     G       10     10
C       10     1     H       1      10
D       1      1     K       1500   10
E       1000   10    L       500    10
======= ====== ==    ======= ====== ==

Ten trials of each on one home (the paper's Environment 5, 103 candidates; here ``3LDK_05``
by default, 52 candidates), SpCoAE (``ig``) with Experiment I's other settings, trial k with
seed k. Outputs in ``out``: ``runs/<home>/<pattern>/trial<k>/``, ``table.csv`` / ``table.md``
(final and mean ARI, NMS, LSR, seconds per step and in total), ``curves.csv``, the paper's
figures ``figures/<comparison>.png`` (E-H, A-E, C-G, K-E-L, and all patterns) and
``pictures.png`` (the learned concepts of each pattern beside the ideal ones). The computation
time of a step is the decision plus the update (no travel, no observation), as in the paper;
measure it with one worker on a quiet machine (the paper used one CPU core).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from spcoae_torch.errors import UserError  # noqa: E402
from spcoae_torch.experiments.curves import band, by_step, colours, curve_columns, curve_rows  # noqa: E402
from spcoae_torch.experiments.homes import (  # noqa: E402
    PAPERS_DENSITY,
    Density,
    Home,
    check_homes,
    quiet_environment,
    safe_name,
)
from spcoae_torch.experiments.methods import parse_method  # noqa: E402
from spcoae_torch.experiments.pictures import comparison_figure, representative  # noqa: E402
from spcoae_torch.experiments.results import RunResult, mean_std, select, write_csv  # noqa: E402
from spcoae_torch.experiments.runner import Run, run_folder  # noqa: E402
from spcoae_torch.experiments.sweep import run_sweep  # noqa: E402
from spcoae_torch.exploration.config import EnvConfig  # noqa: E402
from spcoae_torch.planners import planner_spec  # noqa: E402

#: The paper's patterns: letter -> (R, J).
PATTERNS: dict[str, tuple[int, int]] = {
    "A": (1000, 1),
    "B": (100, 1),
    "C": (10, 1),
    "D": (1, 1),
    "E": (1000, 10),
    "F": (100, 10),
    "G": (10, 10),
    "H": (1, 10),
    "K": (1500, 10),
    "L": (500, 10),
}
#: The paper's figures of the preliminary experiment: name -> patterns compared.
COMPARISONS = {"E-H": "EFGH", "A-E": "AE", "C-G": "CG", "K-E-L": "KEL"}
CURVE_KEYS = ("ari_C", "ari_C_padded", "ari_i", "ari_i_padded", "seconds")
TABLE_VALUES = {
    "ari_C": lambda r: r.final("ari_C_padded"),
    "ari_i": lambda r: r.final("ari_i_padded"),
    "mean_ari_C": lambda r: float(np.nanmean(r.steps["ari_C_padded"])),
    "mean_ari_i": lambda r: float(np.nanmean(r.steps["ari_i_padded"])),
    "nms_C": lambda r: r.final("nms_C"),
    "lsr_C": lambda r: r.final("lsr_C"),
    "nms_i": lambda r: r.final("nms_i"),
    "lsr_i": lambda r: r.final("lsr_i"),
    "seconds_per_step": lambda r: float(r.seconds().mean()),
    "seconds_total": lambda r: float(r.seconds().sum()),
}
TABLE_COLUMNS = ["pattern", "R", "J", "runs"] + [
    f"{k}_{s}" for k in TABLE_VALUES for s in ("mean", "std")
]


def parse_patterns(text: str | Sequence[str] | None) -> list[str]:
    """Pattern letters from ``A,E,K`` (or a list); None: all ten."""
    if text is None:
        return list(PATTERNS)
    items = text.split(",") if isinstance(text, str) else list(text)
    letters = [item.strip().upper() for item in items if item.strip()]
    unknown = [p for p in letters if p not in PATTERNS]
    if unknown or not letters:
        raise UserError(f"unknown pattern(s) {unknown}; the paper's are {', '.join(PATTERNS)}")
    return list(dict.fromkeys(letters))


def plan_prelim(
    out: str | Path,
    home: Home,
    patterns: Sequence[str],
    *,
    trials: int = 10,
    method: str = "ig",
    mode: str = "grid",
    steps: int | None = None,
    device: str = "cpu",
    settings: Sequence[str] = (),
    density: Density = PAPERS_DENSITY,
) -> list[Run]:
    """Every run: pattern by pattern, trial by trial (seed = trial)."""
    if trials < 1:
        raise UserError(f"--trials must be >= 1, got {trials}")
    spec = parse_method(method)
    if "num_pseudo" not in {f.name for f in planner_spec(spec.planner).fields()}:
        raise UserError(f"--method {method!r}: the patterns set J, which this planner lacks")
    runs = []
    for pattern in patterns:
        R, J = PATTERNS[pattern]
        # The pattern's R and J win over the method's own @R= / @J=.
        pattern_method = dataclasses.replace(
            spec, particles=R, options=(*(o for o in spec.options if o[0] != "num_pseudo"),)
        )
        for trial in range(trials):
            config = pattern_method.run_config(
                pseudo=J,
                env=EnvConfig(
                    home.spec, mode, spacing=density.spacing, clearance=density.clearance
                ),
                steps=steps,
                filter={"device": device},
                seed=trial,
            ).replace(settings)
            runs.append(Run(home, pattern, trial, run_folder(out, home, pattern, trial), config))
    return runs


def table_rows(results: Sequence[RunResult], patterns: Sequence[str]) -> list[dict[str, Any]]:
    """One row per pattern: mean and std over its trials of every :data:`TABLE_VALUES`."""
    rows = []
    for pattern in patterns:
        runs = select(results, group=pattern)
        R, J = PATTERNS[pattern]
        row: dict[str, Any] = {"pattern": pattern, "R": R, "J": J, "runs": len(runs)}
        for key, value in TABLE_VALUES.items():
            row[f"{key}_mean"], row[f"{key}_std"] = mean_std([value(r) for r in runs])
        rows.append(row)
    return rows


def table_markdown(rows: Sequence[dict[str, Any]]) -> str:
    """The table in Markdown: ``mean (std)`` per value."""
    shown = (
        ("ari_C", "final ARI C", 3),
        ("ari_i", "final ARI i", 3),
        ("mean_ari_C", "mean ARI C", 3),
        ("mean_ari_i", "mean ARI i", 3),
        ("seconds_per_step", "s / step", 3),
        ("seconds_total", "s in total", 1),
    )
    lines = [
        "| Pattern | R | J | " + " | ".join(name for _, name, _ in shown) + " | runs |",
        "|---|---:|---:|" + "---:|" * (len(shown) + 1),
    ]
    for r in rows:
        cells = [
            f"{r[f'{k}_mean']:.{d}f} ({r[f'{k}_std']:.{d}f})"
            if np.isfinite(r[f"{k}_mean"])
            else "–"
            for k, _, d in shown
        ]
        lines.append(
            f"| {r['pattern']} | {r['R']} | {r['J']} | " + " | ".join(cells) + f" | {r['runs']} |"
        )
    return "\n".join(lines) + "\n"


def prelim_figure(results: Sequence[RunResult], patterns: Sequence[str], title: str) -> plt.Figure:
    """Padded and step-by-step ARI of C and i per step, seconds per step, seconds in total."""
    fig, axes = plt.subplots(2, 3, figsize=(15, 8.5))
    panels = {
        "ari_C_padded": (axes[0, 0], "ARI (predictive padding) of $C_n$"),
        "ari_i_padded": (axes[0, 1], "ARI (predictive padding) of $i_n$"),
        "seconds": (axes[0, 2], "Computation time per step [s]"),
        "ari_C": (axes[1, 0], "ARI (step-by-step) of $C_n$"),
        "ari_i": (axes[1, 1], "ARI (step-by-step) of $i_n$"),
    }
    palette = colours(len(patterns))
    totals = []
    for colour, pattern in zip(palette, patterns, strict=True):
        runs = select(results, group=pattern)
        R, J = PATTERNS[pattern]
        label = f"{pattern}: R={R}, J={J}"
        for key, (ax, name) in panels.items():
            band(ax, by_step(runs, key), label, colour)
            ax.set_title(name, fontsize=10)
            ax.set_xlabel("step")
            ax.grid(alpha=0.3)
            if key.startswith("ari"):
                ax.set_ylim(top=1.05)
        totals.append(mean_std([r.seconds().sum() for r in runs]))
    ax = axes[1, 2]
    x = np.arange(len(patterns))
    ax.bar(x, [m for m, _ in totals], yerr=[s for _, s in totals], color=palette, capsize=4)
    ax.set_xticks(x, patterns)
    ax.set_title("Computation time of all steps [s]", fontsize=10)
    ax.grid(axis="y", alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def aggregate_prelim(
    results: Sequence[RunResult],
    patterns: Sequence[str],
    home: Home,
    out: str | Path,
    mode: str = "grid",
    pictures: bool = True,
    density: Density = PAPERS_DENSITY,
) -> list[dict[str, Any]]:
    """Write the table, curves, figures and pictures; returns the table's rows."""
    out = Path(out)
    present = [p for p in patterns if select(results, group=p)]
    rows = table_rows(results, present)
    write_csv(out / "table.csv", rows, TABLE_COLUMNS)
    (out / "table.md").write_text(table_markdown(rows), encoding="utf-8")
    curves = []
    for p in present:
        R, J = PATTERNS[p]
        label = f"{p}: R={R}, J={J}"
        curves += curve_rows(home.name, p, label, select(results, group=p), CURVE_KEYS, False)
    write_csv(out / "curves.csv", curves, curve_columns(CURVE_KEYS))
    (out / "figures").mkdir(parents=True, exist_ok=True)
    figures = {name: [p for p in group if p in present] for name, group in COMPARISONS.items()}
    figures["all"] = present
    for name, group in figures.items():
        if len(group) >= (1 if name == "all" else 2):
            fig = prelim_figure(results, group, f"Patterns {', '.join(group)} on {home.name}")
            fig.savefig(out / "figures" / f"{name}.png", dpi=100)
            plt.close(fig)
    if pictures and present:
        env = quiet_environment(home.spec, mode, density)
        panels = []
        for p in present:
            run = representative(select(results, group=p))
            R, J = PATTERNS[p]
            panels.append((f"{p} (R={R}, J={J}), trial {run.trial}", run.folder))
        fig = comparison_figure(env, panels, f"{home.name}: best particle at the final step")
        fig.savefig(out / "pictures.png", dpi=80)
        plt.close(fig)
    return rows


def run_prelim(
    out: str | Path,
    *,
    home: str = "3LDK_05",
    patterns: str | Sequence[str] | None = None,
    trials: int = 10,
    method: str = "ig",
    mode: str = "grid",
    steps: int | None = None,
    device: str = "cpu",
    workers: int | None = None,
    threads: int = 1,
    backend: str = "local",
    address: str | None = None,
    gpus_per_run: float = 0.0,
    progress: bool = True,
    aggregate_only: bool = False,
    pictures: bool = True,
    settings: Sequence[str] = (),
    density: Density = PAPERS_DENSITY,
) -> list[dict[str, Any]]:
    """Run (or resume) the preliminary experiment into ``out``; returns the table's rows.

    ``home`` is one environment spec (``3LDK_05``, a SIGVerse home folder, ``default:11``);
    ``method`` a method spec (:mod:`spcoae_torch.experiments.methods`) whose R and J the
    patterns set. ``backend``, ``workers``, ``threads``, ``address`` and ``gpus_per_run`` as
    for :func:`~spcoae_torch.experiments.exp1.run_exp1`.
    """
    homes = [Home(safe_name(str(home)), str(home))]  # one environment spec, as --env takes
    letters = parse_patterns(patterns)
    runs = plan_prelim(
        out,
        homes[0],
        letters,
        trials=trials,
        method=method,
        mode=mode,
        steps=steps,
        device=device,
        settings=settings,
        density=density,
    )
    out = Path(out)
    plan = {
        "home": vars(homes[0]),
        "patterns": {p: PATTERNS[p] for p in letters},
        "trials": trials,
        "method": method,
        "mode": mode,
        "steps": steps,
        "settings": list(settings),
        "spacing": density.spacing,
        "clearance": density.clearance,
        "seeds": "trial k has seed k for every pattern",
    }
    results = run_sweep(
        runs,
        out,
        plan,
        aggregate_only=aggregate_only,
        workers=workers,
        threads=threads,
        progress=progress,
        backend=backend,
        address=address,
        gpus_per_run=gpus_per_run,
        before_runs=lambda: check_homes(homes, mode, density),
    )
    return aggregate_prelim(
        results, letters, homes[0], out, mode=mode, pictures=pictures, density=density
    )
