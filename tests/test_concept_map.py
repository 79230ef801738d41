"""The concept-map file and its queries on small hand-made maps, against closed forms:
p(C | S), p(x | S) and its mode, p(S | x) and PMI, the file's round trip (YAML and JSON), its
schema, and the errors for bad files, unknown words and points off the map."""

from __future__ import annotations

import json
import math
from pathlib import Path

import jsonschema
import numpy as np
import pytest
import yaml
from scipy.stats import multivariate_normal

from spcoae_torch.concept_file import write_document
from spcoae_torch.concepts import ConceptMap, ConceptMapError, OffMapError, UnknownWordError
from spcoae_torch.envs import FREE, OCCUPIED, OccupancyMap

ROOT = Path(__file__).resolve().parents[1]
SCHEMA = json.loads((ROOT / "docs" / "concept_map.schema.json").read_text())

#: Two concepts: "kitchen" at (1, 1) and "bedroom" at (3, 1), on a 4 m x 2 m map.
PI = np.array([0.6, 0.4])
W = np.array([[0.9, 0.1], [0.2, 0.8]])  # [concept, word]: kitchen, bedroom
PHI = np.array([[0.75, 0.25], [0.1, 0.9]])  # [concept, position distribution]
MU = np.array([[1.0, 1.0], [3.0, 1.0]])
SIGMA = np.array([[[0.2, 0.05], [0.05, 0.1]], [[0.3, 0.0], [0.0, 0.2]]])


def occupancy() -> OccupancyMap:
    """40 x 20 cells of 0.1 m, free but for a wall x in [1.9, 2.1) with a door at the top."""
    grid = np.full((20, 40), FREE, dtype=np.int8)
    grid[5:, 19:21] = OCCUPIED
    return OccupancyMap(grid, 0.1, origin=[0.0, 0.0, 0.0])


def document() -> dict:
    vocabulary = ["kitchen", "bedroom"]
    marginal = PI @ W
    return {
        "format": "spcoae-concept-map",
        "version": 1,
        "source": {"run": None, "step": 7, "particle": "best", "particles": 1},
        "map": {
            "frame": "map",
            "resolution": 0.1,
            "origin": [0.0, 0.0, 0.0],
            "width": 40,
            "height": 20,
            "yaml": None,
            "start": [0.55, 0.55],
            "candidates": [[0.55, 0.55], [1.05, 1.05], [2.95, 0.95], [3.55, 1.55]],
        },
        "vocabulary": vocabulary,
        "concepts": [
            {
                "id": l,
                "weight": float(PI[l]),
                "words": [
                    {
                        "word": vocabulary[g],
                        "probability": float(W[l, g]),
                        "pmi": float(np.log(W[l, g] / marginal[g])),
                    }
                    for g in np.argsort(-W[l])
                ],
                "positions": [{"id": 10 + k, "weight": float(PHI[l, k])} for k in range(2)],
            }
            for l in range(2)
        ],
        "position_distributions": [
            {"id": 10 + k, "mean": MU[k].tolist(), "covariance": SIGMA[k].tolist()}
            for k in range(2)
        ],
    }


