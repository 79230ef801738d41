"""What a run has learned, as a concept-map document (``docs/concept_map.md``).

:func:`concept_document` turns the particles of an explorer into the plain data of a
concept-map file, which :class:`spcoae_torch.concepts.ConceptMap` reads and queries without
the particles; :func:`write_run_concepts` writes a run's (every run does, as ``concepts.yaml``, at
its end). The parameters are the posterior means of Θ per particle (Appendix A.4):

    π_l = (t_l + α/L) / (t + α),  φ_lk = (t_lk + γ/K) / (t_l + γ),
    W_ls = (t_ls + β) / (t_l + G β),  μ_k = m_k,  Σ_k = V_k / (ν_k − D − 1),

with, per concept, the PMI of each word PMI(s; C = l) = log W_ls − log p(s), p(s) = Σ_l π_l
W_ls, and per position distribution its words of positive PMI(s; i = k) = log p(s | i = k) −
log p(s), p(s | i = k) = Σ_l p(C = l | i = k) W_ls, p(C = l | i = k) ∝ π_l φ_lk (the paper's
Fig. 10 labels).

``particle="best"`` takes the particle whose Θ has the largest posterior mass: the summed
weight of its copies (:func:`heaviest_particle`); ``"weighted"`` every distinct particle
(copies made by resampling merged), its concepts' weights multiplied by the particle's summed
normalised weight w_r, so that the file's p(x | S) is the particles' mixture
Σ_r p(r | S) p_r(x | S), p(r | S) ∝ w_r p_r(S).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch

from spcoae_torch.concept_file import FORMAT, VERSION, write_document
from spcoae_torch.exploration.config import RunConfig
from spcoae_torch.exploration.explorer import Explorer
from spcoae_torch.language.pmi import pmi_table
from spcoae_torch.models.bag_of_words import BagOfWords

#: The file every run writes at its end.
CONCEPTS = "concepts.yaml"
#: The ``--particle`` choices.
PARTICLES = ("best", "weighted")
#: Words of positive PMI listed per position distribution.
NAMES = 5


def concept_document(
    explorer: Explorer,
    particle: str = "best",
    *,
    env: Mapping[str, Any] | None = None,
    source: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """The concept-map document of ``explorer``'s particles (see the module).

    Args:
        particle: ``best`` or ``weighted``.
        env: how to load the environment again (``name``, ``mode``, ``spacing``,
            ``clearance``, ``data_root``: a run configuration's ``env`` section); default:
            the environment's name.
        source: where it comes from (e.g. ``{"run": path}``), recorded with the step.

    Raises:
        ValueError: an unknown ``particle``.
    """
    if particle not in PARTICLES:
        raise ValueError(f"particle must be one of {', '.join(PARTICLES)}, got {particle!r}")
    pf = explorer.filter
    means = {k: v.detach().double().cpu() for k, v in pf.posterior_means().items()}
    n_ci = pf.state.n_ci.detach().double().cpu()
    bag = _words_component(pf.model)
    vocabulary = list(bag.words) if bag is not None else []
    R, L, K = n_ci.shape
    W = means[f"{bag.name}.W"] if bag is not None else torch.ones(R, L, 0, dtype=torch.float64)
    mu, sigma = means[f"{explorer.given}.mu"], means[f"{explorer.given}.Sigma"]
    chosen, weights = distinct_particles(means, pf.weights().detach().double().cpu())
    if particle == "best":
        chosen, weights = chosen[:1], [1.0]
    concepts: list[dict[str, Any]] = []
    positions: list[dict[str, Any]] = []
    for r, w in zip(chosen, weights, strict=True):
        c, p = _particle(
            r,
            w,
            n_ci[r],
            means["pi"][r],
            means["phi"][r],
            W[r],
            mu[r],
            sigma[r],
            vocabulary,
            offsets=(len(concepts), len(positions)) if particle == "weighted" else None,
        )
        concepts.extend(c)
        positions.extend(p)
    _add_pmi(concepts)
    occupancy = explorer.env.map
    where = dict(env) if env is not None else {"name": explorer.env.name}
    return {
        "format": FORMAT,
        "version": VERSION,
        "source": {
            **(dict(source) if source else {}),
            "step": explorer.state.steps,
            "particle": particle,
            "particles": len(chosen),
        },
        "map": {
            "frame": "map",
            "resolution": float(occupancy.resolution),
            "origin": [_nm(v) for v in occupancy.origin],
            "width": int(occupancy.shape[1]),
            "height": int(occupancy.shape[0]),
            "yaml": str(occupancy.source) if occupancy.source is not None else None,
            "environment": where,
            "start": [_nm(v) for v in explorer.env.start],
            "candidates": [[_nm(x), _nm(y)] for x, y in explorer.env.candidates],
        },
        "vocabulary": vocabulary,
        "concepts": concepts,
        "position_distributions": positions,
    }


def run_document(
    explorer: Explorer, config: RunConfig, run: str | Path, particle: str = "best"
) -> dict[str, Any]:
    """:func:`concept_document` of the run kept in the folder ``run`` (its configuration
    ``config``): the environment as the run loads it, the run's folder and seed as source."""
    return concept_document(
        explorer,
        particle,
        env=config.to_dict()["env"],
        source={"run": str(Path(run).resolve()), "seed": config.seed},
    )


def write_run_concepts(run: str | Path, explorer: Explorer, config: RunConfig) -> Path:
    """Write the best particle's concept map of a run to ``run/concepts.yaml``."""
    return write_document(Path(run) / CONCEPTS, run_document(explorer, config, run))


def _nm(value: float) -> float:
    """A map coordinate in metres rounded to the nanometre (``-6.85``, not the
    ``-6.8500000000000005`` of the arithmetic that placed it)."""
    return round(float(value), 9)


def _words_component(model: Any) -> BagOfWords | None:
    """The model's bag-of-words component (the first), or None."""
    return next((c for c in model.components if isinstance(c, BagOfWords)), None)


def heaviest_particle(pf: Any) -> int:
    """The best particle of a filter: the one whose Θ has the largest posterior mass, the
    summed weight of its copies (the first of them). After resampling every weight is 1/R,
    and the particle of largest weight (:meth:`ParticleFilter.best_particle`) would be
    particle 0, whichever it is; copies made by resampling are what the weights became."""
    means = {k: v.detach().double().cpu() for k, v in pf.posterior_means().items()}
    return distinct_particles(means, pf.weights().detach().double().cpu())[0][0]


def distinct_particles(
    means: Mapping[str, torch.Tensor], weights: torch.Tensor
) -> tuple[list[int], list[float]]:
    """The particles with distinct Θ (``means``: the posterior means, ``[R, ...]`` each; the
    first particle of each group of copies) and the summed ``weights`` ``[R]`` of each group,
    heaviest first (ties: the group of the lowest particle first)."""
    R = weights.shape[0]
    flat = torch.cat([v.reshape(R, -1) for _, v in sorted(means.items())], dim=1)
    _, group = torch.unique(flat, dim=0, return_inverse=True)
    total = torch.zeros(int(group.max()) + 1, dtype=torch.float64).index_add_(0, group, weights)
    first = {}
    for r, g in enumerate(group.tolist()):
        first.setdefault(g, r)
    order = sorted(first, key=lambda g: (-float(total[g]), first[g]))
    return [first[g] for g in order], [float(total[g]) for g in order]


def _particle(
    r: int,
    w: float,
    n_ci: torch.Tensor,
    pi: torch.Tensor,
    phi: torch.Tensor,
    W: torch.Tensor,
    mu: torch.Tensor,
    sigma: torch.Tensor,
    vocabulary: list[str],
    offsets: tuple[int, int] | None,
) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """The concepts and position distributions of particle ``r`` (weight ``w``): those in
    use, and one merged entry for the unobserved ones of each kind (identical posteriors).
    Ids are the particle's own indices (``offsets=None``) or running numbers."""
    L, K = n_ci.shape
    t_l, t_k = n_ci.sum(1), n_ci.sum(0)
    used_l = [l for l in range(L) if t_l[l] > 0]
    free_l = [l for l in range(L) if t_l[l] == 0]
    used_k = [k for k in range(K) if t_k[k] > 0]
    free_k = [k for k in range(K) if t_k[k] == 0]
    slots = [[k] for k in used_k] + ([free_k] if free_k else [])
    groups = [[l] for l in used_l] + ([free_l] if free_l else [])
    if offsets is None:
        c_ids, k_ids = [g[0] for g in groups], [s[0] for s in slots]
    else:
        c_ids = list(range(offsets[0], offsets[0] + len(groups)))
        k_ids = list(range(offsets[1], offsets[1] + len(slots)))
    concept_id = {l: c_ids[j] for j, group in enumerate(groups) for l in group}
    pmi = pmi_table(pi, phi, W) if vocabulary else None  # [K, G]
    joint = pi[:, None] * phi  # p(C = l, i = k) [L, K]
    positions = []
    for j, slot in enumerate(slots):
        k = slot[0]
        entry: dict[str, Any] = {"id": k_ids[j], "particle": r, "indices": slot}
        entry["observations"] = int(t_k[k])
        entry["mean"] = [float(v) for v in mu[k]]
        s = sigma[k]
        entry["covariance"] = [[float(s[0, 0]), float(s[0, 1])], [float(s[0, 1]), float(s[1, 1])]]
        # the concept most of its observations went to (none for the unobserved ones)
        entry["concept"] = concept_id[int(n_ci[:, k].argmax())] if t_k[k] > 0 else None
        names = []
        if pmi is not None:
            values, order = torch.sort(pmi[k], descending=True)
            p_s = (joint[:, k] / joint[:, k].sum()) @ W  # p(s | i = k) [G]
            names = [
                {"word": vocabulary[g], "probability": float(p_s[g]), "pmi": float(v)}
                for v, g in zip(values[:NAMES].tolist(), order[:NAMES].tolist(), strict=True)
                if v > 0
            ]
        entry["words"] = names
        positions.append(entry)
    concepts = []
    for j, group in enumerate(groups):
        l = group[0]
        weight = float(pi[group].sum()) * w
        probabilities = W[l]
        order = torch.argsort(probabilities, descending=True, stable=True).tolist()
        links = []
        for i, slot in enumerate(slots):
            links.append({"id": k_ids[i], "weight": float(phi[l, slot].sum())})
        concepts.append(
            {
                "id": c_ids[j],
                "particle": r,
                "indices": group,
                "observations": int(t_l[l]),
                "weight": weight,
                "words": [
                    {"word": vocabulary[g], "probability": float(probabilities[g])} for g in order
                ],
                "positions": links,
            }
        )
    return concepts, positions


def _add_pmi(concepts: list[dict[str, Any]]) -> None:
    """Each concept's words get PMI(s; C = l) = log W_ls − log p(s), p(s) = Σ_l π_l W_ls
    over every concept of the document."""
    marginal: dict[str, float] = {}
    for c in concepts:
        for w in c["words"]:
            marginal[w["word"]] = marginal.get(w["word"], 0.0) + c["weight"] * w["probability"]
    for c in concepts:
        for w in c["words"]:
            w["pmi"] = float(np.log(w["probability"]) - np.log(marginal[w["word"]]))
