"""Experiment I's outputs from its finished runs: the table, curves, box plots, pictures.

- ``table.csv`` / ``table.md``: the paper's Table 1, per method the mean and standard
  deviation over all homes and trials of the final ARI of C and of i and of the travel
  distance in cells per step (plus NMS, LSR and seconds per step in the CSV);
  ``table_by_home.csv``: the same per home, with the batch posterior's expected final ARIs of
  C and i of that home (``ceiling_ari_C``, ``ceiling_ari_i``; :mod:`.ceiling`, also written to
  ``ceiling.csv``), empty where no run observed every candidate or the chains disagree. The
  final ARI is the padded ARI of the last step, over all candidates; after a full run (every
  candidate visited) it equals the step-by-step ARI. Standard deviations are sample ones (ddof 1).
- ``curves.csv`` and ``curves/<home>.png`` per home (by step), ``curves/all.png`` over all
  homes (by percent of the final step): the paper's figure "Evaluation values for each step".
- ``efficiency.png`` and ``stats.csv``: box plots of NMS and LSR of C and i over all runs,
  Welch's t-test with Bonferroni's correction between every pair of methods
  (:mod:`spcoae_torch.experiments.stats`); ``stats.csv`` also tests the final ARI and travel.
- ``place_pairs.csv``: per home, method and pair of places, how often the final particles put
  two of their observations in the same concept and position distribution
  (:mod:`spcoae_torch.experiments.place_pairs`: which places are merged, which are split);
  ``place_pairs_summary.csv`` its means per method by kind of pair.
- ``pictures/<home>.png``: per home the ideal concepts and, per method, the best particle at
  the final step of its representative trial (final ARI of C closest to the median).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from spcoae_torch.experiments.ceiling import (  # noqa: E402
    DEFAULT_CEILING,
    CeilingSettings,
    write_ceilings,
)
from spcoae_torch.experiments.curves import METRICS, curve_columns, curve_rows, curves_figure  # noqa: E402
from spcoae_torch.experiments.homes import PAPERS_DENSITY, Density, Home, quiet_environment  # noqa: E402
from spcoae_torch.experiments.methods import Method  # noqa: E402
from spcoae_torch.experiments.pictures import (  # noqa: E402
    comparison_figure,
    order_figure,
    representative,
)
from spcoae_torch.experiments.place_pairs import (  # noqa: E402
    PAIR_COLUMNS,
    SUMMARY_COLUMNS,
    place_pair_rows,
    summary_rows,
)
from spcoae_torch.experiments.results import RunResult, mean_std, select, write_csv  # noqa: E402
from spcoae_torch.experiments.stats import BOXES, STATS_COLUMNS, efficiency_figure, pairwise  # noqa: E402

#: Summary keys of the table: (key, column stem).
TABLE_KEYS = (
    ("ari_C_padded", "ari_C"),
    ("ari_i_padded", "ari_i"),
    ("travel_cells_per_step", "travel"),
    ("nms_C", "nms_C"),
    ("nms_i", "nms_i"),
    ("lsr_C", "lsr_C"),
    ("lsr_i", "lsr_i"),
    ("seconds_per_step", "seconds_per_step"),
)
TABLE_COLUMNS = ["method", "label", "runs", "homes"] + [
    f"{stem}_{s}" for _, stem in TABLE_KEYS for s in ("mean", "std")
]
#: The batch posterior's columns of ``table_by_home.csv``.
CEILING_KEYS = ("ceiling_ari_C", "ceiling_ari_i")
#: Keys tested pairwise in ``stats.csv``: the box plots' then the table's.
TESTED = (*BOXES, "ari_C_padded", "ari_i_padded", "travel_cells_per_step")


def table_rows(results: Sequence[RunResult], methods: Sequence[Method]) -> list[dict]:
    """One row per method: mean and std of every :data:`TABLE_KEYS` value over runs."""
    rows = []
    for method in methods:
        runs = select(results, group=method.folder)
        row = {
            "method": method.name,
            "label": method.label,
            "runs": len(runs),
            "homes": len({r.home for r in runs}),
        }
        for key, stem in TABLE_KEYS:
            row[f"{stem}_mean"], row[f"{stem}_std"] = mean_std([r.final(key) for r in runs])
        rows.append(row)
    return rows


def table_markdown(rows: Sequence[dict], title: str = "") -> str:
    """The paper's Table 1 in Markdown: ``mean (std)``, the best of each column in bold."""
    columns = (("ari_C", "ARI $C_n$", max), ("ari_i", "ARI $i_n$", max))
    columns += (("travel", "Travel distance [cells/step]", min),)
    best = {}
    for stem, _, pick in columns:
        values = [r[f"{stem}_mean"] for r in rows if np.isfinite(r[f"{stem}_mean"])]
        best[stem] = pick(values) if values else None
    lines = [f"{title}\n" if title else ""]
    lines.append("| Method | " + " | ".join(name for _, name, _ in columns) + " | runs |")
    lines.append("|---|" + "---:|" * (len(columns) + 1))
    for r in rows:
        cells = []
        for stem, _, _ in columns:
            mean, std = r[f"{stem}_mean"], r[f"{stem}_std"]
            digits = 2 if stem == "travel" else 3
            text = f"{mean:.{digits}f} ({std:.{digits}f})" if np.isfinite(mean) else "–"
            cells.append(f"**{text}**" if mean == best[stem] else text)
        lines.append(f"| {r['label']} | " + " | ".join(cells) + f" | {r['runs']} |")
    return "\n".join(lines).lstrip("\n") + "\n"


