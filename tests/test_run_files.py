"""The checkpoint holds plain data and is loaded without running code; a torn observation log
is repaired on resume, a damaged one refused."""

from __future__ import annotations

import csv
import dataclasses
import functools
import io
import json
import pathlib
import warnings
from pathlib import Path

import numpy as np
import pytest
import torch

from spcoae_torch import Observation, ParticleFilter, paper_model
from spcoae_torch.cli import main
from spcoae_torch.errors import UserError
from spcoae_torch.exploration.run_files import (
    CheckpointError,
    LogError,
    TornLogWarning,
    plain_state,
)
from spcoae_torch.exploration.run_store import CHECKPOINT, LOG, RunFolder
from spcoae_torch.exploration.session import explore, restore_explorer
from spcoae_torch.language.sentences import SentenceCorpus, SentenceTeacher

ENV = "default:11"  # 6 rooms, 44 candidates


def run(tmp_path: Path, name: str, **config) -> Path:
    """A short run in ``tmp_path / name``; returns its folder."""
    base = dict(env=ENV, planner="ig-cost", particles=20, pseudo=2, steps=4, seed=3)
    explore(tmp_path / name, {**base, **config}, progress=False, tensorboard=False)
    return tmp_path / name


def candidates(folder: Path) -> list[str]:
    return [row["candidate"] for row in csv.DictReader(open(folder / "steps.csv"))]


def leaves(value, where="checkpoint"):
    """Every (place, leaf) of nested dicts and lists."""
    if isinstance(value, dict):
        for key, item in value.items():
            yield from leaves(item, f"{where}[{key!r}]")
    elif isinstance(value, list):
        for k, item in enumerate(value):
            yield from leaves(item, f"{where}[{k}]")
    else:
        yield where, value


# -- plain checkpoints ----------------------------------------------------------------------------
def test_a_runs_checkpoint_is_plain_data_that_loads_with_weights_only(tmp_path):
    folder = run(tmp_path, "run", steps=2)
    state = torch.load(folder / CHECKPOINT, weights_only=True)
    for where, leaf in leaves(state):
        assert type(leaf) in (torch.Tensor, str, int, float, bool, type(None)), where
    assert state["explorer"]["steps"] == 2


@pytest.mark.filterwarnings("ignore:NLTK's data")
def test_a_sentence_teachers_checkpoint_resumes_exactly(tmp_path):
    # The teacher's numpy RNG state (128-bit ints) and decks pass through weights_only.
    teacher = functools.partial(
        SentenceTeacher, sentences=SentenceCorpus.builtin_set(), seed=0, revisit="new"
    )
    config = dict(env="flat6", planner="ig", revisits=True, pseudo_length="observed")
    config |= dict(hyper="experiment2", particles=20, pseudo=2, seed=1)
    base = dict(progress=False, tensorboard=False, teacher=teacher)
    explore(tmp_path / "whole", {**config, "steps": 4}, **base)
    explore(tmp_path / "cut", {**config, "steps": 2}, **base)
    explore(tmp_path / "cut", {"steps": 4}, resume=True, **base)
    assert candidates(tmp_path / "cut") == candidates(tmp_path / "whole")
    whole = (tmp_path / "whole" / LOG).read_text(encoding="utf-8")
    assert (tmp_path / "cut" / LOG).read_text(encoding="utf-8") == whole


@dataclasses.dataclass
class Point:
    x: float


def test_plain_state_converts_tuples_arrays_scalars_and_paths():
    state = {"a": (1, 2), "b": np.array([[1.5, 2.0]]), "c": np.float64(0.25), "d": Path("x/y")}
    state["e"] = {"f": np.int64(3), "g": [np.bool_(True)], "t": torch.ones(2)}
    plain = plain_state(state)
    assert plain["a"] == [1, 2] and plain["b"] == [[1.5, 2.0]] and plain["d"] == "x/y"
    assert type(plain["c"]) is float and type(plain["e"]["f"]) is int
    assert plain["e"]["g"] == [True] and torch.equal(plain["e"]["t"], torch.ones(2))


@pytest.mark.parametrize(
    ("value", "where"),
    [
        ({"a": [1, Point(1.0)]}, r"checkpoint\['a'\]\[1\] is a Point"),
        ({"rng": np.random.default_rng(0)}, r"checkpoint\['rng'\] is a Generator"),
        ({"k": {(1, 2): 3}}, r"checkpoint\['k'\]: key \(1, 2\) is a tuple"),
        ({"p": torch.nn.Parameter(torch.ones(1))}, r"checkpoint\['p'\] is a Parameter"),
    ],
)
def test_plain_state_refuses_other_objects_naming_where(value, where):
    with pytest.raises(TypeError, match=where):
        plain_state(value)


