"""Which places the learned model merges and which it splits: ``place_pairs.csv``.

An ARI says how far the learned partition is from the places, not where it differs. For the
final particles of a run, ``rate[p, q]`` is the weighted mean over particles of the fraction of
pairs of observations, one at place ``p`` and one at place ``q`` (two distinct ones when
``p = q``), that share their concept ``C`` (or their position distribution ``i``):

    rate[p, q] = Σ_r ω_r Σ_l n^r_pl n^r_ql / (n_p n_q),     p ≠ q,
    rate[p, p] = Σ_r ω_r Σ_l n^r_pl (n^r_pl − 1) / (n_p (n_p − 1)),

with ``n^r_pl`` the observations of place ``p`` that particle ``r`` assigns to ``l`` (the
contingency table of the places against the labels). Off the diagonal it is how often two
places are *merged* (0 is ideal); on it, how often a place is kept *together* (1 is ideal).
Pairs of places that share a word (the three bedrooms' 寝室 in the SIGVerse spoken words) are
marked, since the words alone cannot tell them apart. ``place_pairs_summary.csv`` averages per
method over homes and pairs: how often two places that share a word are merged, how often two
with different words are, and how often a place is kept together.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from spcoae_torch.experiments.homes import PAPERS_DENSITY, Density, Home, quiet_environment
from spcoae_torch.experiments.methods import Method
from spcoae_torch.experiments.results import RunResult, mean_std, select

#: Columns of ``place_pairs_summary.csv``: (kind of pair, which pairs).
SUMMARY_KINDS = ("merged_shared_word", "merged_other_words", "kept_together")
SUMMARY_COLUMNS = ["method", "label", "pairs_shared_word", "pairs_other_words"] + [
    f"{kind}_{key}" for kind in SUMMARY_KINDS for key in ("C", "i")
]
#: Columns of ``place_pairs.csv``.
PAIR_COLUMNS = [
    "home",
    "method",
    "label",
    "place_a",
    "place_b",
    "shared_word",
    "runs",
    "same_C_mean",
    "same_C_std",
    "same_i_mean",
    "same_i_std",
]


def same_label_rates(
    truth: np.ndarray, labels: np.ndarray, weights: np.ndarray, num_places: int
) -> np.ndarray:
    """``[P, P]`` rates of pairs sharing a label (module docstring).

    Args:
        truth: ``[N]`` the place of each observation.
        labels: ``[R, N]`` each particle's label of each observation.
        weights: ``[R]`` particle weights (normalised here).
        num_places: ``P``; a place without observations (or with one, on the diagonal) gets NaN.
    """
    truth = np.asarray(truth, dtype=np.int64)
    labels = np.asarray(labels, dtype=np.int64)
    w = np.asarray(weights, dtype=np.float64)
    w = w / w.sum()
    places = np.eye(num_places)[truth]  # [N, P]
    slots = np.eye(int(labels.max(initial=0)) + 1)[labels]  # [R, N, S]
    table = np.einsum("np,rns->rps", places, slots)  # n^r_pl
    pairs = np.einsum("rps,rqs->rpq", table, table)  # Σ_l n_pl n_ql
    size = places.sum(0)  # n_p
    pairs[:, np.arange(num_places), np.arange(num_places)] -= size  # distinct points only
    total = np.outer(size, size) - np.diag(size)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(total > 0, np.einsum("r,rpq->pq", w, pairs) / total, np.nan)


def final_rates(result: RunResult, env) -> dict[str, np.ndarray]:
    """``{"C": [P, P], "i": [P, P]}`` of the final particles of one run (rebuilt from its
    ``config.json`` and ``checkpoint.pt``)."""
    from spcoae_torch.exploration.session import restore_explorer

    explorer = restore_explorer(result.folder, env)
    state = explorer.filter.state
    truth = env.place_of[np.asarray(explorer.state.history, dtype=np.int64)]
    weights = state.normalized_weights().cpu().numpy()
    return {
        key: same_label_rates(truth, labels.cpu().numpy(), weights, env.n_places)
        for key, labels in (("C", state.concepts), ("i", state.positions))
    }


def shared_words(env) -> np.ndarray:
    """``[P, P]`` bool: the two places have a word in common (the diagonal is True)."""
    words = [{w for a in env.candidates_of(p) for w in env.words[a]} for p in range(env.n_places)]
    return np.array([[bool(a & b) for b in words] for a in words])


def place_pair_rows(
    results: Sequence[RunResult],
    methods: Sequence[Method],
    homes: Sequence[Home],
    mode: str,
    density: Density = PAPERS_DENSITY,
) -> list[dict]:
    """One row per home, method and pair of places ``p <= q``: mean and std over the runs."""
    rows = []
    for home in homes:
        env = quiet_environment(home.spec, mode, density)
        shared = shared_words(env)
        for method in methods:
            runs = select(results, home=home.name, group=method.folder)
            if not runs:
                continue
            with torch.no_grad():
                rates = [final_rates(run, env) for run in runs]
            for p in range(env.n_places):
                for q in range(p, env.n_places):
                    row = {
                        "home": home.name,
                        "method": method.name,
                        "label": method.label,
                        "place_a": env.place_names[p],
                        "place_b": env.place_names[q],
                        "shared_word": bool(shared[p, q]),
                        "runs": len(runs),
                    }
                    for key in ("C", "i"):
                        row[f"same_{key}_mean"], row[f"same_{key}_std"] = mean_std(
                            [r[key][p, q] for r in rates]
                        )
                    rows.append(row)
    return rows


def summary_rows(rows: Sequence[dict], methods: Sequence[Method]) -> list[dict]:
    """Per method, the mean of :func:`place_pair_rows`' rates over homes and pairs of each kind
    (:data:`SUMMARY_KINDS`; NaN where a kind has no pair with observations)."""
    out = []
    for method in methods:
        mine = [r for r in rows if r["method"] == method.name]
        kinds = {
            "merged_shared_word": [
                r for r in mine if r["shared_word"] and r["place_a"] != r["place_b"]
            ],
            "merged_other_words": [r for r in mine if not r["shared_word"]],
            "kept_together": [r for r in mine if r["place_a"] == r["place_b"]],
        }
        row = {
            "method": method.name,
            "label": method.label,
            "pairs_shared_word": len(kinds["merged_shared_word"]),
            "pairs_other_words": len(kinds["merged_other_words"]),
        }
        for kind, chosen in kinds.items():
            for key in ("C", "i"):
                values = [r[f"same_{key}_mean"] for r in chosen]
                row[f"{kind}_{key}"] = mean_std(values)[0]
        out.append(row)
    return out
