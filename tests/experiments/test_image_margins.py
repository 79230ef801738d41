"""Leave-one-out image predictives: the slots are the ones the docstring names."""

from __future__ import annotations

import numpy as np
import torch

from spcoae_torch.experiments.image_margins import image_margins
from spcoae_torch.models import VisionFeatures

F64 = torch.float64


def images_of(rng, classes, count, E=12):
    out = torch.zeros(count, E, dtype=F64)
    for row in out:
        row[rng.choice(classes, size=2, replace=False)] = torch.tensor([0.7, 0.3], dtype=F64)
    return out


def test_margins_are_the_predictives_of_the_named_slots():
    rng = np.random.default_rng(0)
    component = VisionFeatures(12, 0.1)
    images = torch.cat([images_of(rng, [0, 1, 2], 4), images_of(rng, [5, 6, 7], 3)])
    place_of = [0] * 4 + [1] * 3
    got = image_margins(images, place_of, component)

    def lp(counts, x):
        return float(component.log_predictive({"counts": counts.view(1, 1, -1)}, x.view(1, -1)))

    n = 1  # an image of place 0
    assert got["new"][n] == lp(torch.zeros(12, dtype=F64), images[n])
    assert got["own"][n] == lp(images[[0, 2, 3]].sum(0), images[n])
    assert got["best_other"][n] == lp(images[4:].sum(0), images[n])
    assert got["pooled"][n] == lp(images[[0, 2, 3, 4, 5, 6]].sum(0), images[n])


def test_distinct_places_are_identified_and_alike_ones_pooled():
    rng = np.random.default_rng(1)
    component = VisionFeatures(12, 0.1)
    distinct = torch.cat([images_of(rng, [0, 1, 2], 5), images_of(rng, [5, 6, 7], 5)])
    place_of = [0] * 5 + [1] * 5
    m = image_margins(distinct, place_of, component)
    assert (m["own"] > m["best_other"]).all() and (m["own"] > m["pooled"]).all()
    alike = torch.cat([images_of(rng, [0, 1, 2], 5), images_of(rng, [0, 1, 2], 5)])
    m = image_margins(alike, place_of, component)
    assert (m["pooled"] > m["own"]).all()  # more images of the same kind: a better slot
