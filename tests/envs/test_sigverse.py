"""The SIGVerse 3LDK homes: a small home written here (always), the five shared ones (when the
data is there; required in CI)."""

from __future__ import annotations

import json

import networkx as nx
import numpy as np
import pytest
import yaml
from PIL import Image
from scipy import ndimage
from shared_data import HOMES

from spcoae_torch.envs import (
    DatasetError,
    EnvironmentWarning,
    OccupancyMap,
    load_environment,
    load_sigverse,
    read_home,
)
from spcoae_torch.envs.occupancy import FREE, OCCUPIED
from spcoae_torch.envs.travel import main_component, nodes_at, travel_graph

#: As written in docs/environments.md: grid-mode candidates, teaching points, places with no
#: candidate. The candidate counts are recomputed from the maps by :func:`lattice_count`
#: (independent of the package's candidate code) and checked against these; the teaching
#: points are the number of position files; the places are recorded measurements.
DOCUMENTED = {
    "3LDK_01": (44, 165, ["bathroom"]),
    "3LDK_02": (29, 150, ["washroom"]),
    "3LDK_03": (25, 150, ["entrance", "bathroom", "kitchen"]),
    "3LDK_04": (37, 150, ["toilet"]),
    "3LDK_05": (52, 165, ["bathroom", "toilet"]),
}


def lattice_count(map_yaml, spacing_cells: int = 8, clearance_cells: int = 5) -> int:
    """Grid-mode candidates of a home, from the paper's rule, read straight from the map.

    ROS map_server semantics with Pillow and numpy: occupancy p = (255 - v) / 255, free below
    ``free_thresh``, occupied above ``occupied_thresh``, unknown between; row 0 is the top.
    The rule: a point every 0.8 m through the world origin, kept when its cell is free and no
    occupied or unknown cell centre lies within 0.5 m (inclusive; off the map counts as
    unknown), and reachable through free cells from the first kept point (by increasing y,
    then x). With 0.1 m cells and an origin on a whole cell all of this is integer arithmetic
    in cells (0.8 m = 8 cells, 0.5 m = 5 cells), so no rounding decides a point.
    """
    meta = yaml.safe_load(map_yaml.read_text())
    resolution = float(meta["resolution"])
    ox, oy = (float(v) for v in meta["origin"][:2])
    assert round(0.8 / resolution) == spacing_cells and round(0.5 / resolution) == clearance_cells
    assert (ox / resolution).is_integer() and (oy / resolution).is_integer()
    pixels = np.asarray(Image.open(map_yaml.parent / meta["image"]).convert("L"), dtype=float)
    p = pixels / 255 if int(meta.get("negate", 0)) else (255 - pixels) / 255
    free = p < float(meta["free_thresh"])
    H, W = free.shape
    r = clearance_cells
    blocked = np.pad(~free, r, constant_values=True)
    near = np.zeros_like(free)
    for dr in range(-r, r + 1):
        for dc in range(-r, r + 1):
            if dr * dr + dc * dc <= r * r:
                near |= blocked[r + dr : r + dr + H, r + dc : r + dc + W]
    keep = free & ~near
    # world (0, 0) is the corner of column -ox/res and of row (from the bottom) -oy/res
    col0, row0 = round(-ox / resolution), round(-oy / resolution)
    cols = [c for c in range(W) if (c - col0) % spacing_cells == 0]
    rows_up = [b for b in range(H) if (b - row0) % spacing_cells == 0]
    kept = [(H - 1 - b, c) for b in rows_up for c in cols if keep[H - 1 - b, c]]
    components, _ = ndimage.label(free)  # 4-connected (a diagonal step needs both sides free)
    return sum(components[cell] == components[kept[0]] for cell in kept) if kept else 0


