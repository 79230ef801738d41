"""Generated bad files fed to every loader: each is a clear error (a ``UserError`` whose
message names the file and the field), never a raw exception, a large allocation or output.

Maps (PGM/PNG images and ROS YAML), labels files, sentence corpora and observation logs; a
map or labels case also goes through ``spcoae show-env``: exit 2, one ``spcoae: error:``
line, no traceback, no picture written.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from spcoae_torch.cli import main
from spcoae_torch.envs import LabelsError, MapError, OccupancyMap, load_labels
from spcoae_torch.errors import UserError
from spcoae_torch.exploration.run_files import LogError
from spcoae_torch.exploration.run_store import LOG, RunFolder
from spcoae_torch.language.sentences import SentenceCorpus, SentenceError, load_sentences

SIZE = 20  # a 2 m x 2 m room of 0.1 m cells: free inside a one-cell wall
GOOD_YAML = {
    "image": "m.pgm",
    "resolution": "0.1",
    "origin": "[0.0, 0.0, 0.0]",
    "negate": "0",
    "occupied_thresh": "0.65",
    "free_thresh": "0.196",
}


def room() -> np.ndarray:
    pixels = np.full((SIZE, SIZE), 254, dtype=np.uint8)
    pixels[[0, -1], :] = pixels[:, [0, -1]] = 0
    return pixels


def pgm(pixels: np.ndarray) -> bytes:
    """A binary PGM (P5) of 8-bit ``pixels``."""
    h, w = pixels.shape
    return f"P5\n{w} {h}\n255\n".encode() + pixels.tobytes()


def write_map(
    folder: Path, data: bytes | None = None, data_name: str = "m.pgm", **fields: str | None
) -> Path:
    """The room map with its image file ``data_name`` holding ``data`` (default: the room)
    and YAML ``fields`` replaced (``None`` removes a key); returns the YAML."""
    (folder / data_name).write_bytes(pgm(room()) if data is None else data)
    meta = {**GOOD_YAML, **fields}
    text = "".join(f"{key}: {value}\n" for key, value in meta.items() if value is not None)
    (folder / "m.yaml").write_text(text, encoding="utf-8")
    return folder / "m.yaml"


def yaml_text(text: str | bytes) -> Callable[[Path], Path]:
    """A map whose YAML is ``text`` as written."""

    def write(folder: Path) -> Path:
        path = write_map(folder)
        path.write_bytes(text if isinstance(text, bytes) else text.encode())
        return path

    return write


def fields(**values: str | None) -> Callable[[Path], Path]:
    return lambda folder: write_map(folder, **values)


def image(data: bytes, name: str = "m.pgm") -> Callable[[Path], Path]:
    return lambda folder: write_map(folder, data, name, image=name)


def not_a_png(folder: Path) -> Path:
    return write_map(folder, b"GIF89a but not really an image", "m.png", image="m.png")


def huge_png(folder: Path) -> Path:
    """A real PNG whose IHDR is rewritten to claim 60000 x 60000 pixels (CRC fixed)."""
    import io
    import struct
    import zlib

    buffer = io.BytesIO()
    Image.fromarray(room()).save(buffer, format="PNG")
    data = bytearray(buffer.getvalue())
    data[16:24] = struct.pack(">II", 60000, 60000)
    data[29:33] = struct.pack(">I", zlib.crc32(bytes(data[12:29])))
    return write_map(folder, bytes(data), "m.png", image="m.png")


@dataclass(frozen=True)
class Case:
    """A bad file: ``make(folder)`` writes it and returns the path to load; the error must
    match ``field`` and name the file (``names``: the file whose name the message gives)."""

    make: Callable[[Path], Path]
    field: str
    names: str = ""


MAP_CASES = {
    # images
    "pgm wrong magic": Case(image(b"P9\n20 20\n255\n" + bytes(400)), "cannot read", "m.pgm"),
    "pgm truncated pixels": Case(image(pgm(room())[:200]), "m.pgm", "m.pgm"),
    "pgm 10^9 x 10^9": Case(
        image(b"P5\n1000000000 1000000000\n255\n" + bytes(400)), "header says", "m.pgm"
    ),
    "pgm 9000 x 9000 in 400 bytes": Case(
        image(b"P5\n9000 9000\n255\n" + bytes(400)), "header says 9000 x 9000", "m.pgm"
    ),
    "p2 non-numeric token": Case(
        image(b"P2\n2 2\n255\n0 x 2 3\n"), "cannot read the map image", "m.pgm"
    ),
    "p2 too few values": Case(image(b"P2\n3 3\n255\n0 1 2 3 4 5 6 7\n"), "m.pgm", "m.pgm"),
    "p2 value above maxval": Case(image(b"P2\n2 2\n255\n0 1 2 300\n"), "m.pgm", "m.pgm"),
    "pgm empty file": Case(image(b""), "cannot read the map image", "m.pgm"),
    "png that is not a png": Case(not_a_png, "cannot read the map image", "m.png"),
    "png claiming 60000 x 60000": Case(huge_png, "header says 60000 x 60000", "m.png"),
    # the YAML
    "yaml not yaml": Case(yaml_text("image: [m.pgm\nresolution: 0.1\n"), "not a valid YAML"),
    "yaml not utf-8": Case(yaml_text(b"image: m\xff\xfe.pgm\n"), "not a valid YAML"),
    "yaml a list": Case(yaml_text("- image\n- resolution\n"), "must be a mapping"),
    "yaml empty": Case(yaml_text(""), "must be a mapping"),
    "yaml no image": Case(fields(image=None), "missing required key.*image"),
    "yaml no resolution": Case(fields(resolution=None), "missing required key.*resolution"),
    "yaml no origin": Case(fields(origin=None), "missing required key.*origin"),
    "resolution negative": Case(fields(resolution="-0.05"), "resolution must be > 0"),
    "resolution zero": Case(fields(resolution="0"), "resolution must be > 0"),
    "resolution nan": Case(fields(resolution=".nan"), "resolution must be a finite number"),
    "resolution text": Case(fields(resolution="fine"), "resolution must be a finite number"),
    "origin too short": Case(fields(origin="[1.0]"), "origin must be"),
    "origin too long": Case(fields(origin="[1, 2, 3, 4]"), "origin must be"),
    "origin non-numeric": Case(fields(origin="[a, 0, 0]"), "origin must be a finite number"),
    "origin a string": Case(fields(origin="'0 0 0'"), "origin must be"),
    "origin infinite": Case(fields(origin="[.inf, 0, 0]"), "origin must be a finite number"),
    "occupied_thresh above 1": Case(fields(occupied_thresh="1.5"), r"occupied_thresh .*\[0, 1\]"),
    "free_thresh below 0": Case(fields(free_thresh="-0.1"), r"free_thresh .*\[0, 1\]"),
    "thresholds inverted": Case(
        fields(free_thresh="0.7", occupied_thresh="0.65"), "free_thresh .* below occupied"
    ),
    "thresholds equal": Case(
        fields(free_thresh="0.5", occupied_thresh="0.5"), "free_thresh .* below occupied"
    ),
    "threshold text": Case(fields(free_thresh="low"), "free_thresh must be a finite number"),
    "image missing": Case(fields(image="nowhere.pgm"), "nowhere.pgm does not exist"),
    "image a folder": Case(fields(image="."), "is a folder, not an image"),
    "image not a name": Case(fields(image="42"), "'image' must be a file name"),
    "negate 2": Case(fields(negate="2"), "negate must be 0 or 1"),
    "negate text": Case(fields(negate="maybe"), "negate must be 0 or 1"),
    "negate 0.5": Case(fields(negate="0.5"), "negate must be 0 or 1"),
    "mode unknown": Case(fields(mode="ternary"), "mode must be one of"),
    "width disagrees": Case(fields(width="99"), "width: 99"),
}


@pytest.mark.parametrize("name", sorted(MAP_CASES))
def test_a_bad_map_is_a_clear_error(tmp_path, name):
    case = MAP_CASES[name]
    path = case.make(tmp_path)
    with pytest.raises(MapError, match=case.field) as caught:
        OccupancyMap.load(path)
    assert isinstance(caught.value, UserError)
    assert str(path) in str(caught.value)  # the map's YAML, and the image where it is to blame
    assert case.names in str(caught.value)


def show_env(capsys, *args: str, out: Path) -> str:
    """``spcoae show-env ARGS --out OUT``: exit 2, one error line and no picture; the line."""
    capsys.readouterr()
    assert main(["show-env", *args, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("spcoae: error: ") and err.count("\n") == 1, err
    assert "Traceback" not in err
    assert not out.exists()
    return err


@pytest.mark.parametrize("name", sorted(MAP_CASES))
def test_a_bad_map_on_the_command_line(tmp_path, capsys, name):
    path = MAP_CASES[name].make(tmp_path)
    assert str(path) in show_env(capsys, str(path), out=tmp_path / "env.png")


# -- labels files ------------------------------------------------------------------------------
def wide_room() -> np.ndarray:
    """40 x 40 cells (4 m): a free room in the east half, solid wall in the west half."""
    pixels = np.full((2 * SIZE, 2 * SIZE), 254, dtype=np.uint8)
    pixels[[0, -1], :] = pixels[:, [0, -1]] = 0
    pixels[:, : SIZE + 1] = 0
    return pixels


def labels(text: str | bytes, image: np.ndarray | None = None) -> Callable[[Path], Path]:
    """A labels file ``text`` beside the wide room's map (``image``: its room image)."""

    def write(folder: Path) -> Path:
        write_map(folder, pgm(wide_room()))
        if image is not None:
            Image.fromarray(image.astype(np.uint8)).save(folder / "rooms.png")
        path = folder / "m.labels.yaml"
        path.write_bytes(text if isinstance(text, bytes) else text.encode())
        return path

    return write


