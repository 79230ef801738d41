"""Bad command lines are refused before anything runs: exit 2 and one line naming what was
wrong, with no traceback and nothing written (from a read-only audit of bad input)."""

from __future__ import annotations

import pytest

from spcoae_torch.cli import main


def refused(capsys, *argv: str) -> str:
    """``spcoae ARGV``: exit 2 (argparse's or a UserError's) and one error line; the line."""
    capsys.readouterr()
    try:
        code = main(list(argv))
    except SystemExit as stop:  # argparse's refusal of an option's value
        code = stop.code
    err = capsys.readouterr().err
    assert code == 2, err
    assert "Traceback" not in err
    return err.strip().splitlines()[-1]


def test_a_file_where_a_run_folder_is_expected(tmp_path, capsys):
    file = tmp_path / "notes.txt"
    file.write_text("not a run\n")
    for argv in (
        ["explore", "--resume", str(file)],
        ["explore", "--out", str(file), "--steps", "1", "--particles", "10"],
        ["posterior", str(file)],
        ["export", str(file)],
    ):
        assert refused(capsys, *argv) == f"spcoae: error: {file} is a file, not a run folder"
    assert file.read_text() == "not a run\n"


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["show-env", "default", "--out", "{tmp}/map.txt"], "a picture's name ends in one of"),
        (["show-run", "{tmp}/run", "--out", "{tmp}/x.csv"], "a picture's name ends in one of"),
        (["where", "{tmp}/run", "kitchen", "--out", "{tmp}/x"], "a picture's name ends in one"),
        (["export", "{tmp}/run", "--out", "{tmp}/map.txt"], "a concept map's name ends in .yaml"),
        (["exp2", "--stop-below", "nan", "--out", "{tmp}/e2"], "--stop-below must be a finite"),
        (["exp2", "--sentences", "{tmp}/none.json", "--out", "{tmp}/e2"], "corpus is not at"),
        (
            ["exp1", "--homes", "{tmp}/h", "--device", "gpu", "--out", "{tmp}/e1"],
            "--device must be cpu, cuda or",
        ),
        (["prelim", "--device", "gpu", "--out", "{tmp}/p"], "--device must be cpu, cuda or"),
        (["explore", "--resume", "{tmp}/run", "--out", "{tmp}/other"], "drop --out"),
        (["explore", "--resume", "{tmp}/run", "--overwrite"], "drop --overwrite"),
        (["show-run", "{tmp}/run", "--out", "{tmp}/new/sub/p.png"], "holds no run"),
        (["where", "{tmp}/run", "kitchen", "--out", "{tmp}/new/p.png"], "{tmp}/run"),
        (["posterior", "{tmp}/run"], "holds no run (no config.json)"),
        (["exp1", "--homes", "{tmp}/none", "--out", "{tmp}/e1"], "home none: unknown environment"),
        (["prelim", "--home", "nosuch", "--out", "{tmp}/p"], "home nosuch: unknown environment"),
    ],
)
def test_bad_options_name_what_was_wrong(tmp_path, capsys, argv, message):
    line = refused(capsys, *(a.format(tmp=tmp_path) for a in argv))
    assert message.format(tmp=tmp_path) in line, line
    assert "--resume" not in line or argv[1] == "--resume"  # no advice to resume what is not
    assert sorted(p.name for p in tmp_path.iterdir()) == []  # nothing written


def test_the_sentences_named_are_the_sentences_used(tmp_path, capsys):
    (tmp_path / "corpus").mkdir()  # a folder without the corpus file: no built-in fallback
    line = refused(
        capsys, "exp2", "--sentences", str(tmp_path / "corpus"), "--out", str(tmp_path / "e2")
    )
    assert "--sentences: the room-sentence corpus is not at" in line


def test_an_output_s_missing_folder_is_made(tmp_path, capsys):
    out = tmp_path / "pictures" / "home.png"
    assert main(["show-env", "default", "--out", str(out)]) == 0
    assert out.is_file()
