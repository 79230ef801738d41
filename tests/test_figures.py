"""Pictures: Japanese words are drawn with a Japanese font when one is installed, else by their
English names, never as empty boxes with a warning per glyph."""

from __future__ import annotations

import io
import warnings

import matplotlib.pyplot as plt
import numpy as np

from spcoae_torch.envs import load_environment
from spcoae_torch.records.figures import cjk_font, draw_learned, printable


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
