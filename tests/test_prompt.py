"""A real person at the prompt (``spcoae explore --interactive``): answers become words as
Experiment II's sentences do, the typed text is logged, and ``skip``, ``quit`` and ``help``
work; the progress bar never writes into the prompt."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import warnings
from pathlib import Path

import pytest
from run_compare import assert_same_run, records

from spcoae_torch import load_environment
from spcoae_torch.cli import main
from spcoae_torch.exploration.interactive import COMMANDS, PromptTeacher, QuitRequested
from spcoae_torch.language.text import default_pipeline

ENV = "default:11"
BASE = ["--env", ENV, "--particles", "20", "--pseudo", "2", "--planner", "ig-cost"]
QUIET = ["--quiet", "--no-tensorboard", "--threads", "1"]
pytestmark = pytest.mark.filterwarnings("ignore:NLTK's data")


@pytest.fixture(scope="module")
def env():
    return load_environment(ENV)


def teacher(env, lines: list[str]) -> tuple[PromptTeacher, list[str]]:
    """A prompt teacher reading ``lines`` and saying into the returned list."""
    said: list[str] = []
    typed = iter(lines)

    def ask(prompt: str) -> str:
        said.append(prompt)
        try:
            return next(typed)
        except StopIteration:
            raise EOFError from None

    return PromptTeacher(env, ask=ask, say=said.append), said


def spcoae(*args: str, stdin: str, merge: bool = False) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "spcoae_torch.cli", "explore", *args],
        input=stdin,
        capture_output=not merge,
        stdout=subprocess.PIPE if merge else None,
        stderr=subprocess.STDOUT if merge else None,
        text=True,
        timeout=600,
        env={**os.environ, "OMP_NUM_THREADS": "1"},
    )


def log_of(folder: Path) -> list[dict]:
    return [json.loads(line) for line in (folder / "observations.jsonl").read_text().splitlines()]


# -- answers are sentences -------------------------------------------------------------------------
def test_answers_go_through_the_sentence_pipeline(env):
    person, _ = teacher(env, ["the Hallway.", "hallway", "  Kitchens!  ", "This is my bedroom"])
    bags = [person.answer(0)["words"] for _ in range(4)]
    assert bags[0] == bags[1] == ["hallway"]
    assert bags[2] == ["kitchen"]
    assert bags[3] == default_pipeline()("This is my bedroom") == ["bedroom"]
    assert person.last_answer == "This is my bedroom"


def test_the_log_keeps_the_typed_answer_and_resume_replays_it(tmp_path):
    out = tmp_path / "r"
    first = spcoae(*BASE, "--steps", "2", "--interactive", "--out", str(out), *QUIET,
                   stdin="the Hallway.\nKitchens\n")  # fmt: skip
    assert first.returncode == 0, first.stderr
    log = log_of(out)
    assert [r["answer"] for r in log] == ["the Hallway.", "Kitchens"]
    assert [r["observation"]["words"] for r in log] == [["hallway"], ["kitchen"]]
    # No checkpoint: the resume replays both logged answers (never asking them again).
    (out / "checkpoint.pt").unlink()
    again = spcoae("--resume", str(out), "--steps", "3", *QUIET, stdin="hallway\n")
    assert again.returncode == 0, again.stderr
    assert again.stdout.count("What kind of place is this?") == 1
    assert log_of(out)[:2] == log
    assert log_of(out)[2]["observation"]["words"] == ["hallway"]


# -- commands --------------------------------------------------------------------------------------
def test_skip_is_an_empty_bag_learned_as_such(env, tmp_path):
    person, _ = teacher(env, ["Skip"])
    observation = person.answer(3)
    assert observation["words"] == [] and person.last_answer == "Skip"
    assert list(observation["position"]) == list(env.candidates[3])
    out = tmp_path / "r"
    result = spcoae(*BASE, "--steps", "3", "--interactive", "--out", str(out), *QUIET,
                    stdin="kitchen\nskip\nbedroom\n")  # fmt: skip
    assert result.returncode == 0, result.stderr
    log = log_of(out)
    assert [r["observation"]["words"] for r in log] == [["kitchen"], [], ["bedroom"]]
    assert log[1]["answer"] == "skip"
    assert json.loads((out / "summary.json").read_text())["steps"] == 3


def test_help_an_empty_line_and_a_word_less_answer_ask_again(env):
    person, said = teacher(env, ["help", "", "   ", "the.", "bathroom"])
    assert person.answer(0)["words"] == ["bathroom"]
    text = "\n".join(said)
    assert text.count("What kind of place is this?") == 5
    for command in COMMANDS:
        assert f"  {command} " in text  # the help lists every command with what it does
    assert "'the Hallway.' and 'hallway' are the same word" in text
    assert text.count("Nothing was typed") == 2
    assert "'the.' leaves no word" in text and "type skip" in text


def test_quit_at_the_prompt_raises_and_asks_nothing_more(env):
    person, said = teacher(env, ["QUIT", "kitchen"])
    with pytest.raises(QuitRequested):
        person.answer(0)
    assert sum("What kind of place" in line for line in said) == 1


ANSWERS = ["the kitchen", "Hallway.", "skip", "bedrooms", "a toilet", "living room"]


@pytest.mark.parametrize("every", [1, 4])
def test_quit_saves_and_the_resumed_run_equals_an_uninterrupted_one(
    tmp_path, monkeypatch, capsys, every
):
    def answering(lines):
        typed = iter(lines)
        monkeypatch.setattr("builtins.input", lambda prompt="": next(typed))

    args = [*BASE, "--steps", "6", "--checkpoint-every", str(every), *QUIET]
    whole, cut = tmp_path / "whole", tmp_path / "cut"
    answering(ANSWERS)
    assert main(["explore", *args, "--interactive", "--out", str(whole)]) == 0
    answering([*ANSWERS[:3], "quit"])
    capsys.readouterr()
    assert main(["explore", *args, "--interactive", "--out", str(cut)]) == 0
    said = capsys.readouterr().out
    assert f"stopped after step 3 of 6; everything is saved in {cut}" in said
    assert said.strip().endswith(f"Continue with: spcoae explore --resume {cut}")
    assert len(records(cut)) == 3 and not (cut / "lock").exists()
    assert not (cut / "summary.json").exists()  # the run is not over
    answering(ANSWERS[3:])
    assert main(["explore", "--resume", str(cut), *QUIET]) == 0
    assert_same_run(cut, whole)


# -- the progress bar and the prompt ---------------------------------------------------------------
def test_the_progress_bar_never_writes_into_the_prompt(tmp_path):
    # Not --quiet: the bar would be drawn, on stderr, between and over the questions.
    out = tmp_path / "r"
    typed = "kitchen\nhallway\nbedroom\n"
    result = spcoae(*BASE, "--steps", "3", "--interactive", "--out", str(out), "--threads", "1",
                    "--no-tensorboard", stdin=typed, merge=True)  # fmt: skip
    assert result.returncode == 0, result.stdout
    output = result.stdout
    assert "\r" not in output and "%|" not in output and "step/s" not in output
    # Where the bar would be, the robot's line says how far the run is.
    assert re.findall(r"Step (\d) of 3: the robot is at candidate", output) == ["1", "2", "3"]
    assert output.count("What kind of place is this? ") == 3
    for line in output.splitlines():  # each question starts its line, nothing written into it
        if "What kind of place is this?" in line:
            assert line.startswith("What kind of place is this? "), line


def test_the_simulated_teacher_still_shows_the_bar(tmp_path):
    result = spcoae(*BASE, "--steps", "2", "--out", str(tmp_path / "r"), "--threads", "1",
                    "--no-tensorboard", stdin="", merge=True)  # fmt: skip
    assert result.returncode == 0, result.stdout
    assert "%|" in result.stdout


def test_end_of_input_at_the_prompt_keeps_what_was_heard(tmp_path):
    out = tmp_path / "r"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = spcoae(*BASE, "--steps", "3", "--interactive", "--out", str(out), *QUIET,
                        stdin="kitchen\n")  # fmt: skip
    assert result.returncode == 2 and "--resume" in result.stderr
    assert "Traceback" not in result.stderr and not (out / "lock").exists()
    assert [r["answer"] for r in log_of(out)] == ["kitchen"]
