"""Pictures of what the robot learned: concepts on the map, position distributions, path."""

from __future__ import annotations

import functools
import unicodedata
from collections.abc import Mapping, Sequence
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib import font_manager  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Ellipse, Patch  # noqa: E402
from matplotlib.transforms import Affine2D  # noqa: E402

from spcoae_torch.envs import Environment, OccupancyMap  # noqa: E402
from spcoae_torch.envs.render import draw_map, known_bounds, place_colours  # noqa: E402
from spcoae_torch.envs.sigverse import ENGLISH  # noqa: E402

#: Fonts with Japanese glyphs, the first installed one is added to matplotlib's fallbacks.
CJK_FONTS = (
    "Noto Sans CJK JP",
    "Noto Sans JP",
    "Source Han Sans JP",
    "IPAexGothic",
    "IPAGothic",
    "TakaoGothic",
    "Hiragino Sans",
    "Yu Gothic",
    "MS Gothic",
)


@functools.cache
def cjk_font() -> str | None:
    """The first installed font of :data:`CJK_FONTS` (then used as a fallback font), or None."""
    installed = {f.name for f in font_manager.fontManager.ttflist}
    found = next((name for name in CJK_FONTS if name in installed), None)
    if found is not None:
        family = matplotlib.rcParams["font.family"]
        matplotlib.rcParams["font.family"] = [*family, found]
    return found


def printable(text: str) -> str:
    """``text`` as the installed fonts draw it: without a Japanese font (:func:`cjk_font`),
    each Japanese word of the SIGVerse data is drawn as its English name (``寝室`` ->
    ``bedroom``) instead of empty boxes; other text is unchanged."""
    if cjk_font() is not None or text.isascii():
        return text
    return " ".join(
        ENGLISH.get(word, word) if any(_is_cjk(ch) for ch in word) else word
        for word in text.split(" ")
    )


def _is_cjk(char: str) -> bool:
    return unicodedata.east_asian_width(char) in ("W", "F")


def covariance_ellipse(mean: np.ndarray, cov: np.ndarray, scale: float = 2.0, **kw) -> Ellipse:
    """The ``scale``-sigma ellipse of a 2-D Gaussian."""
    values, vectors = np.linalg.eigh(cov)
    angle = np.degrees(np.arctan2(vectors[1, 1], vectors[0, 1]))
    width, height = 2 * scale * np.sqrt(np.maximum(values[::-1], 0))
    return Ellipse(mean, width, height, angle=angle, **kw)


def _frame(ax: plt.Axes, occupancy: OccupancyMap, title: str) -> None:
    """Show the known part of ``occupancy`` (:func:`known_bounds`) at equal scale, in metres,
    under ``title``: the frame of :func:`draw_learned` and :func:`draw_density`."""
    x0, x1, y0, y1 = known_bounds(occupancy)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_title(title, fontsize=9)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")


#: The edge width of a candidate's mark in :func:`draw_learned` (and its legend), and of a
#: visited candidate's.
_EDGE, _VISITED_EDGE = 0.3, 1.4


def draw_learned(
    ax: plt.Axes,
    env: Environment,
    concepts: np.ndarray,
    means: np.ndarray,
    covariances: np.ndarray,
    slot_concepts: np.ndarray,
    *,
    path: np.ndarray | None = None,
    labels: Mapping[int, str] | None = None,
    visited: np.ndarray | None = None,
    title: str = "",
    legend: bool = False,
) -> None:
    """Draw one particle's learned model on the map.

    Args:
        concepts: ``[A]`` the concept of every candidate (padded); the colour of its point.
        means, covariances: ``[K', 2]`` and ``[K', 2, 2]`` of the position distributions in use,
            each drawn as its 2σ ellipse {x : (x − μ)ᵀ Σ⁻¹ (x − μ) = 4}.
        slot_concepts: ``[K']`` the concept most associated with each (the ellipse colour).
        path: ``[P, 2]`` the robot's path so far; its last point is the robot.
        labels: text per drawn distribution (e.g. its top words), by row of ``means``.
        visited: ``[A]`` bool; visited candidates are drawn with a thick edge.
        legend: add a legend below the map saying what each mark is.
    """
    draw_map(ax, env.map)
    colours = place_colours(
        max(int(concepts.max(initial=0)), int(slot_concepts.max(initial=0))) + 1
    )
    edge = np.where(visited, _VISITED_EDGE, _EDGE) if visited is not None else _EDGE
    ax.scatter(
        env.candidates[:, 0],
        env.candidates[:, 1],
        s=26,
        c=colours[concepts],
        edgecolors="black",
        linewidths=edge,
        zorder=3,
    )
    for row, (mean, cov) in enumerate(zip(means, covariances, strict=True)):
        colour = colours[slot_concepts[row]]
        ax.add_patch(covariance_ellipse(mean, cov, fill=False, lw=2, ec=colour, zorder=4))
        if labels and row in labels:
            ax.annotate(
                "\n".join(printable(line) for line in labels[row].split("\n")),
                mean,
                fontsize=7,
                ha="center",
                zorder=5,
                bbox=dict(boxstyle="round,pad=0.2", fc="white", alpha=0.8, lw=0),
            )
    if path is not None and len(path) > 1:
        ax.plot(path[:, 0], path[:, 1], "-", color="#d62728", lw=0.8, alpha=0.7, zorder=2)
        ax.plot(*path[-1], "o", color="#d62728", ms=6, zorder=6)
    _frame(ax, env.map, title)
    if legend:
        ax.legend(
            handles=learned_legend(visited is not None, path is not None and len(path) > 0),
            loc="upper center",
            bbox_to_anchor=(0.5, -0.09),
            ncol=3,
            fontsize=7,
            frameon=False,
        )


