"""Pictures: Japanese words are drawn with a Japanese font when one is installed, else by their
English names, never as empty boxes with a warning per glyph."""

from __future__ import annotations

import io
import warnings

import matplotlib.pyplot as plt
import numpy as np

from spcoae_torch.envs import load_environment
from spcoae_torch.records.figures import cjk_font, draw_learned, draw_order, first_visits, printable


def test_printable_translates_only_without_a_japanese_font():
    expected = "entrance corridor" if cjk_font() is None else "玄関 廊下"
    assert printable("玄関 廊下") == expected
    assert printable("bedroom") == "bedroom"
    assert printable("café") == "café"  # drawable by the default font: unchanged


def test_japanese_labels_draw_without_glyph_warnings():
    env = load_environment("default:11")
    fig, ax = plt.subplots()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        draw_learned(
            ax,
            env,
            np.zeros(env.n_candidates, dtype=int),
            np.array([[0.0, 0.0]]),
            np.eye(2)[None],
            np.array([0]),
            labels={0: "寝室\n玄関 廊下"},
        )
        fig.savefig(io.BytesIO(), format="png")
    plt.close(fig)


def test_first_visits_counts_only_the_first_visit():
    assert first_visits([2, 0, 2, 3], 5).tolist() == [2, 0, 1, 4, 0]
    assert first_visits([], 2).tolist() == [0, 0]


def test_exploration_order_marks_each_visited_candidate_once_by_its_first_step():
    env = load_environment("default:11")
    order = [3, 1, 3, 0]
    fig, ax = plt.subplots()
    path = env.candidates[[3, 1, 3, 0]]
    draw_order(ax, env, order, path, numbered=2)
    unseen, seen = ax.collections[-2], ax.collections[-1]
    assert len(unseen.get_offsets()) == env.n_candidates - 3
    assert sorted(seen.get_array().tolist()) == [1, 2, 4]
    assert [t.get_text() for t in ax.texts] == ["2", "1"]  # candidates 1 and 3, steps <= 2
    fig.savefig(io.BytesIO(), format="png")
    plt.close(fig)
