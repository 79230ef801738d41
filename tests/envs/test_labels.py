"""ROS maps with labels files: the places of any map."""

from __future__ import annotations

import numpy as np
import pytest

from spcoae_torch.envs import (
    LabelsError,
    OccupancyMap,
    generate_home,
    load_environment,
    load_labels,
    load_ros_environment,
)
from spcoae_torch.envs.rosmap import UNLABELLED


@pytest.fixture
def two_rooms(write_map, room_pixels):
    """Two 2 m rooms side by side (0.1 m cells), joined by a door in the wall at column 20."""
    pixels = room_pixels(20, 41)
    pixels[:, 20] = 0
    pixels[8:12, 20] = 254  # the door
    return write_map(pixels, name="two")


def write(path, text):
    path.write_text(text, encoding="utf-8")
    return path


def test_a_generated_home_saved_and_loaded_again_is_the_same(tmp_path):
    home = generate_home(2)
    yaml_path, labels_path = home.save(tmp_path / "home.yaml")
    assert labels_path.name == "home.labels.yaml"
    direct = home.environment()
    loaded = load_environment(str(yaml_path))  # finds home.labels.yaml beside the map
    np.testing.assert_array_equal(loaded.map.grid, home.map.grid)
    np.testing.assert_allclose(loaded.candidates, direct.candidates)
    np.testing.assert_array_equal(loaded.place_of, direct.place_of)
    assert loaded.place_names == direct.place_names
    assert loaded.words == direct.words


def test_points_give_each_candidate_the_nearest_place_by_walking(tmp_path, two_rooms):
    labels = write(
        tmp_path / "two.labels.yaml",
        "map: two.yaml\nplaces:\n"
        "  - {name: west, words: [west, room], points: [[0.5, 1.0]]}\n"
        "  - {name: east, points: [[3.5, 1.0], [2.5, 0.3]]}\n",
    )
    env = load_ros_environment(two_rooms, labels=labels, mode="spoken")
    # candidates at x = 0.85 (west of the wall at x = 2.0-2.1) and 3.25 (east); those at
    # 1.65 and 2.45 are within 0.5 m of the wall
    np.testing.assert_allclose(env.candidates, [[0.85, 0.85], [3.25, 0.85]])
    west = env.candidates[:, 0] < 2.0
    np.testing.assert_array_equal(env.place_of, np.where(west, 0, 1))
    assert env.words[int(np.flatnonzero(west)[0])] == ["west", "room"]
    assert env.words[int(np.flatnonzero(~west)[0])] == ["east"]
    grid = load_ros_environment(two_rooms, labels=labels)
    assert grid.words[int(np.flatnonzero(west)[0])] == ["west"]


def test_no_labels_means_one_unlabelled_place(two_rooms):
    env = load_environment(str(two_rooms))
    assert env.place_names == [UNLABELLED]
    assert all(words == [] for words in env.words)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("places: []\n", "non-empty list 'places'"),
        ("places: [unclosed\n", "not a valid YAML"),
        ("map: other.yaml\nplaces:\n  - {name: a, points: [[1, 1]]}\n", "not 'two.yaml'"),
        ("places:\n  - {name: a}\n", "no labelled free cell and no point: a"),
        ("places:\n  - {name: a, points: [[9.0, 1.0]]}\n", r"\(9, 1\) of place 'a' lies off"),
        ("places:\n  - {name: a, points: [[1, 1]]}\n  - {name: a}\n", "repeated name"),
        ("places:\n  - {name: a, points: [[1, 1, 1]]}\n", "points"),
        ('places:\n  - {name: a, words: ["  "], points: [[1, 1]]}\n', "without spaces"),
        ('places:\n  - {name: a, words: [""], points: [[1, 1]]}\n', "non-empty strings"),
        ("image: rooms.png\nplaces:\n  - {name: a}\n", "rooms.png does not exist"),
    ],
)
def test_labels_that_do_not_match_the_map(tmp_path, two_rooms, text, message):
    path = write(tmp_path / "bad.labels.yaml", text)
    with pytest.raises(LabelsError, match=message) as caught:
        load_labels(path, OccupancyMap.load(two_rooms))
    assert str(path) in str(caught.value)


def test_a_label_image_of_the_wrong_size(tmp_path, two_rooms):
    from PIL import Image

    Image.fromarray(np.ones((5, 5), dtype=np.uint8)).save(tmp_path / "rooms.png")
    path = write(tmp_path / "bad.labels.yaml", "image: rooms.png\nplaces:\n  - {name: a}\n")
    with pytest.raises(LabelsError, match="is 5 x 5 but the map is 41 x 20"):
        load_labels(path, OccupancyMap.load(two_rooms))
    Image.fromarray(np.full((20, 41), 3, dtype=np.uint8)).save(tmp_path / "rooms.png")
    with pytest.raises(LabelsError, match="marks place 3 but only 1 places"):
        load_labels(path, OccupancyMap.load(two_rooms))


def test_missing_labels_file(tmp_path, two_rooms):
    with pytest.raises(LabelsError, match="labels file not found"):
        load_ros_environment(two_rooms, labels=tmp_path / "none.yaml")
