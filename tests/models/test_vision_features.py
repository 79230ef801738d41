"""``VisionFeatures`` beyond the generic component test: the 1000-class sparse path, fractional
features, the weight of an image, validation, the GoogLeNet file loader, and points without
features (the SIGVerse homes have features for their first 150 points only)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from reference import dirichlet_multinomial_log_evidence
from scipy.stats import dirichlet

import spcoae_torch.models.vision_features as vision_module
from spcoae_torch.engine import ParticleFilter
from spcoae_torch.engine.factory import paper_model
from spcoae_torch.engine.hyperparams import Hyperparameters
from spcoae_torch.envs.errors import DatasetError
from spcoae_torch.envs.features import load_googlenet_features
from spcoae_torch.models import VisionFeatures
from spcoae_torch.observation import Observation

F64 = torch.float64
CPU = torch.device("cpu")


def sparse_features(rng: np.random.Generator, n: int, E: int = 1000, nnz: int = 12) -> np.ndarray:
    """``[n, E]`` data-like features: a few classes, integer percentages."""
    out = np.zeros((n, E))
    for row in out:
        classes = rng.choice(E, size=nnz, replace=False)
        row[classes] = rng.integers(1, 40, size=nnz)
    return out


def learned_stats(component, features, slots, R=2, S=3):
    stats = component.init_stats(R, S, device=CPU, dtype=F64)
    for f, s in zip(features, slots, strict=True):
        x = component.encode(f, device=CPU, dtype=F64)
        stats = component.update(stats, x.unsqueeze(0), torch.tensor(s))
    return stats


# -- the predictive ------------------------------------------------------------------------------
def test_sparse_thousand_class_predictive_matches_the_closed_form():
    rng = np.random.default_rng(0)
    c = VisionFeatures()  # E = 1000, alpha = 0.1, total = 1
    seen = sparse_features(rng, 5)
    stats = learned_stats(c, seen, [[0, 1], [0, 1], [2, 1], [0, 0], [2, 2]])
    new = sparse_features(rng, 7, nnz=20)
    x = torch.stack([c.encode(f, device=CPU, dtype=F64) for f in new])  # [7, E]
    lp = c.log_predictive(stats, x.unsqueeze(-2))  # [7, R=2, S=3]
    assert lp.shape == (7, 2, 3)
    for n in range(7):
        for r in range(2):
            for s in range(3):
                t = stats["counts"][r, s].numpy()
                f = x[n].numpy()
                expected = dirichlet_multinomial_log_evidence(
                    t + f, 0.1
                ) - dirichlet_multinomial_log_evidence(t, 0.1)
                assert lp[n, r, s].item() == pytest.approx(expected, rel=1e-10, abs=1e-10)


def test_sparse_and_dense_paths_and_chunks_agree(monkeypatch):
    rng = np.random.default_rng(1)
    c = VisionFeatures(40, rng.uniform(0.05, 2.0, 40), total=None)
    stats = learned_stats(c, sparse_features(rng, 4, 40, 5), [[0, 1], [1, 1], [2, 0], [0, 2]])
    sparse = torch.tensor(sparse_features(rng, 6, 40, 3))  # 3 of 40 classes: gathered
    dense = torch.tensor(rng.uniform(0, 3, (6, 40)))  # every class: the dense sum
    both = torch.cat([sparse, dense])  # 40 of 40 in the worst row: dense for all
    lp_sparse = c.log_predictive(stats, sparse.unsqueeze(-2))
    lp_dense = c.log_predictive(stats, dense.unsqueeze(-2))
    lp_both = c.log_predictive(stats, both.unsqueeze(-2))
    torch.testing.assert_close(lp_both, torch.cat([lp_sparse, lp_dense]), rtol=1e-12, atol=1e-12)
    monkeypatch.setattr(vision_module, "CHUNK_ELEMENTS", 10)  # one row per chunk
    torch.testing.assert_close(c.log_predictive(stats, both.unsqueeze(-2)), lp_both)
    zeros = torch.zeros(3, 1, 40, dtype=F64)  # no class at all: p = 1
    assert torch.equal(c.log_predictive(stats, zeros), torch.zeros(3, 2, 3, dtype=F64))


def test_fractional_features_are_conjugate():
    # p(f2 | f1) = B(α + f1 + f2) / B(α + f1) also for probability vectors.
    c = VisionFeatures(5, 0.3, total=None)
    f1 = np.array([0.5, 0.25, 0.25, 0.0, 0.0])
    f2 = np.array([0.1, 0.0, 0.7, 0.2, 0.0])
    stats = learned_stats(c, [f1], [[0, 0]], R=2, S=1)
    lp = c.log_predictive(stats, torch.tensor(f2).reshape(1, 5))
    expected = dirichlet_multinomial_log_evidence(
        f1 + f2, 0.3
    ) - dirichlet_multinomial_log_evidence(f1, 0.3)
    np.testing.assert_allclose(lp.numpy(), expected, rtol=1e-12)


def test_entropy_is_the_dirichlet_entropy():
    c = VisionFeatures(6, [0.1, 0.2, 0.3, 1.0, 2.0, 0.5], total=None)
    stats = learned_stats(c, [[1, 0, 2, 0, 0, 3], [0, 0, 1, 1, 0, 0]], [[0, 1], [0, 0]])
    entropy = c.entropy(stats)
    assert entropy.shape == (2, 3)
    for r in range(2):
        for s in range(3):
            a = stats["counts"][r, s].numpy() + c.alpha.numpy()
            assert entropy[r, s].item() == pytest.approx(dirichlet(a).entropy(), rel=1e-10)


# -- the weight of an image ----------------------------------------------------------------------
def test_encode_rescales_to_the_total_and_keeps_zero_images_zero():
    raw = np.zeros(1000)
    raw[[3, 7, 500]] = [60, 15, 5]
    for total in (1.0, 2.5):
        x = VisionFeatures(total=total).encode(raw, device=CPU, dtype=F64)
        assert float(x.sum()) == pytest.approx(total)
        np.testing.assert_allclose(x.numpy(), raw * total / 80)
    kept = VisionFeatures(total=None).encode(raw, device=CPU, dtype=F64)
    np.testing.assert_array_equal(kept.numpy(), raw)
    zero = VisionFeatures().encode(np.zeros(1000), device=CPU, dtype=F64)
    assert float(zero.abs().sum()) == 0.0


def test_default_weight_keeps_an_image_comparable_to_a_word():
    # After 15 similar images in concept 0, a new such image favours concept 0 over an empty
    # one by a few nats (like a word); the raw counts (x 100) would give hundreds.
    rng = np.random.default_rng(3)
    base = sparse_features(rng, 1, nnz=8)[0]
    images = [np.where(base > 0, base + rng.integers(0, 5, 1000), 0) for _ in range(16)]
    gaps = {}
    for total in (1.0, None):
        c = VisionFeatures(total=total)
        stats = learned_stats(c, images[:15], [[0]] * 15, R=1, S=2)
        x = c.encode(images[15], device=CPU, dtype=F64)
        lp = c.log_predictive(stats, x.unsqueeze(0))[0]
        gaps[total] = float(lp[0] - lp[1])
    assert 1.0 < gaps[1.0] < 10.0
    assert gaps[None] > 100.0


# -- pseudo-observations -------------------------------------------------------------------------
def test_pseudo_images_have_the_total_and_are_reproducible():
    c = VisionFeatures(pseudo_draws=100)
    stats = learned_stats(c, sparse_features(np.random.default_rng(4), 3), [[0, 1]] * 3)
    slot = torch.tensor([[0, 1], [2, 0], [1, 1]])  # [B=3, R=2]
    draws = c.sample(stats, slot, torch.Generator().manual_seed(5))
    again = c.sample(stats, slot, torch.Generator().manual_seed(5))
    assert draws.shape == (3, 2, 1000)
    assert torch.equal(draws, again)
    assert (draws >= 0).all()
    torch.testing.assert_close(draws.sum(-1), torch.ones(3, 2, dtype=F64))
    assert torch.equal(draws * 100, (draws * 100).round())  # 1 % steps, like the data
    raw = VisionFeatures(total=None, pseudo_draws=30).sample(
        stats, slot, torch.Generator().manual_seed(5)
    )
    assert torch.equal(raw.sum(-1), torch.full((3, 2), 30.0, dtype=F64))


@pytest.mark.parametrize("alpha", [0.7, [0.3, 1.0, 2.0]])
def test_pseudo_images_follow_the_dirichlet_multinomial(alpha):
    # The Polya urn against the closed form: the frequency of each count vector x (three
    # draws, three classes) is multinomial(x) * p(x), with p the component's predictive.
    c = VisionFeatures(3, alpha, total=None, pseudo_draws=3)
    stats = learned_stats(c, [[1, 0, 2], [0.5, 0, 0]], [[0, 1], [0, 0]], R=2, S=2)
    slot = torch.tensor([0, 1]).expand(20000, 2)  # particle 0: slot 0, particle 1: slot 1
    draws = c.sample(stats, slot, torch.Generator().manual_seed(6))  # [20000, 2, 3]
    outcomes = torch.tensor([[i, j, 3 - i - j] for i in range(4) for j in range(4 - i)], dtype=F64)
    lp = c.log_predictive(stats, outcomes.unsqueeze(-2))  # [10, 2, 2]
    log_coefficient = torch.lgamma(torch.tensor(4.0)) - torch.lgamma(outcomes + 1).sum(-1)
    for r, s in ((0, 0), (1, 1)):
        frequency = (draws[:, r].unsqueeze(1) == outcomes).all(-1).double().mean(0)
        expected = torch.exp(lp[:, r, s] + log_coefficient)
        assert float(expected.sum()) == pytest.approx(1.0)
        np.testing.assert_allclose(frequency.numpy(), expected.numpy(), atol=0.012)


def test_pseudo_images_draw_from_their_own_slot():
    # With a negligible prior every class drawn is one its slot has seen (the CDF offsets).
    c = VisionFeatures(50, 1e-9, total=None, pseudo_draws=20)
    seen = {(0, 0): [3, 4], (0, 2): [10], (1, 1): [4, 40, 41], (1, 2): [49]}
    stats = c.init_stats(2, 3, device=CPU, dtype=F64)
    for (r, s), classes in seen.items():
        stats["counts"][r, s, classes] = torch.tensor([0.5, 2.0, 1.0][: len(classes)], dtype=F64)
    slot = torch.tensor([[0, 1], [2, 2]]).repeat(50, 1)  # [100, 2]
    draws = c.sample(stats, slot, torch.Generator().manual_seed(7))
    for b in range(slot.shape[0]):
        for r in range(2):
            drawn = set(torch.nonzero(draws[b, r]).flatten().tolist())
            assert drawn <= set(seen[(r, int(slot[b, r]))])


def test_float32_sampling_and_predictive():
    c = VisionFeatures()
    stats = c.init_stats(4, 3, device=CPU, dtype=torch.float32)
    draws = c.sample(stats, torch.zeros(5, 4, dtype=torch.long), torch.Generator().manual_seed(0))
    assert draws.dtype == torch.float32 and torch.isfinite(draws).all()
    lp = c.log_predictive(stats, draws)
    assert lp.shape == (5, 4, 3) and torch.isfinite(lp).all()


# -- validation ----------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("value", "message"),
    [
        (np.zeros(999), "1000 values"),
        (np.zeros((2, 1000)), "1000 values"),
        ([float("nan")] + [0.0] * 999, "finite"),
        ([0.0] * 10 + [-1.0] + [0.0] * 989, "class 10"),
        (["a"] * 1000, "numeric"),
        (None, "1000 values"),
    ],
)
def test_bad_values_are_refused_by_name(value, message):
    with pytest.raises(ValueError, match=message) as info:
        VisionFeatures().validate(value)
    assert str(info.value).startswith("vision:")


@pytest.mark.parametrize(
    "kwargs",
    [
        {"num_classes": 0},
        {"alpha": 0.0},
        {"alpha": [0.1, 0.2]},
        {"total": -1.0},
        {"pseudo_draws": 0},
        {"attach": "x"},
    ],
)
def test_bad_options_are_refused(kwargs):
    with pytest.raises(ValueError):
        VisionFeatures(**kwargs)


def test_a_model_refuses_a_bad_image_and_learns_nothing():
    pf = ParticleFilter(paper_model(extra=[VisionFeatures()]), 20, seed=0)
    with pytest.raises(ValueError, match="vision"):
        pf.update(Observation(position=[0.0, 0.0], words=["a"], vision=np.zeros(10)))
    assert pf.num_observations == 0


# -- the GoogLeNet files -------------------------------------------------------------------------
def write_csv(tmp_path, lines, name="7.csv"):
    path = tmp_path / name
    path.write_text("".join(f"{line}\n" for line in lines), encoding="utf-8")
    return path


def test_loader_reads_one_value_per_line_and_the_component_takes_the_path(tmp_path):
    lines = ["0"] * 1000
    lines[2], lines[999] = "91", "4.5"
    path = write_csv(tmp_path, lines)
    values = load_googlenet_features(path)
    assert values.shape == (1000,) and values.dtype == np.float64
    assert values[2] == 91 and values[999] == 4.5 and values.sum() == 95.5
    c = VisionFeatures()
    c.validate(path)
    c.validate(str(path))
    from_path = c.encode(path, device=CPU, dtype=F64)
    torch.testing.assert_close(from_path, c.encode(values, device=CPU, dtype=F64))


@pytest.mark.parametrize(
    ("lines", "message"),
    [
        (["0"] * 999, "expected 1000 lines .* found 999"),
        (["0"] * 1001, "expected 1000 lines .* found 1001"),
        ([], "found 0"),
        (["0"] * 5 + ["x"] + ["0"] * 994, "line 6: expected one number, got 'x'"),
        (["0"] * 5 + ["1,2"] + ["0"] * 994, "line 6: expected one number"),
        (["0"] * 9 + ["-3"] + ["0"] * 990, "line 10: .* >= 0, got '-3'"),
        (["nan"] + ["0"] * 999, "line 1: .* finite"),
    ],
)
def test_loader_refuses_a_malformed_file_naming_it(tmp_path, lines, message):
    path = write_csv(tmp_path, lines)
    with pytest.raises(DatasetError, match=message) as info:
        load_googlenet_features(path)
    assert str(path) in str(info.value)
    with pytest.raises(DatasetError, match=f"vision: .*{message}"):
        VisionFeatures().validate(path)  # the same error through an observation


def test_loader_refuses_a_missing_file(tmp_path):
    with pytest.raises(DatasetError, match="no such image-feature file"):
        load_googlenet_features(tmp_path / "150.csv")


# -- points without features ---------------------------------------------------------------------
def test_an_observation_without_features_leaves_vision_untouched():
    model = paper_model(Hyperparameters(L=3, K=3), extra=[VisionFeatures(8, total=None)])
    pf = ParticleFilter(model, 50, seed=0)
    image = np.array([5, 0, 0, 1, 0, 0, 0, 0], dtype=float)
    pf.update(Observation(position=[0.0, 0.0], words=["a"], vision=image))
    pf.update(Observation(position=[0.1, 0.0], words=["a"]))  # no image here
    pf.update(Observation(position=[3.0, 3.0], words=["b"], vision=image))
    counts = pf.state.stats["vision"]["counts"]  # [R, L, 8]
    torch.testing.assert_close(counts.sum(1), torch.tensor(2 * image).expand(50, 8))
    assert int(pf.state.n_ci.sum(-1).sum(-1)[0]) == 3


@pytest.fixture(scope="module")
def home_01(sigverse_dir):
    from spcoae_torch.envs import load_sigverse

    return load_sigverse(sigverse_dir / "3LDK_01", mode="teaching")


def test_sigverse_features_load_with_their_shape(home_01):
    paths = home_01.extras["features_path"]
    first = [p for p in paths if p is not None]
    assert len(first) == 150 and all(p is None for p in paths[150:])
    for p in first[::15]:
        values = load_googlenet_features(p)
        assert values.shape == (1000,) and 0 < values.sum() <= 100
        assert np.array_equal(values, values.round())


def test_sigverse_teaching_points_beyond_150_have_no_vision(home_01):
    # The teacher adds the extra under its own name, so the component takes that name.
    teacher = home_01.teacher(include=("features_path",))
    model = paper_model(extra=[VisionFeatures(name="features_path")])
    pf = ParticleFilter(model, 30, seed=0)
    for a in (0, 1, 155, 160):
        observation = teacher.answer(a)
        assert ("features_path" in observation) == (a < 150)
        pf.update(observation)
    mass = pf.state.stats["features_path"]["counts"].sum((-1, -2))  # [R]
    torch.testing.assert_close(mass, torch.full((30,), 2.0, dtype=F64))  # two images, 1 each
