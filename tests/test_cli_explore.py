"""`spcoae explore` from the command line: runs, refuses bad input cleanly, asks a person."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import pytest

BASE = ["--env", "default:11", "--particles", "20", "--pseudo", "2", "--threads", "1"]


def spcoae(*args: str, stdin: str | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "spcoae_torch.cli", *args],
        input=stdin,
        capture_output=True,
        text=True,
        timeout=600,
    )


def test_explore_runs_and_summarises(tmp_path):
    result = spcoae("explore", *BASE, "--steps", "3", "--out", str(tmp_path / "r"), "--quiet")
    assert result.returncode == 0, result.stderr
    assert "ari_C_padded=" in result.stdout
    assert json.loads((tmp_path / "r" / "summary.json").read_text())["steps"] == 3
    again = spcoae("explore", *BASE, "--steps", "3", "--out", str(tmp_path / "r"), "--quiet")
    assert again.returncode == 2 and "holds another run" in again.stderr
    resumed = spcoae("explore", "--resume", str(tmp_path / "r"), "--steps", "5", "--quiet")
    assert resumed.returncode == 0, resumed.stderr
    assert json.loads((tmp_path / "r" / "summary.json").read_text())["steps"] == 5
    mixed = spcoae("explore", "--resume", str(tmp_path / "r"), "--planner", "random")
    assert mixed.returncode == 2 and "--planner" in mixed.stderr


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--planner", "teleport"], "teleport"),
        (["--particles", "0"], "particles"),
        (["--steps", "-2"], "steps"),
        (["--env", "missing.yaml"], "missing.yaml"),
        (["--threads", "0"], "threads"),
        (["--modality", "sound"], "unknown modality 'sound'"),
        (["--modality", "vision"], "no per-candidate features_path"),
        (["--modality", "vision", "--interactive"], "asks a person for words only"),
        (["--ig-sampler", "fast"], "fast"),
    ],
)
def test_bad_options_exit_2_without_traceback(tmp_path, args, message):
    result = spcoae("explore", *BASE, *args, "--out", str(tmp_path / "r"), "--quiet")
    assert result.returncode == 2
    assert message in result.stderr and "Traceback" not in result.stderr


def test_interactive_asks_a_person(tmp_path):
    answers = "\nkitchen\nsink kitchen\nbedroom\n"  # the empty line is asked again
    result = spcoae(
        "explore",
        *BASE,
        "--steps",
        "3",
        "--interactive",
        "--planner",
        "nearest",
        "--out",
        str(tmp_path / "r"),
        "--quiet",
        stdin=answers,
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.count("What kind of place is this?") == 4
    assert "at least one word" in result.stdout
    log = [json.loads(line) for line in open(tmp_path / "r" / "observations.jsonl")]
    assert [r["observation"]["words"] for r in log] == [
        ["kitchen"],
        ["sink", "kitchen"],
        ["bedroom"],
    ]


def test_interactive_without_answers_stops_cleanly(tmp_path):
    result = spcoae(
        "explore",
        *BASE,
        "--steps",
        "3",
        "--interactive",
        "--out",
        str(tmp_path / "r"),
        "--quiet",
        stdin="kitchen\n",
    )
    assert result.returncode == 2 and "--resume" in result.stderr
    assert "Traceback" not in result.stderr
    assert len(open(tmp_path / "r" / "observations.jsonl").readlines()) == 1


@pytest.fixture(scope="module")
def three_steps(tmp_path_factory):
    """A finished 3-step run without its checkpoint: a resume replays its whole log."""
    from spcoae_torch.exploration.session import explore

    out = tmp_path_factory.mktemp("logged") / "r"
    config = dict(env="default:11", particles=20, pseudo=2, steps=3)
    explore(out, config, progress=False, tensorboard=False)
    (out / "checkpoint.pt").unlink()
    return out


@pytest.mark.parametrize(
    ("observation", "message"),
    [
        ('{"position": [NaN, 1.0], "words": ["hall"]}', "position"),
        ('{"position": [null, 1.0], "words": ["hall"]}', "position"),
        ('{"position": [1.0, 2.0, 3.0], "words": ["hall"]}', "position"),
        ('{"position": [1.0, 2.0], "words": "hall"}', "words"),
        ('{"position": [1.0, 2.0], "words": [""]}', "words"),
        ('{"position": [1.0, 2.0], "smell": 3}', "smell"),
    ],
)
def test_a_logged_observation_the_model_refuses_is_a_clear_error_on_resume(
    tmp_path, capsys, three_steps, observation, message
):
    from spcoae_torch.cli import main

    out = tmp_path / "r"
    shutil.copytree(three_steps, out)
    log = out / "observations.jsonl"
    lines = log.read_text().splitlines()
    record = json.loads(lines[1])
    lines[1] = f'{{"step": 2, "candidate": {record["candidate"]}, "observation": {observation}}}'
    log.write_text("\n".join(lines) + "\n")
    assert main(["explore", "--resume", str(out), "--quiet", "--no-tensorboard"]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and err.count("error:") == 1
    assert f"{log}, line 2 (step 2): the logged observation is refused" in err
    assert message in err.split("refused by the model: ")[1]
    assert log.read_text().splitlines() == lines  # the log is kept as it is
    assert not (out / "lock").exists() and not (out / "checkpoint.pt").exists()