def first_visits(order: Sequence[int], count: int) -> np.ndarray:
    """``[count]`` the step (1-based) at which each candidate was first visited, 0 if never:
    ``order [T]`` is the candidate of each step."""
    steps = np.zeros(count, dtype=int)
    candidates, first = np.unique(np.asarray(order, dtype=int), return_index=True)
    steps[candidates] = first + 1
    return steps


def draw_order(
    ax: plt.Axes,
    env: Environment,
    order: Sequence[int],
    path: np.ndarray | None = None,
    *,
    numbered: int = 10,
    title: str = "",
) -> None:
    """Where the robot went, in order: each candidate coloured by the step of its first visit
    (``order [T]``, the candidate of each step; viridis, early dark), never-visited ones grey,
    the first ``numbered`` visits labelled with their step, and ``path [P, 2]`` (the A* route)
    as a line."""
    draw_map(ax, env.map)
    steps = first_visits(order, len(env.candidates))
    seen = steps > 0
    xy = env.candidates
    ax.scatter(*xy[~seen].T, s=14, c="#bbbbbb", edgecolors="none", zorder=3)
    ax.scatter(
        *xy[seen].T,
        s=26,
        c=steps[seen],
        cmap="viridis",
        edgecolors="black",
        linewidths=0.3,
        vmin=1,
        vmax=max(int(steps.max()), 2),
        zorder=4,
    )
    for candidate in np.flatnonzero((steps > 0) & (steps <= numbered)):
        ax.annotate(
            str(steps[candidate]),
            xy[candidate],
            fontsize=7,
            xytext=(3, 3),
            textcoords="offset points",
            zorder=5,
        )
    if path is not None and len(path) > 1:
        ax.plot(path[:, 0], path[:, 1], "-", color="#d62728", lw=0.7, alpha=0.6, zorder=2)
    _frame(ax, env.map, title)


def learned_legend(visited: bool = True, path: bool = True) -> list[Any]:
    """Legend handles for :func:`draw_learned`'s marks."""
    grey = "#7f7f7f"

    def candidate(edge: float, label: str) -> Line2D:
        return Line2D([], [], ls="", marker="o", ms=5, mfc=grey, mec="black", mew=edge, label=label)

    handles: list[Any] = [
        candidate(_EDGE, "candidate (colour: its concept)"),
        Patch(fill=False, ec=grey, lw=2, label="position distribution (2σ ellipse)"),
        Patch(fill=True, fc="white", ec="none", label="label: words of positive PMI"),
    ]
    if visited:
        handles.insert(1, candidate(_VISITED_EDGE, "visited candidate"))
    if path:
        handles += [
            Line2D([], [], color="#d62728", lw=0.8, alpha=0.7, label="path"),
            Line2D([], [], ls="", marker="o", ms=6, color="#d62728", label="robot"),
        ]
    return handles


def draw_density(
    ax: plt.Axes,
    occupancy: OccupancyMap,
    density: np.ndarray,
    *,
    goal: np.ndarray | None = None,
    candidates: np.ndarray | None = None,
    probabilities: np.ndarray | None = None,
    title: str = "",
    label: str = "p(x | S) [1/m²]",
) -> None:
    """Draw a density over the map, e.g. p(x | S) of ``spcoae where``.

    Args:
        density: ``[H, W]`` its values at the centres of the grid's cells (rows from the
            top, as the grid); values below a thousandth of the largest are not drawn.
        goal: ``[2]`` a point to mark with a star.
        candidates, probabilities: ``[k, 2]`` points to mark and ``[k]`` their
            probabilities, written beside them.
    """
    draw_map(ax, occupancy)
    shown = np.ma.masked_less(density, density.max() * 1e-3)
    x0, y0, yaw = occupancy.origin
    image = ax.imshow(
        shown,
        cmap="viridis",
        alpha=0.8,
        extent=occupancy.extent,
        origin="upper",
        interpolation="nearest",
        zorder=2,
    )
    if yaw:
        image.set_transform(Affine2D().rotate_around(x0, y0, yaw) + ax.transData)
    ax.figure.colorbar(image, ax=ax, shrink=0.7, label=label)
    if candidates is not None and len(candidates):
        ax.scatter(
            candidates[:, 0],
            candidates[:, 1],
            s=30,
            facecolors="none",
            edgecolors="#d62728",
            linewidths=1.2,
            zorder=4,
            label="best candidates",
        )
        if probabilities is not None:
            for (x, y), p in zip(candidates, probabilities, strict=True):
                ax.annotate(
                    f"{p:.2f}",
                    (x, y),
                    xytext=(4, 4),
                    textcoords="offset points",
                    fontsize=7,
                    color="#d62728",
                    zorder=5,
                )
    if goal is not None:
        ax.plot(
            *goal, marker="*", ms=14, color="#ff7f0e", mec="black", ls="", zorder=6, label="goal"
        )
    _frame(ax, occupancy, title)
    if goal is not None or candidates is not None:
        ax.legend(
            loc="upper center", bbox_to_anchor=(0.5, -0.09), ncol=2, fontsize=7, frameon=False
        )


def figure_grid(count: int, width: float = 5.0) -> tuple[plt.Figure, Sequence[plt.Axes]]:
    """A row of ``count`` square panels."""
    fig, axes = plt.subplots(1, count, figsize=(width * count, width), squeeze=False)
    return fig, list(axes[0])