def write_tables(results, methods, homes, out: Path, ceilings: dict[str, dict]) -> list[dict]:
    """``table.csv``, ``table.md`` and ``table_by_home.csv`` (with each home's ``ceilings``
    row); returns the table's rows."""
    rows = table_rows(results, methods)
    write_csv(out / "table.csv", rows, TABLE_COLUMNS)
    title = f"Final values, mean (standard deviation) over {len(homes)} home(s) and their trials"
    (out / "table.md").write_text(table_markdown(rows, title), encoding="utf-8")
    by_home = []
    for home in homes:
        ceiling = ceilings.get(home.name, {})
        for row in table_rows(select(results, home=home.name), methods):
            by_home.append(
                {
                    "home": home.name,
                    **row,
                    "ceiling_ari_C": ceiling.get("ari_C"),
                    "ceiling_ari_i": ceiling.get("ari_i"),
                }
            )
    write_csv(out / "table_by_home.csv", by_home, ["home", *TABLE_COLUMNS, *CEILING_KEYS])
    return rows


def write_curves(results, methods, homes, out: Path) -> None:
    """``curves.csv`` and the figures of :mod:`spcoae_torch.experiments.curves`."""
    keys = list(METRICS)
    rows: list[dict] = []
    (out / "curves").mkdir(parents=True, exist_ok=True)
    scopes = [(home.name, select(results, home=home.name), False) for home in homes]
    if len(homes) > 1:
        scopes.append(("all", list(results), True))
    for name, scoped, progress in scopes:
        groups = [(m.label, select(scoped, group=m.folder)) for m in methods]
        for method, (label, runs) in zip(methods, groups, strict=True):
            if runs:
                rows += curve_rows(name, method.name, label, runs, keys, progress)
        what = "all homes" if name == "all" else name
        fig = curves_figure(groups, f"Evaluation values for each step ({what})", progress)
        fig.savefig(out / "curves" / f"{name}.png", dpi=100)
        plt.close(fig)
    write_csv(out / "curves.csv", rows, curve_columns(keys))


def write_efficiency(results, methods, out: Path) -> list[dict]:
    """``stats.csv`` and ``efficiency.png``; returns the test rows."""
    labels = {m.name: m.label for m in methods}
    samples = {
        key: {m.name: [r.final(key) for r in select(results, group=m.folder)] for m in methods}
        for key in TESTED
    }
    tests = {key: pairwise(samples[key], key) for key in TESTED}
    rows = [row for key in TESTED for row in tests[key]]
    write_csv(out / "stats.csv", rows, STATS_COLUMNS)
    fig = efficiency_figure(samples, labels, tests, f"{len(results)} runs")
    fig.savefig(out / "efficiency.png", dpi=100)
    plt.close(fig)
    return rows


def write_pictures(results, methods, homes, mode: str, out: Path, density: Density) -> None:
    """``pictures/<home>.png``: the ideal concepts and a representative run per method."""
    (out / "pictures").mkdir(parents=True, exist_ok=True)
    for home in homes:
        env = quiet_environment(home.spec, mode, density)
        panels = []
        for method in methods:
            runs = select(results, home=home.name, group=method.folder)
            if runs:
                run = representative(runs)
                panels.append(
                    (
                        f"{method.label}, trial {run.trial}: ARI C {run.final('ari_C_padded'):.2f}"
                        f", i {run.final('ari_i_padded'):.2f}",
                        run.folder,
                    )
                )
        fig = comparison_figure(env, panels, f"{home.name}: best particle at the final step")
        fig.savefig(out / "pictures" / f"{home.name}.png", dpi=90)
        plt.close(fig)


def write_orders(results, methods, homes, mode: str, out: Path, density: Density) -> None:
    """``orders/<home>.png``: the exploration order of trial 0 (the same seed) per method."""
    (out / "orders").mkdir(parents=True, exist_ok=True)
    for home in homes:
        env = quiet_environment(home.spec, mode, density)
        panels = [
            (f"{method.label}, trial {run.trial}", run.folder)
            for method in methods
            for run in select(results, home=home.name, group=method.folder)[:1]
        ]
        if panels:
            fig = order_figure(env, panels, f"{home.name}: where each method went, in order")
            fig.savefig(out / "orders" / f"{home.name}.png", dpi=80)
            plt.close(fig)


def aggregate(
    results: Sequence[RunResult],
    methods: Sequence[Method],
    homes: Sequence[Home],
    out: str | Path,
    mode: str = "grid",
    pictures: bool = True,
    density: Density = PAPERS_DENSITY,
    ceiling: CeilingSettings | None = DEFAULT_CEILING,
) -> list[dict]:
    """Write every output of Experiment I into ``out``; returns the table's rows.
    ``ceiling=None`` leaves the batch posterior out (no ``ceiling.csv``)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    ceilings = {} if ceiling is None else write_ceilings(list(results), list(homes), out, ceiling)
    rows = write_tables(results, methods, homes, out, ceilings)
    write_curves(results, methods, homes, out)
    write_efficiency(results, methods, out)
    pairs = place_pair_rows(results, methods, homes, mode, density)
    write_csv(out / "place_pairs.csv", pairs, PAIR_COLUMNS)
    write_csv(out / "place_pairs_summary.csv", summary_rows(pairs, methods), SUMMARY_COLUMNS)
    if pictures:
        write_pictures(results, methods, homes, mode, out, density)
        write_orders(results, methods, homes, mode, out, density)
    return rows
