"""Pictures of learned concepts beside the ideal ones (the paper's figure of Environment 5).

The ideal panel colours each candidate by its ground-truth place (C = i = the place, one to
one) and draws one 2-sigma ellipse per place: the mean and covariance of its candidates plus
``SPACING² / 12`` on the diagonal (a point's spread over its 0.8 m lattice cell, so that a
place with one candidate still gets an ellipse). A learned panel is the best particle at the
final step of one run, rebuilt from the run's ``config.json`` and ``checkpoint.pt``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from spcoae_torch.envs import DEFAULT_SPACING, Environment  # noqa: E402
from spcoae_torch.records.figures import draw_learned, draw_order  # noqa: E402


def ideal_model(env: Environment) -> tuple[np.ndarray, np.ndarray]:
    """``[L, 2]`` means and ``[L, 2, 2]`` covariances of the places' candidates."""
    floor = DEFAULT_SPACING**2 / 12.0 * np.eye(2)
    means, covariances = [], []
    for place in range(env.n_places):
        points = env.candidates[env.place_of == place]
        means.append(points.mean(0))
        spread = np.cov(points.T, bias=True) if len(points) > 1 else np.zeros((2, 2))
        covariances.append(spread + floor)
    return np.array(means), np.array(covariances)


def draw_ideal(ax: plt.Axes, env: Environment, title: str = "Ideal") -> None:
    """The ideal spatial concepts and position distributions on ``ax``."""
    means, covariances = ideal_model(env)
    draw_learned(
        ax,
        env,
        env.place_of,
        means,
        covariances,
        np.arange(env.n_places),
        labels={p: name for p, name in enumerate(env.place_names)},
        title=title,
    )


def draw_run(ax: plt.Axes, env: Environment, folder: Path, title: str) -> None:
    """The best particle at the final step of the run stored in ``folder``.

    When the run cannot be rebuilt (e.g. its checkpoint was written on a GPU not present
    here), its own ``final.png`` is shown instead.
    """
    from spcoae_torch.exploration.monitor import learned_view
    from spcoae_torch.exploration.session import restore_explorer

    try:
        explorer = restore_explorer(folder, env)
        view = learned_view(explorer)
    except Exception:  # noqa: BLE001 - fall back to the picture the run drew itself
        image = folder / "final.png"
        if image.exists():
            ax.imshow(plt.imread(image))
        ax.set_title(title, fontsize=9)
        ax.axis("off")
        return
    draw_learned(
        ax,
        env,
        view.concepts,
        view.means,
        view.covariances,
        view.slot_concepts,
        visited=explorer.state.visited,
        title=title,
    )


def panel_grid(count: int, columns: int = 3, size: float = 5.0) -> tuple[plt.Figure, list]:
    """``count`` square panels in rows of ``columns`` (unused panels hidden)."""
    columns = max(1, min(columns, count))
    rows = math.ceil(count / columns)
    fig, axes = plt.subplots(rows, columns, figsize=(size * columns, size * rows), squeeze=False)
    flat = list(axes.flat)
    for ax in flat[count:]:
        ax.axis("off")
    return fig, flat[:count]


def comparison_figure(
    env: Environment, panels: Sequence[tuple[str, Path]], title: str = ""
) -> plt.Figure:
    """The ideal panel, then one panel per (title, run folder)."""
    fig, axes = panel_grid(1 + len(panels))
    draw_ideal(axes[0], env, "(a) Ideal")
    for index, (ax, (name, folder)) in enumerate(zip(axes[1:], panels, strict=True)):
        draw_run(ax, env, folder, f"({chr(ord('b') + index)}) {name}")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig


def order_figure(
    env: Environment, panels: Sequence[tuple[str, Path]], title: str = ""
) -> plt.Figure:
    """One panel per (title, run folder): the order in which that run visited the candidates
    (its ``steps.csv``) and its A* route (its checkpoint; left out if it cannot be rebuilt)."""
    from spcoae_torch.experiments.results import read_steps
    from spcoae_torch.exploration.session import restore_explorer

    fig, axes = panel_grid(len(panels))
    for ax, (name, folder) in zip(axes, panels, strict=True):
        order = read_steps(folder / "steps.csv").get("candidate", np.zeros(0)).astype(int)
        try:
            path = np.asarray(restore_explorer(folder, env).state.path)
        except Exception:  # noqa: BLE001 - the order alone still says where it went
            path = None
        draw_order(ax, env, order.tolist(), path, title=name)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig


def representative(results: Sequence, key: str = "ari_C_padded"):
    """The run whose final ``key`` is closest to the median over ``results`` (lowest trial
    on ties), to show a typical result rather than the best."""
    values = np.array([r.final(key) for r in results])
    median = np.nanmedian(values)
    order = sorted(range(len(results)), key=lambda k: (abs(values[k] - median), results[k].trial))
    return results[order[0]]
