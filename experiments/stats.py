"""Learning efficiency: box plots of NMS and LSR, Welch's t-tests with Bonferroni's correction.

As in the paper's figure of learning efficiency: for each metric, every pair of methods is
compared by Welch's t-test (``scipy.stats.ttest_ind(equal_var=False)``, two-sided) over all
runs (homes x trials); the p-values are multiplied by the number of pairs of that metric
(Bonferroni, capped at 1) and a corrected p < 0.01 is significant. Two samples without any
spread get p = 1 when their means are equal and p = 0 otherwise (the t statistic is undefined).
"""

from __future__ import annotations

import itertools
import math
import warnings
from collections.abc import Mapping, Sequence

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from scipy import stats as scipy_stats  # noqa: E402

from spcoae_torch.experiments.curves import colours  # noqa: E402

#: The significance level of the corrected p-values.
ALPHA = 0.01
#: The box plots of the paper (metric key -> title; the arrow points to the better value).
BOXES = {
    "nms_C": "NMS↓ of index $C_n$",
    "nms_i": "NMS↓ of index $i_n$",
    "lsr_C": "LSR↑ of index $C_n$",
    "lsr_i": "LSR↑ of index $i_n$",
}
STATS_COLUMNS = [
    "metric",
    "method_a",
    "method_b",
    "n_a",
    "n_b",
    "mean_a",
    "mean_b",
    "t",
    "p",
    "p_bonferroni",
    "significant",
]


def welch(a: Sequence[float], b: Sequence[float]) -> tuple[float, float]:
    """Welch's two-sided t-test: (t, p); see the module docstring for samples without spread."""
    x, y = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if len(x) < 2 or len(y) < 2:
        return float("nan"), float("nan")
    if np.ptp(x) == 0 and np.ptp(y) == 0:
        return (0.0, 1.0) if x[0] == y[0] else (math.copysign(math.inf, x[0] - y[0]), 0.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # nearly identical samples
        result = scipy_stats.ttest_ind(x, y, equal_var=False)
    return float(result.statistic), float(result.pvalue)


def pairwise(
    samples: Mapping[str, Sequence[float]], metric: str, alpha: float = ALPHA
) -> list[dict]:
    """Welch's t-test between every pair of ``samples`` (method -> values), Bonferroni-corrected
    over the pairs; rows of ``stats.csv``."""
    pairs = list(itertools.combinations(samples, 2))
    rows = []
    for a, b in pairs:
        t, p = welch(samples[a], samples[b])
        corrected = min(1.0, p * len(pairs)) if math.isfinite(p) else float("nan")
        rows.append(
            {
                "metric": metric,
                "method_a": a,
                "method_b": b,
                "n_a": len(samples[a]),
                "n_b": len(samples[b]),
                "mean_a": float(np.mean(samples[a])) if len(samples[a]) else float("nan"),
                "mean_b": float(np.mean(samples[b])) if len(samples[b]) else float("nan"),
                "t": t,
                "p": p,
                "p_bonferroni": corrected,
                "significant": bool(math.isfinite(corrected) and corrected < alpha),
            }
        )
    return rows


def stars(p: float) -> str:
    """``***`` p < 0.001, ``**`` p < 0.01 (the paper's threshold)."""
    return "***" if p < 0.001 else "**" if p < ALPHA else ""


def box_panel(
    ax: plt.Axes,
    samples: Mapping[str, Sequence[float]],
    labels: Mapping[str, str],
    tests: Sequence[dict],
    title: str,
) -> None:
    """One box plot with a bracket over every significantly different pair."""
    names = list(samples)
    data = [np.asarray(samples[n], dtype=float) for n in names]
    boxes = ax.boxplot(data, patch_artist=True, widths=0.6)
    for patch, colour in zip(boxes["boxes"], colours(len(names)), strict=True):
        patch.set_facecolor(colour)
        patch.set_alpha(0.55)
    ax.set_xticks(range(1, len(names) + 1), [labels[n] for n in names], rotation=25, ha="right")
    top = max((float(np.nanmax(d)) for d in data if d.size), default=100.0)
    step = 0.06 * max(top, 1.0)
    level = top + step
    for row in tests:
        if not row["significant"]:
            continue
        x1, x2 = names.index(row["method_a"]) + 1, names.index(row["method_b"]) + 1
        ax.plot([x1, x1, x2, x2], [level, level + step / 3, level + step / 3, level], "k-", lw=0.8)
        ax.text(
            (x1 + x2) / 2, level + step / 3, stars(row["p_bonferroni"]), ha="center", va="bottom"
        )
        level += step
    ax.set_ylim(-0.05 * max(top, 1.0), max(level + step, 105.0))
    ax.set_title(title, fontsize=10)
    ax.grid(axis="y", alpha=0.3)


def efficiency_figure(
    samples: Mapping[str, Mapping[str, Sequence[float]]],
    labels: Mapping[str, str],
    tests: Mapping[str, Sequence[dict]],
    title: str = "",
) -> plt.Figure:
    """The 2 x 2 box plots of NMS and LSR (``samples[metric][method]``)."""
    fig, axes = plt.subplots(2, 2, figsize=(12, 10))
    for ax, (key, name) in zip(axes.flat, BOXES.items(), strict=True):
        box_panel(ax, samples[key], labels, tests[key], name)
    fig.suptitle(
        (title + "\n" if title else "")
        + f"Welch's t-test, Bonferroni-corrected: ** p < {ALPHA}, *** p < 0.001",
        fontsize=10,
    )
    fig.tight_layout()
    return fig