def test_filter_state_resumes_exactly_through_weights_only():
    data = [([0.3 * n, (-1) ** n], [["kitchen"], [], ["bed", "room"]][n % 3]) for n in range(9)]
    whole = ParticleFilter(paper_model(), 100, seed=2, ess_threshold=0.5)
    first = ParticleFilter(paper_model(), 100, seed=2, ess_threshold=0.5)
    for n, (x, words) in enumerate(data):
        whole.update(Observation(position=x, words=words))
        if n < 4:
            first.update(Observation(position=x, words=words))
    buffer = io.BytesIO()
    torch.save(plain_state(first.state_dict()), buffer)
    buffer.seek(0)
    resumed = ParticleFilter(paper_model(), 100, seed=99)
    resumed.load_state_dict(torch.load(buffer, weights_only=True))
    for x, words in data[4:]:
        resumed.update(Observation(position=x, words=words))
    for key, tensor in whole.state.tensors().items():
        assert torch.equal(tensor, resumed.state.tensors()[key]), key
    assert resumed.model.state_dict() == whole.model.state_dict()


# -- checkpoints that must not load ---------------------------------------------------------------
class WritesAFile:
    """A pickle payload: unpickling it calls ``Path.write_text(target, "pwned")``."""

    def __init__(self, target: Path) -> None:
        self.target = target

    def __reduce__(self):
        return (pathlib.Path.write_text, (pathlib.Path(self.target), "pwned"))


def resume(folder: Path) -> None:
    explore(folder, {"steps": 5}, resume=True, progress=False, tensorboard=False)


LOADERS = {
    "resume": resume,
    "load_checkpoint": lambda folder: RunFolder(folder).load_checkpoint(),
    "restore_explorer": restore_explorer,
}


@pytest.mark.parametrize("load", sorted(LOADERS))
def test_a_checkpoint_that_would_run_code_is_refused_unrun(tmp_path, load):
    folder = run(tmp_path, "run", steps=2)
    target = tmp_path / "pwned.txt"
    state = torch.load(folder / CHECKPOINT, weights_only=True)
    state["explorer"]["payload"] = WritesAFile(target)
    torch.save(state, folder / CHECKPOINT)
    log = (folder / LOG).read_bytes()
    with pytest.raises(CheckpointError, match="refused") as error:
        LOADERS[load](folder)
    assert str(folder / CHECKPOINT) in str(error.value) and "Python object" in str(error.value)
    assert str(folder / LOG) in str(error.value)
    assert not target.exists()
    assert (folder / LOG).read_bytes() == log


