"""Environments and the teacher."""

from __future__ import annotations

import numpy as np
import pytest

from spcoae_torch.envs import (
    FREE,
    EnvError,
    Environment,
    EnvironmentWarning,
    OccupancyMap,
    Teacher,
    unique_names,
)
from spcoae_torch.observation import Observation


def open_map() -> OccupancyMap:
    return OccupancyMap(np.full((10, 10), FREE, dtype=np.int8), resolution=0.5)


def make(place_of, names, words=None, **kw) -> Environment:
    occupancy = open_map()
    n = len(place_of)
    xy = occupancy.cell_to_world(np.arange(n), np.arange(n))
    words = words if words is not None else [["w"] for _ in place_of]
    return Environment("t", occupancy, xy, np.array(place_of), names, words, **kw)


def test_teacher_answers_with_position_and_words():
    env = make(
        [0, 1, 1],
        ["kitchen", "bedroom"],
        words=[["kitchen"], ["bedroom"], ["bedroom"]],
        extras={"features_path": ["a", None, "c"]},
    )
    teacher = env.teacher()
    assert isinstance(teacher, Teacher)
    answer = teacher.answer(1)
    assert isinstance(answer, Observation)
    assert set(answer) == {"position", "words"}
    np.testing.assert_allclose(answer["position"], env.candidates[1])
    assert answer["words"] == ["bedroom"]
    answer["words"].append("changed")  # the answer is a copy
    assert teacher.answer(1)["words"] == ["bedroom"]
    with_features = env.teacher(include=["features_path"])
    assert with_features.answer(0)["features_path"] == "a"
    assert "features_path" not in with_features.answer(1)  # None: not observed
    with pytest.raises(EnvError, match="out of range"):
        teacher.answer(3)
    with pytest.raises(EnvError, match="no per-candidate images"):
        env.teacher(include=["images"])
    renamed = env.teacher(include={"vision": "features_path"})  # observation key: entry
    assert renamed.answer(2)["vision"] == "c" and "features_path" not in renamed.answer(2)
    with pytest.raises(EnvError, match="no per-candidate images"):
        env.teacher(include={"vision": "images"})
    with pytest.raises(EnvError, match="cannot be named words"):
        env.teacher(include={"words": "features_path"})


def test_many_words_per_candidate_are_kept():
    env = make([0, 0], ["entrance"], words=[["玄関", "廊下"], ["玄関"]])
    assert env.teacher().answer(0)["words"] == ["玄関", "廊下"]


def test_places_with_no_candidate_are_reported_and_renumbered():
    with pytest.warns(EnvironmentWarning, match="no candidate left out: bath"):
        env = make([0, 2, 2], ["hall", "bath", "toilet"])
    assert env.place_names == ["hall", "toilet"]
    np.testing.assert_array_equal(env.place_of, [0, 1, 1])
    assert env.info["places_without_candidates"] == ["bath"]
    assert "places with no candidate: bath" in env.summary()
    np.testing.assert_array_equal(env.candidates_of("toilet"), [1, 2])


def test_shapes_are_checked():
    with pytest.raises(EnvError, match="no candidate"):
        make([], ["a"])
    with pytest.raises(EnvError, match="place indices"):
        make([0, 1], ["a"])
    with pytest.raises(EnvError, match="repeat"):
        make([0], ["a", "a"])
    with pytest.raises(EnvError, match="word lists"):
        make([0, 0], ["a"], words=[["a"]])
    with pytest.raises(EnvError, match="extras"):
        make([0, 0], ["a"], extras={"f": [1]})


def test_array_types_and_summary():
    env = make([0, 1], ["a", "b"])
    assert env.candidates.dtype == np.float64 and env.candidates.shape == (2, 2)
    assert env.place_of.dtype == np.int64
    assert env.start.shape == (2,)
    assert env.n_candidates == 2 and env.n_places == 2
    assert "2 candidates, 2 places" in env.summary()


def test_unique_names():
    assert unique_names(["bedroom", "kitchen", "bedroom", "bedroom"]) == [
        "bedroom_A",
        "kitchen",
        "bedroom_B",
        "bedroom_C",
    ]
    assert unique_names(["a", "b"]) == ["a", "b"]