def density(x: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """p(x | S) by its definition, with scipy's Gaussians."""
    post = PI * np.prod(W**counts, axis=1)
    post /= post.sum()
    x = np.asarray(x).reshape(-1, 2)
    gauss = np.stack(
        [np.atleast_1d(multivariate_normal(MU[k], SIGMA[k]).pdf(x)) for k in range(2)], -1
    )
    return (post[:, None] * PHI * gauss[..., None, :]).sum((-1, -2))


@pytest.fixture
def cmap() -> ConceptMap:
    return ConceptMap(document(), occupancy=occupancy())


def test_the_hand_made_document_follows_the_schema():
    jsonschema.Draft202012Validator.check_schema(SCHEMA)
    jsonschema.validate(document(), SCHEMA)


def test_concept_posterior_and_density_are_the_closed_forms(cmap):
    words = ["bedroom", "bedroom", "kitchen"]  # a bag: counts 1 kitchen, 2 bedroom
    counts = np.array([1.0, 2.0])
    expected = PI * np.prod(W**counts, axis=1)
    assert np.allclose(np.exp(cmap.concept_log_posterior(words)), expected / expected.sum())
    points = np.random.default_rng(0).uniform([0, 0], [4, 2], size=(50, 2))
    assert np.allclose(np.exp(cmap.log_density(points, words)), density(points, counts))


def test_where_goes_to_the_mode_and_ranks_the_candidates(cmap):
    answer = cmap.where(["kitchen"], top=4)
    counts = np.array([1.0, 0.0])
    # the mode: no point of a fine grid around it is higher, and the gradient vanishes there
    g = np.stack(np.meshgrid(np.linspace(0, 4, 401), np.linspace(0, 2, 201)), -1).reshape(-1, 2)
    assert density(answer.mode[None], counts)[0] >= density(g, counts).max() - 1e-12
    eps = 1e-6
    grad = [
        (density((answer.mode + e)[None], counts) - density((answer.mode - e)[None], counts))
        / (2 * eps)
        for e in (np.array([eps, 0]), np.array([0, eps]))
    ]
    assert np.abs(grad).max() < 1e-5
    assert not answer.snapped and np.array_equal(answer.goal, answer.mode)
    assert answer.concept["id"] == 0 and answer.concept["words"] == ["kitchen"]
    cands = np.array(document()["map"]["candidates"])
    p = density(cands, counts) / density(cands, counts).sum()
    assert [c["index"] for c in answer.candidates] == list(np.argsort(-p))
    assert np.allclose([c["probability"] for c in answer.candidates], np.sort(p)[::-1])
    k = np.argmax(
        [
            PHI[:, j]
            @ np.exp(cmap.concept_log_posterior(["kitchen"]))
            * multivariate_normal(MU[j], SIGMA[j]).pdf(answer.goal)
            for j in range(2)
        ]
    )
    assert answer.position_distribution["id"] == 10 + k


def test_a_mode_in_a_wall_is_snapped_to_the_nearest_free_cell():
    doc = document()
    doc["position_distributions"][1]["mean"] = [2.0, 0.5]  # inside the wall
    doc["concepts"][1]["positions"] = [{"id": 10, "weight": 0.0}, {"id": 11, "weight": 1.0}]
    answer = ConceptMap(doc, occupancy=occupancy()).where(["bedroom", "bedroom", "bedroom"])
    assert answer.snapped
    assert occupancy().is_free(answer.goal[None])[0]
    grid = occupancy()
    rows, cols = np.nonzero(grid.free)
    nearest = np.linalg.norm(grid.cell_to_world(rows, cols) - answer.mode, axis=1).min()
    assert math.isclose(np.linalg.norm(answer.goal - answer.mode), nearest, rel_tol=1e-9)


def test_what_is_p_of_s_given_x_with_its_pmi(cmap):
    x = np.array([2.6, 1.2])
    gauss = np.array([multivariate_normal(MU[k], SIGMA[k]).pdf(x) for k in range(2)])
    p_c = PI * (PHI @ gauss)
    p_c /= p_c.sum()
    p_s = p_c @ W
    p_k = (PI @ PHI) * gauss
    p_k /= p_k.sum()
    answer = cmap.what(x)
    assert [w["word"] for w in answer.words] == ["bedroom", "kitchen"]
    by_word = {w["word"]: w for w in answer.words}
    for g, word in enumerate(["kitchen", "bedroom"]):
        assert math.isclose(by_word[word]["probability"], p_s[g], rel_tol=1e-12)
        assert math.isclose(by_word[word]["pmi"], np.log(p_s[g] / (PI @ W)[g]), rel_tol=1e-12)
    assert answer.concept == {"id": 1, "probability": p_c[1], "words": ["bedroom"]}
    assert answer.position_distribution["id"] == 11
    assert math.isclose(answer.position_distribution["probability"], p_k[1], rel_tol=1e-12)
    assert answer.free is True


@pytest.mark.parametrize("suffix", [".yaml", ".json"])
def test_the_file_loads_back_to_the_same_answers(cmap, tmp_path, suffix):
    path = cmap.save(tmp_path / f"concepts{suffix}")
    back = ConceptMap.load(path, occupancy=occupancy())
    assert back.to_dict() == cmap.to_dict() == document()
    assert back.where(["kitchen"]).to_dict() == cmap.where(["kitchen"]).to_dict()
    assert back.what((1.0, 1.5)).to_dict() == cmap.what((1.0, 1.5)).to_dict()
    jsonschema.validate(yaml.safe_load(path.read_text()), SCHEMA)


def test_an_unknown_word_names_the_closest_known_ones(cmap):
    with pytest.raises(UnknownWordError) as caught:
        cmap.where(["kichen"])
    assert caught.value.closest == ["kitchen"]
    assert str(caught.value) == (
        "the word 'kichen' was never heard in this run; closest known words: kitchen"
    )
    with pytest.raises(UnknownWordError, match="known words: kitchen, bedroom"):
        cmap.where(["zzz"])
    with pytest.raises(ConceptMapError, match="at least one word"):
        cmap.where([])


@pytest.mark.parametrize(
    ("query", "message"),
    [
        (lambda c: c.where("kitchen"), "where takes a list of words, got the string 'kitchen'"),
        (lambda c: c.where([3]), r"where takes words \(strings\), got \[3\]"),
        (lambda c: c.where(["kitchen"], top=-3), "top must be an int >= 1, got -3"),
        (lambda c: c.where(["kitchen"], top=0), "top must be an int >= 1, got 0"),
        (lambda c: c.what((1.0, 1.0), top=-1), "top must be an int >= 1, got -1"),
        (lambda c: c.what((1.0, 1.0), top=True), "top must be an int >= 1, got True"),
        (lambda c: c.what("ab"), "a position is two finite numbers"),
        (lambda c: c.what((1.0, float("nan"))), "a position is two finite numbers"),
    ],
)
def test_bad_queries_are_refused_by_name(cmap, query, message):
    with pytest.raises(ConceptMapError, match=message):
        query(cmap)


@pytest.mark.parametrize("point", [(-0.1, 1.0), (4.0, 1.0), (1.0, 2.01), (1.0, -5.0)])
def test_a_point_off_the_map_is_refused(cmap, point):
    with pytest.raises(OffMapError, match=r"is off the map \(x in \[0, 4\], y in \[0, 2\] m\)"):
        cmap.what(point)


def test_another_map_than_the_one_learned_on_is_refused():
    other = OccupancyMap(np.zeros((20, 41), dtype=np.int8), 0.1)
    with pytest.raises(ConceptMapError, match="is not the map the concepts were learned on"):
        ConceptMap(document(), occupancy=other)


def _broken(change) -> dict:
    doc = document()
    change(doc)
    return doc


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda d: d.update(format="other"), r"\.format: must be 'spcoae-concept-map'"),
        (lambda d: d.update(version=2), r"\.version: must be 1"),
        (lambda d: d.pop("concepts"), r"no 'concepts'"),
        (lambda d: d["map"].update(resolution=0), r"map\.resolution: must be > 0"),
        (lambda d: d["concepts"][0].update(weight=0.7), r"concepts\[\*\]\.weight: must sum to 1"),
        (
            lambda d: d["concepts"][1]["words"][0].update(word="sofa"),
            r"concepts\[1\]\.words\[0\]\.word: 'sofa' is not in the vocabulary",
        ),
        (
            lambda d: d["concepts"][0]["positions"][0].update(id=99),
            r"concepts\[0\]\.positions\[0\]\.id: names no position distribution",
        ),
        (
            lambda d: d["position_distributions"][0].update(covariance=[[1, 2], [2, 1]]),
            r"position_distributions\[0\]\.covariance: must be positive definite",
        ),
        (
            lambda d: d["position_distributions"][0].update(mean=[1, "a"]),
            r"position_distributions\[0\]\.mean: must be a list of 2 finite numbers",
        ),
        (lambda d: d.update(vocabulary=["a", "a"]), r"vocabulary: repeats a word"),
    ],
)
def test_a_bad_document_names_the_field(change, message):
    with pytest.raises(ConceptMapError, match=message):
        ConceptMap(_broken(change))