# ---------------------------------------------------------------------- a home written here
def fake_home(tmp_path, x_offset=0.5, words=("トイレ", "寝室", "寝室")):
    """A 6 x 4 m house (0.1 m cells, origin (-3, -2)) of three rooms in a row, each 2 m wide,
    with doors; 15 teaching points per room, recorded in the mirrored frame."""
    root = tmp_path / "data"
    home = root / "3LDK_99"
    for sub in ("map", "position", "name/per_100", "googlenet_prob"):
        (home / sub).mkdir(parents=True)
    grid = np.full((40, 60), FREE, dtype=np.int8)
    grid[[0, -1], :] = OCCUPIED
    grid[:, [0, -1, 20, 40]] = OCCUPIED
    grid[18:24, [20, 40]] = FREE  # doors
    OccupancyMap(grid, 0.1, (-3.0, -2.0, 0.0)).save(home / "map" / "s3LDK_99.yaml")
    (root / "homes.json").write_text(json.dumps({"homes": {"3LDK_99": {"x_offset": x_offset}}}))
    rng = np.random.default_rng(0)
    for room in range(3):
        for k in range(15):
            i = 15 * room + k
            x_map = -2.5 + 2.0 * room + rng.uniform(0.0, 1.0)
            y_map = rng.uniform(-1.5, 1.5)
            if i == 7:
                x_map = -1.0  # exactly on the wall at column 20 (x in [-1.0, -0.9))
            x_raw = -x_map - x_offset
            (home / "position" / f"{i}.txt").write_text(f"{x_raw}\t{y_map}\n0.0\t1.0\n")
            (home / "name" / "per_100" / f"word{i}.txt").write_text(words[room] + " \n")
            if i < 30:
                (home / "googlenet_prob" / f"{i}.csv").write_text("1\n" * 1000)
    return root, home


