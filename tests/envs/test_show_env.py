"""``spcoae show-env`` and the environment specs it takes; bad input is a clean error."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from spcoae_torch.cli import main
from spcoae_torch.envs import EnvError, load_environment


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_show_the_default_home(tmp_path, capsys):
    out_png = tmp_path / "pics" / "default.png"
    code, out, err = run(capsys, "show-env", "default", "--out", str(out_png))
    assert code == 0, err
    assert "default:0:" in out and "candidates" in out and "living_room" in out
    with Image.open(out_png) as image:
        assert image.format == "PNG" and image.size[0] > 300


def test_show_a_ros_map_with_labels(tmp_path, capsys):
    from spcoae_torch.envs import generate_home

    _, labels = generate_home(1).save(tmp_path / "home.yaml")
    moved = labels.rename(tmp_path / "rooms.yaml")  # not found beside the map any more
    code, out, err = run(
        capsys,
        "show-env",
        str(tmp_path / "home.yaml"),
        "--labels",
        str(moved),
        "--out",
        str(tmp_path / "h.png"),
    )
    assert code == 0, err
    assert "bedroom" in out and (tmp_path / "h.png").is_file()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["missing.yaml"], "missing.yaml: map YAML not found"),
        (["default:abc"], "seed after ':' must be an integer"),
        (["nowhere-at-all"], "unknown environment 'nowhere-at-all'"),
        (["default", "--start", "100", "100"], "start (100.000, 100.000) is off the map"),
        (["default", "--mode", "teaching"], "modes grid and spoken"),
        (["default", "--spacing", "0"], "spacing must be a number > 0"),
    ],
)
def test_bad_input_is_one_line_and_exit_code_2(tmp_path, capsys, args, message):
    code, out, err = run(capsys, "show-env", *args, "--out", str(tmp_path / "x.png"))
    assert code == 2
    assert message in err
    assert err.startswith("spcoae: error: ")
    assert "Traceback" not in err


def test_bad_map_files_through_the_cli(tmp_path, capsys, write_map, room_pixels):
    bad_res = write_map(room_pixels(10, 10), name="res", resolution=-0.1)
    code, _, err = run(capsys, "show-env", str(bad_res), "--out", str(tmp_path / "x.png"))
    assert code == 2 and "res.yaml: resolution must be > 0" in err
    sized = write_map(room_pixels(10, 10), name="sized", width=12)
    code, _, err = run(capsys, "show-env", str(sized), "--out", str(tmp_path / "x.png"))
    assert code == 2 and "sized.yaml" in err and "width: 12" in err
    labels = tmp_path / "l.yaml"
    labels.write_text("places:\n  - {name: a, points: [[50, 50]]}\n")
    ok = write_map(room_pixels(30, 30), name="ok")
    code, _, err = run(
        capsys, "show-env", str(ok), "--labels", str(labels), "--out", str(tmp_path / "x.png")
    )
    assert code == 2 and "l.yaml" in err and "off the map" in err


def test_unknown_options_are_refused():
    with pytest.raises(EnvError, match="unknown option"):
        load_environment("default", labels="x.yaml")
    with pytest.raises(EnvError, match="unknown option"):
        load_environment("some.yaml", n_rooms=3)


def test_start_option_moves_the_robot():
    env = load_environment("default")
    other = env.candidates[-1]
    moved = load_environment("default", start=other)
    np.testing.assert_allclose(moved.start, other)