ONE = "places:\n  - {name: east, points: [[3.0, 2.0]]}\n"
LABEL_CASES = {
    "not yaml": Case(labels("places: [unclosed\n"), "not a valid YAML"),
    "not utf-8": Case(labels(b"places:\n  - {name: \xff}\n"), "not a valid YAML"),
    "a list": Case(labels("- east\n"), "non-empty list 'places'"),
    "no places": Case(labels("map: m.yaml\n"), "non-empty list 'places'"),
    "places a mapping": Case(labels("places: {east: [3, 2]}\n"), "non-empty list 'places'"),
    "place a string": Case(labels("places: [east]\n"), r"places\[0\] must be a mapping"),
    "name a number": Case(labels("places:\n  - {name: 3}\n"), r"places\[0\] must be a mapping"),
    "name repeated": Case(labels(ONE + "  - {name: east}\n"), "repeated name 'east'"),
    "words not strings": Case(
        labels("places:\n  - {name: east, words: [1, 2], points: [[3, 2]]}\n"), "'words'"
    ),
    "points wrong shape": Case(
        labels("places:\n  - {name: east, points: [[1, 2, 3]]}\n"), "'points' must be"
    ),
    "points not numbers": Case(
        labels("places:\n  - {name: east, points: [[a, b]]}\n"), "'points' must be"
    ),
    "point nan": Case(labels("places:\n  - {name: east, points: [[.nan, 1]]}\n"), "finite"),
    "point off the map": Case(
        labels("places:\n  - {name: east, points: [[9.0, 1.0]]}\n"), r"\(9, 1\) .* off the map"
    ),
    "point deep in a wall": Case(
        labels("places:\n  - {name: east, points: [[0.5, 2.0]]}\n"),
        r"\(0.5, 2\) of place 'east' lies on an occupied cell, 1.7 m from",
    ),
    "a place with no point": Case(labels(ONE + "  - {name: west}\n"), "no point: west"),
    "another map": Case(labels("map: other.yaml\n" + ONE), "not 'm.yaml'"),
    "image marks an unknown place": Case(
        labels("image: rooms.png\n" + ONE, np.full((40, 40), 3)), "marks place 3 but only 1"
    ),
    "image of another size": Case(
        labels("image: rooms.png\n" + ONE, np.ones((5, 7))), "is 7 x 5 but the map is 40 x 40"
    ),
    "image missing": Case(labels("image: rooms.png\n" + ONE), "rooms.png does not exist"),
    "image not a name": Case(labels("image: [a, b]\n" + ONE), "'image' must be a file name"),
}


