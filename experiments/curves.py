"""Per-step curves (mean ± std over runs) and their figures.

Within one home every run has one value per step (step 1 .. T). Over several homes, whose T
differ, the curves are drawn against the progress of the exploration in percent of the final
step: at p % each run gives its value at step ⌈p T / 100⌉ (a real step of that run, nothing
interpolated), for p = 1 .. 100.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from spcoae_torch.experiments.results import RunResult  # noqa: E402

#: The curves of the paper's figure "Evaluation values for each step", by steps.csv column.
METRICS = {
    "ari_C": "ARI (step-by-step) of $C_n$",
    "ari_C_padded": "ARI (predictive padding) of $C_n$",
    "cumulative_cells": "Cumulative travel distance [cells]",
    "ari_i": "ARI (step-by-step) of $i_n$",
    "ari_i_padded": "ARI (predictive padding) of $i_n$",
}
#: The x values over several homes: percent of the final step.
PERCENT = np.arange(1, 101)


@dataclass
class Curve:
    """Mean and standard deviation over ``n`` runs at each ``x``."""

    x: np.ndarray
    mean: np.ndarray
    std: np.ndarray
    n: int


def series(result: RunResult, key: str) -> np.ndarray:
    """One run's ``[T]`` values of a column; ``seconds`` is decision plus update time."""
    return result.seconds() if key == "seconds" else result.steps[key]


def by_step(results: Sequence[RunResult], key: str) -> Curve:
    """Mean ± std over runs at each step (runs of different lengths padded with NaN)."""
    values = [series(r, key) for r in results]
    T = max(len(v) for v in values)
    table = np.full((len(values), T), np.nan)
    for row, v in enumerate(values):
        table[row, : len(v)] = v
    return _curve(np.arange(1, T + 1), table)


def by_progress(results: Sequence[RunResult], key: str) -> Curve:
    """Mean ± std over runs at 1 .. 100 % of each run's final step."""
    rows = []
    for r in results:
        v = series(r, key)
        index = np.ceil(PERCENT * len(v) / 100).astype(int) - 1
        rows.append(v[np.clip(index, 0, len(v) - 1)])
    return _curve(PERCENT.astype(float), np.stack(rows))


def _curve(x: np.ndarray, table: np.ndarray) -> Curve:
    finite = np.isfinite(table)
    counts = finite.sum(0)
    mean = np.where(finite, table, 0.0).sum(0) / np.maximum(counts, 1)
    squares = (np.where(finite, table - mean, 0.0) ** 2).sum(0)
    std = np.where(counts > 1, np.sqrt(squares / np.maximum(counts - 1, 1)), 0.0)
    return Curve(x, np.where(counts > 0, mean, np.nan), std, int(table.shape[0]))


def colours(count: int) -> list:
    """``count`` distinct colours (tab10, then tab20)."""
    cmap = plt.get_cmap("tab10" if count <= 10 else "tab20")
    return [cmap(i % cmap.N) for i in range(count)]


def band(ax: plt.Axes, curve: Curve, label: str, colour, linestyle: str = "-") -> None:
    """A mean line with its ± std band."""
    ax.plot(curve.x, curve.mean, linestyle, color=colour, label=label, lw=1.4)
    ax.fill_between(
        curve.x, curve.mean - curve.std, curve.mean + curve.std, color=colour, alpha=0.15, lw=0
    )


def curves_figure(
    groups: Sequence[tuple[str, Sequence[RunResult]]], title: str, progress: bool = False
) -> plt.Figure:
    """The paper's 2 x 3 figure: ARI step-by-step and padded of C and i, cumulative travel,
    and the legend; ``groups`` is (label, runs) per method."""
    fig, axes = plt.subplots(2, 3, figsize=(15, 8.5))
    panels = [axes[0, 0], axes[0, 1], axes[0, 2], axes[1, 0], axes[1, 1]]
    palette = colours(len(groups))
    for ax, (key, name) in zip(panels, METRICS.items(), strict=True):
        for colour, (label, runs) in zip(palette, groups, strict=True):
            if runs:
                curve = by_progress(runs, key) if progress else by_step(runs, key)
                band(ax, curve, label, colour)
        ax.set_title(name, fontsize=10)
        ax.set_xlabel("exploration progress [% of the final step]" if progress else "step")
        if key.startswith("ari"):
            ax.set_ylim(top=1.05)
        ax.grid(alpha=0.3)
    handles, labels = panels[0].get_legend_handles_labels()
    axes[1, 2].axis("off")
    axes[1, 2].legend(handles, labels, loc="center", fontsize=11, title="Methods")
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def curve_rows(
    home: str, group: str, label: str, runs: Sequence[RunResult], keys: Sequence[str], progress
) -> list[dict]:
    """Rows of ``curves.csv``: one per x, ``<key>_mean`` and ``<key>_std`` per key."""
    curves = {k: (by_progress(runs, k) if progress else by_step(runs, k)) for k in keys}
    first = next(iter(curves.values()))
    rows = []
    for index, x in enumerate(first.x):
        row = {
            "home": home,
            "method": group,
            "label": label,
            "x": "percent" if progress else "step",
            "at": float(x) if progress else int(x),
            "runs": first.n,
        }
        for key, curve in curves.items():
            row[f"{key}_mean"] = float(curve.mean[index])
            row[f"{key}_std"] = float(curve.std[index])
        rows.append(row)
    return rows


def curve_columns(keys: Sequence[str]) -> list[str]:
    """The columns of ``curves.csv``."""
    return ["home", "method", "label", "x", "at", "runs"] + [
        f"{k}_{s}" for k in keys for s in ("mean", "std")
    ]
