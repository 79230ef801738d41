"""Loading, transforming and saving ROS map_server maps."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest
from PIL import Image

from spcoae_torch.envs import FREE, OCCUPIED, UNKNOWN, MapError, OccupancyMap
from spcoae_torch.errors import UserError

F, O, U = FREE, OCCUPIED, UNKNOWN


def test_trinary_classes_from_pgm_p5(write_map):
    # p = (255 - v) / 255: 254 -> 0.004 free, 0 -> 1 occupied, 205 -> 0.196 unknown,
    # 100 -> 0.61 unknown, 80 -> 0.69 occupied, 210 -> 0.176 free
    pixels = np.array([[254, 0, 205], [100, 80, 210]])
    occupancy = OccupancyMap.load(write_map(pixels))
    assert occupancy.grid.dtype == np.int8
    np.testing.assert_array_equal(occupancy.grid, [[F, O, U], [U, O, F]])
    assert occupancy.resolution == pytest.approx(0.1)
    assert open(occupancy.source.with_suffix(".pgm"), "rb").read(2) == b"P5"


def test_negate_flips_black_and_white(write_map):
    occupancy = OccupancyMap.load(write_map(np.array([[254, 0, 205]]), negate=1))
    # negated: p = v / 255 -> 254 occupied, 0 free, 205 (0.80) occupied
    np.testing.assert_array_equal(occupancy.grid, [[O, F, O]])


def test_ascii_pgm_p2_with_small_maxval(tmp_path):
    (tmp_path / "a.pgm").write_text("P2\n# comment\n3 2\n15\n15 0 12\n0 15 15\n")
    (tmp_path / "a.yaml").write_text(
        "image: a.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nnegate: 0\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.196\n"
    )
    occupancy = OccupancyMap.load(tmp_path / "a.yaml")
    # 12/15 -> 204 of 255 -> p = 0.2 -> unknown
    np.testing.assert_array_equal(occupancy.grid, [[F, O, U], [O, F, F]])


def test_sixteen_bit_pgm_uses_its_maxval(tmp_path):
    header = b"P5\n3 1\n1000\n"
    (tmp_path / "b.pgm").write_bytes(header + struct.pack(">3H", 1000, 0, 800))
    (tmp_path / "b.yaml").write_text("image: b.pgm\nresolution: 1\norigin: [0, 0]\n")
    occupancy = OccupancyMap.load(tmp_path / "b.yaml")
    np.testing.assert_array_equal(occupancy.grid, [[F, O, U]])  # 800/1000 -> p = 0.2


def test_png_rgb_and_alpha(write_map, tmp_path):
    rgb = np.zeros((2, 2, 3), dtype=np.uint8)
    rgb[0, 0] = 255
    rgb[1, 1] = (205, 205, 205)
    Image.fromarray(rgb).save(tmp_path / "c.png")
    (tmp_path / "c.yaml").write_text("image: c.png\nresolution: 0.1\norigin: [0, 0, 0]\n")
    np.testing.assert_array_equal(OccupancyMap.load(tmp_path / "c.yaml").grid, [[F, O], [O, U]])


def test_raw_mode_reads_occupancy_values(tmp_path):
    Image.fromarray(np.array([[0, 100, 50, 255]], dtype=np.uint8)).save(tmp_path / "r.png")
    (tmp_path / "r.yaml").write_text(
        "image: r.png\nmode: raw\nresolution: 0.1\norigin: [0, 0, 0]\n"
    )
    np.testing.assert_array_equal(OccupancyMap.load(tmp_path / "r.yaml").grid, [[F, O, U, U]])


def test_world_cell_transforms_row_zero_is_largest_y(write_map):
    occupancy = OccupancyMap.load(write_map(np.full((4, 5), 254), resolution=0.5, origin=(-1, 2)))
    # H = 4 rows: row 0 spans y in [3.5, 4.0), row 3 spans [2.0, 2.5)
    np.testing.assert_allclose(occupancy.cell_to_world(0, 0), [-0.75, 3.75])
    np.testing.assert_allclose(occupancy.cell_to_world(3, 4), [1.25, 2.25])
    rows, cols = occupancy.world_to_cell(np.array([[-0.99, 3.99], [1.49, 2.01], [-1.0, 2.0]]))
    np.testing.assert_array_equal(rows, [0, 3, 3])
    np.testing.assert_array_equal(cols, [0, 4, 0])
    r, c = np.meshgrid(np.arange(4), np.arange(5), indexing="ij")
    back = occupancy.world_to_cell(occupancy.cell_to_world(r, c))
    np.testing.assert_array_equal(back[0], r)
    np.testing.assert_array_equal(back[1], c)
    assert not occupancy.in_bounds(*occupancy.world_to_cell([1.6, 2.2]))
    assert not occupancy.is_free([5.0, 5.0])
    assert occupancy.extent == (-1.0, 1.5, 2.0, 4.0)


def test_origin_yaw_rotates_the_grid():
    occupancy = OccupancyMap(np.zeros((2, 3)), resolution=1.0, origin=(1.0, 1.0, math.pi / 2))
    # local cell (row 1 = bottom, col 0) centre (0.5, 0.5) turns by 90 degrees about the origin
    np.testing.assert_allclose(occupancy.cell_to_world(1, 0), [0.5, 1.5], atol=1e-12)
    rows, cols = occupancy.world_to_cell(occupancy.cell_to_world([0, 1, 1], [2, 0, 1]))
    np.testing.assert_array_equal(rows, [0, 1, 1])
    np.testing.assert_array_equal(cols, [2, 0, 1])


@pytest.mark.parametrize("image", [None, "saved.png"])
def test_save_then_load_round_trip(tmp_path, image):
    grid = np.array([[F, O, U, F], [U, U, F, O], [O, F, F, F]], dtype=np.int8)
    original = OccupancyMap(grid, resolution=0.05, origin=(-3.5, 1.25, 0.0))
    written = original.save(tmp_path / "saved.yaml", image=image)
    assert written.is_file()
    text = (tmp_path / "saved.yaml").read_text()
    for key in ("image:", "resolution:", "origin:", "negate:", "occupied_thresh:", "free_thresh:"):
        assert key in text
    loaded = OccupancyMap.load(tmp_path / "saved.yaml")
    np.testing.assert_array_equal(loaded.grid, grid)
    assert loaded.resolution == pytest.approx(0.05)
    np.testing.assert_allclose(loaded.origin, [-3.5, 1.25, 0.0])
    if image is None:
        assert written.read_bytes()[:2] == b"P5"
        assert set(np.unique(np.asarray(Image.open(written)))) == {0, 205, 254}


def test_grid_is_read_only_and_checked():
    occupancy = OccupancyMap(np.zeros((2, 2)), resolution=0.1)
    with pytest.raises(ValueError):
        occupancy.grid[0, 0] = OCCUPIED
    with pytest.raises(MapError, match="grid values"):
        OccupancyMap(np.full((2, 2), 7), resolution=0.1)
    with pytest.raises(MapError, match="resolution"):
        OccupancyMap(np.zeros((2, 2)), resolution=0.0)


# ---------------------------------------------------------------------- bad input
def _yaml(tmp_path, text, name="bad.yaml"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def test_missing_yaml(tmp_path):
    with pytest.raises(MapError, match=r"nothere\.yaml: map YAML not found"):
        OccupancyMap.load(tmp_path / "nothere.yaml")


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("image: [unclosed\n", "not a valid YAML"),
        ("- just\n- a list\n", "must be a mapping"),
        ("image: m.pgm\nresolution: 0.1\n", "missing required key.*origin"),
        ("image: m.pgm\nresolution: 0\norigin: [0, 0, 0]\n", "resolution must be > 0"),
        ("image: m.pgm\nresolution: -0.5\norigin: [0, 0, 0]\n", "resolution must be > 0"),
        ("image: m.pgm\nresolution: fine\norigin: [0, 0, 0]\n", "resolution must be a finite"),
        ("image: m.pgm\nresolution: 0.1\norigin: [0]\n", "origin must be"),
        ("image: m.pgm\nresolution: 0.1\norigin: [0, 0]\nmode: fuzzy\n", "mode must be one of"),
        ("image: m.pgm\nresolution: 0.1\norigin: [0, 0]\nnegate: 3\n", "negate must be 0 or 1"),
        (
            "image: m.pgm\nresolution: 0.1\norigin: [0, 0]\nfree_thresh: 0.7\n",
            "free_thresh .* must be below occupied_thresh",
        ),
        ("image: m.pgm\nresolution: 0.1\norigin: [0, 0]\noccupied_thresh: 2\n", r"\[0, 1\]"),
    ],
)
def test_malformed_yaml(tmp_path, write_map, text, message):
    write_map(np.full((2, 2), 254))  # m.pgm exists, so only the YAML is wrong
    path = _yaml(tmp_path, text)
    with pytest.raises(MapError, match=message) as caught:
        OccupancyMap.load(path)
    assert str(path) in str(caught.value)
    assert isinstance(caught.value, UserError)


def test_missing_image(tmp_path):
    path = _yaml(tmp_path, "image: gone.pgm\nresolution: 0.1\norigin: [0, 0, 0]\n")
    with pytest.raises(MapError, match=r"gone\.pgm does not exist") as caught:
        OccupancyMap.load(path)
    assert str(path) in str(caught.value)


def test_unreadable_image(tmp_path):
    (tmp_path / "junk.pgm").write_bytes(b"this is not an image")
    path = _yaml(tmp_path, "image: junk.pgm\nresolution: 0.1\norigin: [0, 0, 0]\n")
    with pytest.raises(MapError, match=r"cannot read the map image .*junk\.pgm"):
        OccupancyMap.load(path)


def test_truncated_pgm(tmp_path):
    (tmp_path / "cut.pgm").write_bytes(b"P5\n10 10\n255\n" + bytes(20))
    path = _yaml(tmp_path, "image: cut.pgm\nresolution: 0.1\norigin: [0, 0, 0]\n")
    with pytest.raises(MapError, match=r"cut\.pgm"):
        OccupancyMap.load(path)


def test_image_size_disagrees_with_yaml(write_map):
    path = write_map(np.full((3, 4), 254), width=4, height=5)
    with pytest.raises(MapError, match=r"is 4 x 3 pixels but the YAML says height: 5"):
        OccupancyMap.load(path)
