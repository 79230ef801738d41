"""Pictures of an environment: the map, the candidates coloured by place, the place names."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.axes import Axes
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure
from matplotlib.transforms import Affine2D

from spcoae_torch.envs.environment import Environment
from spcoae_torch.envs.occupancy import FREE, OCCUPIED, OccupancyMap

_MAP_COLOURS = ListedColormap(["#c8c8c8", "#ffffff", "#202020"])  # unknown, free, occupied


def place_colours(n: int) -> np.ndarray:
    """``[n, 4]`` RGBA colours, one per place, as distinct as matplotlib's qualitative maps
    allow."""
    if n <= 10:
        return matplotlib.colormaps["tab10"](np.arange(n))
    if n <= 20:
        return matplotlib.colormaps["tab20"](np.arange(n))
    return matplotlib.colormaps["gist_rainbow"](np.linspace(0, 1, n, endpoint=False))


def draw_map(ax: Axes, occupancy: OccupancyMap) -> None:
    """Draw the occupancy grid in world coordinates (unknown grey, free white, occupied
    black)."""
    codes = np.zeros(occupancy.shape, dtype=np.int8)
    codes[occupancy.grid == FREE] = 1
    codes[occupancy.grid == OCCUPIED] = 2
    x0, y0, yaw = occupancy.origin
    image = ax.imshow(
        codes,
        cmap=_MAP_COLOURS,
        vmin=0,
        vmax=2,
        extent=occupancy.extent,
        origin="upper",
        interpolation="nearest",
    )
    if yaw:
        image.set_transform(Affine2D().rotate_around(x0, y0, yaw) + ax.transData)


def known_bounds(occupancy: OccupancyMap, margin: float = 0.5) -> tuple[float, float, float, float]:
    """``(x_min, x_max, y_min, y_max)`` around the cells that are not unknown, plus a margin."""
    rows, cols = np.nonzero(occupancy.grid != -1)
    if rows.size == 0:
        return occupancy.extent
    corners = occupancy.cell_to_world(
        np.array([rows.min(), rows.max()]), np.array([cols.min(), cols.max()])
    )
    half = occupancy.resolution / 2 + margin
    return (
        corners[:, 0].min() - half,
        corners[:, 0].max() + half,
        corners[:, 1].min() - half,
        corners[:, 1].max() + half,
    )


def render_environment(
    env: Environment,
    out: str | Path | None = None,
    *,
    points: np.ndarray | None = None,
    point_places: Sequence[str] | None = None,
    path: np.ndarray | None = None,
    title: str | None = None,
    dpi: int = 120,
) -> Figure:
    """Draw an environment and optionally save it.

    Args:
        env: the environment.
        out: the image file to write (PNG, PDF, SVG... by suffix); None to only return it.
        points: ``[N, 2]`` further points to mark with crosses (e.g. teaching positions).
        point_places: ``[N]`` the place name of each further point, for its colour (black for
            a name that is not one of the environment's places).
        path: ``[P, 2]`` a path to draw.
        title: the title (default: the name and the counts).
        dpi: resolution of the saved image.

    Returns:
        The matplotlib figure (a plain ``Figure``, not registered with pyplot).
    """
    x_min, x_max, y_min, y_max = known_bounds(env.map)
    aspect = (y_max - y_min) / max(x_max - x_min, 1e-9)
    width = 9.0
    fig = Figure(figsize=(width, max(3.0, min(width * aspect, 14.0)) + 0.8))  # no pyplot state
    ax = fig.subplots()
    draw_map(ax, env.map)
    colours = place_colours(env.n_places)
    counts = np.bincount(env.place_of, minlength=env.n_places)
    for p, name in enumerate(env.place_names):
        mine = env.candidates[env.place_of == p]
        ax.scatter(
            mine[:, 0],
            mine[:, 1],
            s=22,
            color=colours[p],
            edgecolors="black",
            linewidths=0.4,
            label=f"{name} ({counts[p]})",
            zorder=3,
        )
        if mine.size:
            centre = mine[np.argmin(((mine - mine.mean(axis=0)) ** 2).sum(axis=1))]
            ax.annotate(
                name,
                centre,
                xytext=(0, 7),
                textcoords="offset points",
                ha="center",
                fontsize=7,
                zorder=5,
                bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": colours[p], "alpha": 0.85},
            )
    if points is not None:
        points = np.asarray(points).reshape(-1, 2)
        point_colours: object = "black"
        if point_places is not None:
            index = {name: p for p, name in enumerate(env.place_names)}
            other = np.array([0.0, 0.0, 0.0, 1.0])
            point_colours = np.array(
                [colours[index[name]] if name in index else other for name in point_places]
            )
        ax.scatter(points[:, 0], points[:, 1], marker="x", s=14, c=point_colours, zorder=4)
    if path is not None:
        path = np.asarray(path).reshape(-1, 2)
        ax.plot(path[:, 0], path[:, 1], "-", color="crimson", linewidth=1.5, zorder=4)
    ax.scatter(*env.start, marker="*", s=160, c="gold", edgecolors="black", zorder=6, label="start")
    ax.set_xlim(x_min, x_max)
    ax.set_ylim(y_min, y_max)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(
        title or f"{env.name}: {env.n_candidates} candidates, {env.n_places} places", fontsize=10
    )
    if env.n_places <= 30:
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, frameon=False)
    fig.tight_layout()
    if out is not None:
        out = Path(out)
        out.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(out, dpi=dpi)
    return fig
