"""The thread policy: a fixed count or ``auto`` from ``--threads`` or ``$SPCOAE_THREADS``,
``auto`` counting what else is running (real busy processes, not a mock), bad values refused."""

from __future__ import annotations

import os
import subprocess
import sys
import time

import pytest
import torch

from spcoae_torch import threads
from spcoae_torch.cli import main
from spcoae_torch.errors import UserError


@pytest.fixture(autouse=True)
def restore_threads(monkeypatch):
    before = torch.get_num_threads()
    monkeypatch.setattr(threads, "_policy", None)
    yield
    torch.set_num_threads(before)


@pytest.mark.parametrize(
    ("value", "expected"), [("auto", None), (" AUTO ", None), ("3", 3), (2, 2)]
)
def test_parse(value, expected):
    assert threads.parse_threads(value) == threads.ThreadPolicy(expected)


@pytest.mark.parametrize("value", ["0", "-1", "two", "1.5", ""])
def test_bad_values_are_refused_naming_their_source(value):
    with pytest.raises(UserError, match=r"--threads must be a positive integer or 'auto'"):
        threads.parse_threads(value)
    with pytest.raises(UserError, match=r"\$SPCOAE_THREADS"):
        threads.parse_threads(value, "$SPCOAE_THREADS")


def test_the_flag_wins_over_the_environment_and_none_leaves_torch_alone(monkeypatch):
    monkeypatch.setenv("SPCOAE_THREADS", "1")
    assert threads.configure("2") == threads.ThreadPolicy(2) and torch.get_num_threads() == 2
    assert threads.configure() == threads.ThreadPolicy(1) and torch.get_num_threads() == 1
    monkeypatch.setenv("SPCOAE_THREADS", "zero")
    with pytest.raises(UserError, match=r"\$SPCOAE_THREADS must be"):
        threads.configure()
    monkeypatch.delenv("SPCOAE_THREADS")
    torch.set_num_threads(2)
    assert threads.configure() is None and torch.get_num_threads() == 2
    threads.apply()  # no policy: nothing changes
    assert torch.get_num_threads() == 2


def test_auto_gives_torch_the_cores_no_other_task_runs_on(monkeypatch):
    cores = os.cpu_count() or 1
    auto = threads.ThreadPolicy(None)
    monkeypatch.setattr(threads, "busy_elsewhere", lambda: 0)
    assert auto.apply() == cores and torch.get_num_threads() == cores
    monkeypatch.setattr(threads, "busy_elsewhere", lambda: cores + 5)
    assert auto.apply() == 1 and torch.get_num_threads() == 1
    assert threads.ThreadPolicy(3).choose() == 3  # a fixed count ignores the load


def test_busy_elsewhere_counts_real_busy_processes():
    busy = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(2)]
    try:
        time.sleep(1.0)
        counts = [threads.busy_elsewhere() for _ in range(20)]
    finally:
        for proc in busy:
            proc.kill()
            proc.wait()
    # a process in a busy loop is always runnable: both are counted, but a reading is not
    # atomic (the kernel sums its run queues while tasks migrate, and this process's threads
    # are read apart from the load), so a CI clone saw one reading of 20 count one of them
    assert sorted(counts)[2] >= 2, counts  # at least 18 of the 20 readings count both


def test_explore_takes_auto_and_refuses_a_bad_count(tmp_path, capsys):
    base = ["explore", "--env", "default:11", "--particles", "10", "--pseudo", "2"]
    base += ["--steps", "2", "--quiet", "--no-tensorboard"]
    assert main([*base, "--threads", "auto", "--out", str(tmp_path / "a")]) == 0
    assert threads._policy == threads.ThreadPolicy(None)
    assert 1 <= torch.get_num_threads() <= (os.cpu_count() or 1)
    assert main([*base, "--threads", "0", "--out", str(tmp_path / "b")]) == 2
    assert "--threads must be a positive integer or 'auto', got '0'" in capsys.readouterr().err