@pytest.mark.parametrize("name", sorted(LABEL_CASES))
def test_a_bad_labels_file_is_a_clear_error(tmp_path, name):
    case = LABEL_CASES[name]
    path = case.make(tmp_path)
    with pytest.raises(LabelsError, match=case.field) as caught:
        load_labels(path, OccupancyMap.load(tmp_path / "m.yaml"))
    assert str(path) in str(caught.value)


@pytest.mark.parametrize("name", sorted(LABEL_CASES))
def test_a_bad_labels_file_on_the_command_line(tmp_path, capsys, name):
    path = LABEL_CASES[name].make(tmp_path)
    err = show_env(capsys, str(tmp_path / "m.yaml"), "--labels", str(path), out=tmp_path / "e.png")
    assert str(path) in err


def test_a_point_just_inside_a_wall_is_still_snapped(tmp_path):
    # 0.15 m into the wall: a mis-click beside the room, moved to the nearest free cell.
    path = labels("places:\n  - {name: east, points: [[1.95, 2.0]]}\n")(tmp_path)
    places = load_labels(path, OccupancyMap.load(tmp_path / "m.yaml"))
    np.testing.assert_allclose(places.seeds, [[2.15, 2.05]])


# -- sentence corpora --------------------------------------------------------------------------
def corpus(text: str | bytes | object) -> Callable[[Path], Path]:
    """A corpus file: bytes or str as written, anything else as JSON."""

    def write(folder: Path) -> Path:
        path = folder / "corpus.json"
        if isinstance(text, bytes):
            path.write_bytes(text)
        else:
            path.write_text(text if isinstance(text, str) else json.dumps(text), encoding="utf-8")
        return path

    return write