def test_bad_files_are_one_clear_error(tmp_path):
    with pytest.raises(ConceptMapError, match="no such concept-map file"):
        ConceptMap.load(tmp_path / "missing.yaml")
    (tmp_path / "bad.yaml").write_text("format: [unclosed\n")
    with pytest.raises(ConceptMapError, match=r"bad\.yaml: not YAML"):
        ConceptMap.load(tmp_path / "bad.yaml")
    (tmp_path / "list.yaml").write_text("- 1\n")
    with pytest.raises(ConceptMapError, match="must be a mapping"):
        ConceptMap.load(tmp_path / "list.yaml")


def test_the_map_is_loaded_from_the_file_when_not_given(tmp_path):
    occupancy().save(tmp_path / "map.yaml")
    doc = document()
    doc["map"]["yaml"] = str(tmp_path / "map.yaml")
    path = write_document(tmp_path / "concepts.yaml", doc)
    loaded = ConceptMap.load(path)
    assert (
        loaded.where(["kitchen"]).to_dict()
        == ConceptMap(document(), occupancy=occupancy()).where(["kitchen"]).to_dict()
    )
    doc["map"]["yaml"] = None
    with pytest.raises(ConceptMapError, match="names no map YAML and no environment"):
        ConceptMap(doc).where(["kitchen"])
