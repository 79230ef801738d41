"""One writer per run folder: a second process on the same ``--out`` is refused naming the
holder's pid; a lock left by a killed process is taken over; every exit releases it."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import pytest
from run_compare import records

from spcoae_torch.errors import UserError
from spcoae_torch.exploration.interactive import QuitRequested
from spcoae_torch.exploration.run_store import LOCK, RunFolder, RunLocked, StaleLockWarning
from spcoae_torch.exploration.session import explore

ENV = "default:11"
RUN = ["--env", ENV, "--particles", "20", "--planner", "nearest", "--steps", "3"]
QUIET = ["--quiet", "--no-tensorboard", "--threads", "1"]
ENVIRON = {**os.environ, "OMP_NUM_THREADS": "1"}
CONFIG = dict(env=ENV, planner="nearest", particles=10, steps=3)


def spcoae(*args: str, stdin: str = "") -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "spcoae_torch.cli", "explore", *args],
        input=stdin,
        capture_output=True,
        text=True,
        timeout=600,
        env=ENVIRON,
    )


def waiting_at_the_prompt(out: Path, log: Path) -> subprocess.Popen:
    """A run that holds ``out`` for as long as the test likes: a person who never answers."""
    holder = subprocess.Popen(
        [sys.executable, "-m", "spcoae_torch.cli", "explore", *RUN, "--interactive",
         "--out", str(out), *QUIET],
        stdin=subprocess.PIPE, stdout=open(log, "w"), stderr=subprocess.STDOUT, env=ENVIRON,
    )  # fmt: skip
    deadline = time.monotonic() + 300  # a hang guard, not a timing: it waits for the start
    while not (out / LOCK).exists() or not (out / "config.json").exists():
        assert holder.poll() is None, log.read_text()
        assert time.monotonic() < deadline, "the run never took its lock"
        time.sleep(0.02)
    while "What kind of place is this?" not in log.read_text():
        assert holder.poll() is None, log.read_text()
        assert time.monotonic() < deadline, "the run never asked"
        time.sleep(0.02)
    return holder


def test_a_second_process_is_refused_and_a_killed_ones_lock_is_taken_over(tmp_path):
    out = tmp_path / "r"
    holder = waiting_at_the_prompt(out, tmp_path / "holder.txt")
    try:
        assert (out / LOCK).read_text().strip() == str(holder.pid)
        config = (out / "config.json").read_bytes()
        for second in (
            [*RUN, "--out", str(out), *QUIET],
            [*RUN, "--out", str(out), "--overwrite", *QUIET],  # must not delete a live run
            ["--resume", str(out), "--teacher", "simulated", *QUIET],
        ):
            refused = spcoae(*second)
            assert refused.returncode == 2, refused.stderr
            assert refused.stderr.count("spcoae: error: ") == 1
            assert f"process {holder.pid} is writing this run" in refused.stderr
            assert f"holding pid {holder.pid}" in refused.stderr
            assert "Traceback" not in refused.stderr
            assert (out / "config.json").read_bytes() == config
            assert (out / LOCK).read_text().strip() == str(holder.pid)
        assert holder.poll() is None  # the first run is untouched
    finally:
        holder.kill()  # SIGKILL: no chance to release the lock
        holder.wait(timeout=60)
    assert (out / LOCK).read_text().strip() == str(holder.pid)  # stale now
    resumed = spcoae("--resume", str(out), "--teacher", "simulated", *QUIET)
    assert resumed.returncode == 0, resumed.stderr
    assert f"{out / LOCK} was left by process {holder.pid}, which is not running" in (
        resumed.stderr
    )
    assert "taken over" in resumed.stderr
    assert not (out / LOCK).exists()
    assert [r["step"] for r in records(out)] == [1, 2, 3]


def test_sigterm_stops_the_run_and_releases_the_lock(tmp_path):
    out = tmp_path / "r"
    holder = waiting_at_the_prompt(out, tmp_path / "holder.txt")
    holder.send_signal(signal.SIGTERM)
    assert holder.wait(timeout=120) == 143
    assert f"terminated: continue with spcoae explore --resume {out}" in (
        (tmp_path / "holder.txt").read_text()
    )
    assert not (out / LOCK).exists()
    again = spcoae("--resume", str(out), *QUIET, stdin="kitchen\nhall\nbath\n")
    assert again.returncode == 0, again.stderr
    assert "taken over" not in again.stderr


class Stop(Exception):
    pass


def raising(error: BaseException, at: int = 2):
    def on_step(explorer, step, row):
        if step.number == at:
            raise error

    return on_step


@pytest.mark.parametrize("error", [Stop("boom"), KeyboardInterrupt(), UserError("bad")])
def test_every_exit_path_releases_the_lock(tmp_path, error):
    out = tmp_path / "r"
    with pytest.raises(type(error)):
        explore(out, CONFIG, progress=False, tensorboard=False, on_step=raising(error))
    assert not (out / LOCK).exists()
    with warnings.catch_warnings():
        warnings.simplefilter("error", StaleLockWarning)
        with pytest.raises(type(error)):  # raised in a replayed step too
            explore(out, resume=True, progress=False, tensorboard=False, on_step=raising(error))
        assert not (out / LOCK).exists()
        explore(out, resume=True, progress=False, tensorboard=False)
    assert not (out / LOCK).exists()


def test_a_quit_and_a_refused_start_release_the_lock(tmp_path):
    class Quits:
        def __init__(self, env):
            pass

        def answer(self, a):
            raise QuitRequested()

    out = tmp_path / "r"
    with pytest.raises(QuitRequested) as stop:
        explore(out, CONFIG, progress=False, tensorboard=False, teacher=Quits)
    assert stop.value.steps == 0 and stop.value.total == 3 and stop.value.out == out
    assert not (out / LOCK).exists() and (out / "checkpoint.pt").exists()
    with pytest.raises(UserError, match="holds another run"):
        explore(out, CONFIG, progress=False, tensorboard=False)
    assert not (out / LOCK).exists()
    with pytest.raises(UserError, match="only steps may change"):
        explore(out, {"planner": "random"}, resume=True, progress=False, tensorboard=False)
    assert not (out / LOCK).exists()


def test_the_same_process_cannot_lock_a_folder_twice(tmp_path):
    folder = RunFolder(tmp_path)
    with folder.lock() as held:
        assert held.held and (tmp_path / LOCK).read_text() == f"{os.getpid()}\n"
        with pytest.raises(RunLocked, match=f"process {os.getpid()} is writing this run"):
            folder.lock()
        with pytest.raises(RunLocked, match="in use"):
            explore(tmp_path, CONFIG, progress=False, tensorboard=False)
    assert not held.held and not (tmp_path / LOCK).exists()
    held.release()  # again: nothing


def test_a_lock_whose_process_is_gone_is_taken_over(tmp_path):
    gone = subprocess.Popen([sys.executable, "-c", "pass"])
    gone.wait(timeout=60)
    (tmp_path / LOCK).write_text(f"{gone.pid}\n")
    with pytest.warns(StaleLockWarning, match=f"process {gone.pid}, which is not running"):
        lock = RunFolder(tmp_path).lock()
    assert (tmp_path / LOCK).read_text() == f"{os.getpid()}\n"
    lock.release()
    (tmp_path / LOCK).write_bytes(b"")  # a kill between creating the file and writing the pid
    with pytest.warns(StaleLockWarning, match="a process that wrote no pid"):
        RunFolder(tmp_path).lock().release()
    assert not (tmp_path / LOCK).exists()


def test_a_stopped_start_is_started_again_not_resumed(tmp_path):
    # Killed after the folder and its lock were made, before config.json: nothing to resume.
    out = tmp_path / "r"
    out.mkdir()
    (out / LOCK).write_text("999999999\n")
    with pytest.raises(UserError, match="start it again without --resume"):
        explore(out, resume=True, progress=False, tensorboard=False)
    with pytest.warns(StaleLockWarning):
        explore(out, CONFIG, progress=False, tensorboard=False)
    assert [r["step"] for r in records(out)] == [1, 2, 3] and not (out / LOCK).exists()