def truncated(data: bytes) -> bytes:
    return data[: len(data) // 2]


DAMAGED = {
    "truncated": truncated,
    "not a checkpoint": lambda data: b"hello, I am not a checkpoint",
    "empty": lambda data: b"",
    "a list": lambda data: _saved([1, 2, 3]),
    "no explorer": lambda data: _saved({"rows": []}),
}


def _saved(value) -> bytes:
    buffer = io.BytesIO()
    torch.save(value, buffer)
    return buffer.getvalue()


@pytest.mark.parametrize("damage", sorted(DAMAGED))
@pytest.mark.parametrize("load", sorted(LOADERS))
def test_a_damaged_checkpoint_is_a_clear_error_and_the_log_is_kept(tmp_path, damage, load):
    folder = run(tmp_path, "run", steps=2)
    path = folder / CHECKPOINT
    path.write_bytes(DAMAGED[damage](path.read_bytes()))
    log = (folder / LOG).read_bytes()
    with pytest.raises(UserError, match="checkpoint") as error:
        LOADERS[load](folder)
    assert str(path) in str(error.value) and str(folder / LOG) in str(error.value)
    assert (folder / LOG).read_bytes() == log


def test_deleting_a_refused_checkpoint_replays_the_log(tmp_path):
    # What the message advises: without a checkpoint the resume replays every observation.
    whole = run(tmp_path, "whole", steps=4)
    folder = run(tmp_path, "cut", steps=3)
    (folder / CHECKPOINT).write_bytes(b"junk")
    with pytest.raises(CheckpointError, match="delete checkpoint.pt and resume"):
        resume(folder)
    (folder / CHECKPOINT).unlink()
    explore(folder, {"steps": 4}, resume=True, progress=False, tensorboard=False)
    assert candidates(folder) == candidates(whole)


def test_a_log_shorter_than_the_checkpoint_says_how_to_go_on(tmp_path):
    # A log cut by hand behind its checkpoint: the message gives both ways, and the second
    # (delete the checkpoint) replays the log and takes the lost step again.
    whole = run(tmp_path, "whole", steps=4)
    folder = run(tmp_path, "cut", steps=3)
    lines = (folder / LOG).read_bytes().splitlines(keepends=True)
    (folder / LOG).write_bytes(b"".join(lines[:2]))
    with pytest.raises(UserError, match="holds 2 observations but the checkpoint 3: restore"):
        explore(folder, {"steps": 4}, resume=True, progress=False, tensorboard=False)
    (folder / CHECKPOINT).unlink()
    explore(folder, {"steps": 4}, resume=True, progress=False, tensorboard=False)
    assert candidates(folder) == candidates(whole)


def test_the_cli_reports_a_refused_checkpoint_on_one_line(tmp_path, capsys):
    folder = run(tmp_path, "run", steps=2)
    torch.save({"explorer": WritesAFile(tmp_path / "pwned.txt")}, folder / CHECKPOINT)
    capsys.readouterr()
    assert main(["explore", "--resume", str(folder), "--quiet", "--no-tensorboard"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("spcoae: error: ") and err.count("\n") == 1, err
    assert "Traceback" not in err and not (tmp_path / "pwned.txt").exists()


# -- the observation log ---------------------------------------------------------------------------
TORN = {
    "half a record": lambda line: line[: len(line) // 2],
    "zeros (a block not written)": lambda line: b"\0" * 64,
    "cut inside a utf-8 character": lambda line: line[:20] + "寝".encode()[:2],
}


@pytest.mark.parametrize("tear", sorted(TORN))
def test_a_torn_last_line_is_reported_dropped_and_the_run_continues(tmp_path, tear):
    whole = run(tmp_path, "whole", steps=4)
    folder = run(tmp_path, "cut", steps=2)
    third = (whole / LOG).read_bytes().split(b"\n")[2]
    with open(folder / LOG, "ab") as handle:  # the power failed while step 3 was written
        handle.write(TORN[tear](third))
    with pytest.warns(TornLogWarning, match=rf"{LOG}, line 3, was cut short"):
        assert len(RunFolder(folder).observations()) == 2
    with pytest.warns(TornLogWarning, match=rf"{folder / LOG}, line 3"):
        explore(folder, {"steps": 4}, resume=True, progress=False, tensorboard=False)
    assert (folder / LOG).read_bytes() == (whole / LOG).read_bytes()
    assert candidates(folder) == candidates(whole)
    assert not (folder / (LOG + ".tmp")).exists()


def test_dropping_the_torn_tail_rewrites_the_file_before_the_next_step(tmp_path):
    folder = tmp_path / "run"
    folder.mkdir()
    record = {"step": 1, "candidate": 0, "observation": {"words": []}}
    (folder / LOG).write_text(json.dumps(record) + '\n{"step": 2, "cand', encoding="utf-8")
    store = RunFolder(folder)
    with pytest.warns(TornLogWarning):
        store.truncate_log(len(store.observations()))
    assert (folder / LOG).read_text(encoding="utf-8") == json.dumps(record) + "\n"
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # clean now: nothing to say, nothing rewritten
        store.truncate_log(1)


def test_a_last_record_without_its_newline_is_kept_and_the_newline_added(tmp_path):
    folder = tmp_path / "run"
    folder.mkdir()
    lines = [json.dumps({"step": n, "candidate": n, "observation": {}}) for n in (1, 2)]
    (folder / LOG).write_text("\n".join(lines), encoding="utf-8")
    store = RunFolder(folder)
    assert [r["step"] for r in store.observations()] == [1, 2]
    store.truncate_log(2)
    assert (folder / LOG).read_text(encoding="utf-8") == "\n".join(lines) + "\n"


def test_a_broken_line_before_the_last_is_a_corrupt_log(tmp_path):
    folder = run(tmp_path, "run", steps=3)
    lines = (folder / LOG).read_bytes().split(b"\n")
    lines[1] = lines[1][:10]
    (folder / LOG).write_bytes(b"\n".join(lines))
    log = (folder / LOG).read_bytes()
    with pytest.raises(LogError, match=rf"{LOG}, line 2, is corrupt.*not cut short"):
        resume(folder)
    assert (folder / LOG).read_bytes() == log