def test_coordinate_fix_snapping_and_words_of_a_written_home(tmp_path):
    _, folder = fake_home(tmp_path)
    home = read_home(folder)
    assert home.n_points == 45 and home.x_offset == 0.5
    raw = home.raw_positions
    np.testing.assert_allclose(home.positions, np.stack([-raw[:, 0] - 0.5, raw[:, 1]], 1))
    assert home.free_fraction == pytest.approx(44 / 45)
    assert home.moved.tolist() == [i == 7 for i in range(45)]
    assert home.map.is_free(home.snapped).all()
    assert np.linalg.norm(home.snapped[7] - home.positions[7]) < 0.11
    np.testing.assert_array_equal(home.block_of, np.arange(45) // 15)
    assert home.place_names == ["toilet", "bedroom_A", "bedroom_B"]
    assert home.place_words == [["トイレ"], ["寝室"], ["寝室"]]
    assert home.feature_paths[29] is not None and home.feature_paths[30] is None


def test_grid_spoken_and_teaching_modes_of_a_written_home(tmp_path):
    root, folder = fake_home(tmp_path)
    grid = load_environment("3LDK_99", data_root=root)
    # the lattice keeps x = -2.35, -1.55 (room 0), 0.05 (room 1), 1.65 (room 2) at three y
    assert grid.n_candidates == 12 == lattice_count(folder / "map" / "s3LDK_99.yaml")
    expected = np.digitize(grid.candidates[:, 0], [-1.0, 1.0])
    np.testing.assert_array_equal(np.bincount(expected), [6, 3, 3])
    np.testing.assert_array_equal(grid.place_of, expected)
    assert {tuple(w) for w in grid.words} == {("toilet",), ("bedroom_A",), ("bedroom_B",)}
    spoken = load_environment(str(folder), mode="spoken")
    np.testing.assert_array_equal(spoken.place_of, grid.place_of)
    assert spoken.words[int(np.flatnonzero(grid.place_of == 2)[0])] == ["寝室"]
    teaching = load_sigverse(folder, mode="teaching")
    assert teaching.n_candidates == 45
    np.testing.assert_array_equal(teaching.place_of, np.arange(45) // 15)
    assert teaching.teacher(include=["features_path"]).answer(44).keys() == {"position", "words"}
    assert "features_path" in teaching.teacher(include=["features_path"]).answer(0)


def test_bad_home_folders(tmp_path):
    root, folder = fake_home(tmp_path)
    (root / "homes.json").unlink()
    with pytest.raises(DatasetError, match="homes.json: not found"):
        read_home(folder)
    assert read_home(folder, x_offset=0.5).n_points == 45
    (folder / "name" / "per_100" / "word3.txt").unlink()
    with pytest.raises(DatasetError, match="disagree on the points"):
        read_home(folder, x_offset=0.5)
    with pytest.raises(DatasetError, match="not a SIGVerse home"):
        load_sigverse(tmp_path)
    with pytest.raises(DatasetError, match="unknown SIGVerse mode"):
        load_sigverse(folder, mode="dance")


# ---------------------------------------------------------------------- the shared homes
@pytest.fixture(scope="module", params=HOMES)
def shared_home(request, sigverse_dir):
    return read_home(sigverse_dir / request.param)


def test_teaching_positions_fall_on_free_cells(shared_home):
    home = shared_home
    print(
        f"{home.name}: {home.n_points} teaching points, {100 * home.free_fraction:.1f}% on free "
        f"cells after the coordinate fix, {int(home.moved.sum())} snapped"
    )
    assert home.n_points == DOCUMENTED[home.name][1]
    assert home.free_fraction >= 0.80
    assert home.map.is_free(home.snapped).all()
    rows, cols = home.map.world_to_cell(home.snapped)
    assert main_component(home.map)[rows, cols].all()
    assert np.linalg.norm(home.snapped - home.positions, axis=1).max() < 0.5
    assert sorted(home.place_names)[:3] == ["bathroom", "bedroom_A", "bedroom_B"]


def test_grid_mode_counts_and_geodesic_places(shared_home):
    home = shared_home
    with pytest.warns(EnvironmentWarning, match="no candidate"):
        env = load_sigverse(home.folder)
    count, _, empty = DOCUMENTED[home.name]
    print(f"{home.name}: grid mode {env.n_candidates} candidates, no candidate in {empty}")
    (map_yaml,) = (home.folder / "map").glob("*.yaml")
    assert env.n_candidates == lattice_count(map_yaml) == count
    assert env.info["places_without_candidates"] == empty
    assert set(env.place_names) == set(home.place_names) - set(empty)
    assert all(env.words[a] == [env.place_names[p]] for a, p in enumerate(env.place_of))
    assert np.isfinite(env.travel_costs(env.start)).all()
    # each candidate's place is that of a teaching position nearest by walking (networkx)
    graph = travel_graph(env.map)
    seeds = nodes_at(env.map, home.snapped)
    for a in range(0, env.n_candidates, 5):
        lengths = nx.single_source_dijkstra_path_length(
            graph.nx_graph, int(nodes_at(env.map, env.candidates[a : a + 1])[0])
        )
        to_seed = np.array([lengths.get(int(s), np.inf) for s in seeds])
        mine = home.place_names.index(env.place_names[env.place_of[a]])
        assert to_seed[home.block_of == mine].min() == pytest.approx(to_seed.min())


def test_spoken_mode_shares_words_between_places(shared_home):
    home = shared_home
    with pytest.warns(EnvironmentWarning):
        grid = load_sigverse(home.folder)
        spoken = load_sigverse(home.folder, mode="spoken")
    np.testing.assert_array_equal(spoken.place_of, grid.place_of)
    said = {env_place: tuple(spoken.words[a]) for a, env_place in enumerate(spoken.place_of)}
    bedrooms = [p for p, words in said.items() if words == ("寝室",)]
    assert len(bedrooms) >= 2  # many places, one word
    assert len(set(said.values())) < len(said)


def test_teaching_mode_uses_the_recorded_points(shared_home):
    home = shared_home
    env = load_sigverse(home.folder, mode="teaching")
    assert env.n_candidates == home.n_points
    np.testing.assert_allclose(env.candidates, home.snapped)
    np.testing.assert_array_equal(env.place_of, np.arange(home.n_points) // 15)
    assert env.words == home.words
    features = env.extras["features_path"]
    assert all(p is not None and p.is_file() for p in features[:150])
    assert all(p is None for p in features[150:])


def test_homes_by_name_path_and_environment_variable(sigverse_dir, monkeypatch, tmp_path):
    by_path = load_environment(str(sigverse_dir / "3LDK_04"), mode="teaching")
    by_root = load_environment("3LDK_04", mode="teaching", data_root=sigverse_dir)
    monkeypatch.setenv("SPCOAE_SIGVERSE", str(sigverse_dir))
    by_env = load_environment("3LDK_04", mode="teaching")
    for env in (by_root, by_env):
        np.testing.assert_allclose(env.candidates, by_path.candidates)
    monkeypatch.setenv("SPCOAE_SIGVERSE", str(tmp_path))
    with pytest.raises(Exception, match="unknown environment '3LDK_04'"):
        load_environment("3LDK_04")


def test_show_env_draws_a_home(sigverse_dir, tmp_path, capsys):
    from spcoae_torch.cli import main

    out = tmp_path / "home.png"
    assert main(["show-env", str(sigverse_dir / "3LDK_05"), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "52 candidates" in printed and "bathroom, toilet" in printed
    assert out.stat().st_size > 10_000