def captions(*items: object) -> dict[str, list[object]]:
    return {"kitchen": list(items)}


SENTENCE_CASES = {
    "not json": Case(corpus("{kitchen: [}"), "cannot read the sentence corpus"),
    "not utf-8": Case(corpus(b'{"kitchen": ["\xff\xfe"]}'), "cannot read the sentence corpus"),
    "a list": Case(corpus(["a kitchen with a sink"]), "expected an object"),
    "a string": Case(corpus("a kitchen"), "cannot read"),
    "empty object": Case(corpus({}), "expected an object"),
    "captions a string": Case(corpus({"kitchen": "a sink"}), "'kitchen' must map to a list"),
    "captions an object": Case(corpus({"kitchen": {"a": 1}}), "'kitchen' must map to a list"),
    "caption a bare string": Case(corpus(captions("a sink")), "caption 0 of 'kitchen'"),
    "caption a number": Case(corpus(captions({"caption": 3})), "caption 0 of 'kitchen'"),
    "caption empty": Case(corpus(captions({"caption": ""})), "caption 0 of 'kitchen'"),
    "caption blank": Case(corpus(captions({"caption": "  \n"})), "caption 0 of 'kitchen'"),
    "caption missing": Case(
        corpus(captions({"caption": "a sink"}, {"text": "a stove"})), "caption 1 of 'kitchen'"
    ),
    "no captions at all": Case(corpus({"kitchen": [], "toilet": []}), "no captions"),
    "image_id a list": Case(
        corpus(captions({"caption": "a sink", "image_id": [1, 2]})), "'image_id'"
    ),
    "id an object": Case(corpus(captions({"caption": "a sink", "id": {"n": 1}})), "'id'"),
    "empty room type": Case(corpus({"": [{"caption": "a sink"}]}), "room type"),
    "wrapped, bad inside": Case(
        corpus({"sentences": {"kitchen": [{"caption": None}]}}), "caption 0 of 'kitchen'"
    ),
}


@pytest.mark.parametrize("name", sorted(SENTENCE_CASES))
def test_a_bad_sentence_corpus_is_a_clear_error(tmp_path, name):
    case = SENTENCE_CASES[name]
    path = case.make(tmp_path)
    for load in (SentenceCorpus.from_json, lambda p: load_sentences(p, fallback=False)):
        with pytest.raises(SentenceError, match=case.field) as caught:
            load(path)
        assert isinstance(caught.value, UserError) and str(path) in str(caught.value)


# -- observation logs --------------------------------------------------------------------------
GOOD_RECORD = {"step": 1, "candidate": 4, "observation": {"position": [1.0, 2.0], "words": []}}


def log(*second: object, raw: bytes | None = None) -> Callable[[Path], Path]:
    """A log of a good first record, ``second`` (a record made from the good one: a dict of
    fields to set, ``None`` values deleted, or any other JSON value) and a good third."""

    def write(folder: Path) -> Path:
        lines = [json.dumps(GOOD_RECORD).encode()]
        if raw is not None:
            lines.append(raw)
        for value in second:
            if isinstance(value, dict):
                record = {**GOOD_RECORD, "step": 2, **value}
                value = {k: v for k, v in record.items() if v is not None}
            lines.append(json.dumps(value).encode())
        lines.append(json.dumps({**GOOD_RECORD, "step": 3}).encode())
        (folder / LOG).write_bytes(b"\n".join(lines) + b"\n")
        return folder / LOG

    return write


LOG_CASES = {
    "observation missing": Case(log({"observation": None}), "line 2: 'observation'"),
    "observation a list": Case(log({"observation": [1.0, 2.0]}), "line 2: 'observation'"),
    "candidate a string": Case(log({"candidate": "4"}), "line 2: 'candidate'.*'4'"),
    "candidate a float": Case(log({"candidate": 4.5}), "line 2: 'candidate'"),
    "candidate a bool": Case(log({"candidate": True}), "line 2: 'candidate'"),
    "candidate negative": Case(log({"candidate": -1}), "line 2: 'candidate'"),
    "candidate missing": Case(log({"candidate": None}), "line 2: 'candidate'.*missing"),
    "step out of sequence": Case(log({"step": 5}), "line 2: 'step' is 5 out of sequence"),
    "step repeated": Case(log({"step": 1}), "line 2: 'step' is 1 out of sequence"),
    "step a string": Case(log({"step": "2"}), "line 2: 'step' must be an integer"),
    "step missing": Case(log({"step": None}), "line 2: 'step' must be an integer"),
    "record a list": Case(log([2, 4, {}]), "line 2: a record must be a JSON object"),
    "sentence a number": Case(log({"sentence": 7}), "line 2: 'sentence'"),
    "broken line in the middle": Case(log(raw=b'{"step": 2, "cand'), "line 2, is corrupt"),
}


@pytest.mark.parametrize("name", sorted(LOG_CASES))
def test_a_bad_observation_log_is_a_clear_error(tmp_path, name):
    case = LOG_CASES[name]
    path = case.make(tmp_path)
    before = path.read_bytes()
    with pytest.raises(LogError, match=case.field) as caught:
        RunFolder(tmp_path).observations()
    assert isinstance(caught.value, UserError) and str(path) in str(caught.value)
    with pytest.raises(LogError):
        RunFolder(tmp_path).truncate_log(3)
    assert path.read_bytes() == before  # a damaged log is never rewritten
