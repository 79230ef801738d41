"""Crash safety tested as a robot fails: ``spcoae explore`` is killed with SIGKILL at seeded
random moments (while it starts, during its first decision, between and inside steps and
checkpoint writes, while it writes its outputs, and once more while it resumes), then resumed
until it finishes. The result must be the uninterrupted run with the same seed (``steps.csv``
and ``summary.json`` without timings, the particles in the checkpoint, the observation log),
and every observation heard before a kill must be in the log exactly once.

The kill moments are drawn from the phases of one uninterrupted run timed in the test: the
start (imports and checks) from the process's start, the rest from the moment the run takes
its folder's lock, so that a slower machine shifts nothing but the start.
"""

from __future__ import annotations

import functools
import os
import random
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import pytest
from run_compare import assert_same_run, records

from spcoae_torch.exploration.run_store import LOCK

N = 12
RUN = ["--env", "default:11", "--particles", "30", "--steps", str(N), "--planner", "ig-cost",
       "--pseudo", "2", "--threads", "1", "--no-tensorboard", "--quiet"]  # fmt: skip
SEED = 20240612
#: What the kills of one chain aim at, in order: each kill stops one process; the next
#: process starts the run again (nothing was created) or resumes it; the last one finishes.
TARGETS = ["start", "first decision", "steps", "replay", "steps", "steps", "outputs"]
ENVIRON = {**os.environ, "OMP_NUM_THREADS": "1"}
HANG = 600  # seconds: a hang guard only


@dataclass(frozen=True)
class Timeline:
    """Seconds from a process's start until it took its lock, logged its first and its last
    observation, wrote its summary (the last of the final checkpoint, table and summary), and
    ended."""

    locked: float
    first: float
    last: float
    summary: float
    end: float


@dataclass
class Kill:
    """One kill: what it aimed at, whether it landed, what the folder held after it."""

    target: str
    delay: float
    landed: bool = False
    phase: str = ""
    heard: list[dict] = field(default_factory=list)


def start(args: list[str], out: Path, name: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "spcoae_torch.cli", "explore", *args],
        stdin=subprocess.DEVNULL,
        stdout=open(out.parent / f"{out.name}-{name}.out", "w"),
        stderr=subprocess.STDOUT,
        env=ENVIRON,
    )


def logged(out: Path) -> int:
    try:
        return (out / "observations.jsonl").read_bytes().count(b"\n")
    except FileNotFoundError:
        return 0


def holds_lock(out: Path, pid: int) -> bool:
    try:
        return (out / LOCK).read_text().strip() == str(pid)
    except FileNotFoundError:
        return False


def timeline(out: Path) -> Timeline:
    """Run once, uninterrupted, and time its phases (polling its folder)."""
    t0 = time.monotonic()
    process = start([*RUN, "--out", str(out)], out, "reference")
    marks: dict[str, float] = {}
    while process.poll() is None:
        now = time.monotonic() - t0
        if "locked" not in marks and holds_lock(out, process.pid):
            marks["locked"] = now
        n = logged(out)
        if n >= 1:
            marks.setdefault("first", now)
        if n >= N:
            marks.setdefault("last", now)
        if (out / "summary.json").exists():
            marks.setdefault("summary", now)
        assert now < HANG
        time.sleep(0.001)
    end = time.monotonic() - t0
    assert process.returncode == 0, (out.parent / f"{out.name}-reference.out").read_text()
    first = marks.get("first", end)
    last = marks.get("last", end)
    return Timeline(marks.get("locked", first), first, last, marks.get("summary", last), end)


def kill_when(process: subprocess.Popen, ready, delay: float, over) -> bool:
    """SIGKILL ``process`` ``delay`` seconds after ``ready()`` first holds, or as soon as
    ``over()`` holds (the phase aimed at is ending: a slow machine shifts no kill out of
    it); False when the process ended first."""
    t0 = time.monotonic()
    while not ready():
        if process.poll() is not None:
            return False
        assert time.monotonic() - t0 < HANG
        time.sleep(0.0005)
    t0 = time.monotonic()
    while (left := delay - (time.monotonic() - t0)) > 0 and not over():
        if process.poll() is not None:
            return False
        time.sleep(min(left, 0.0005))
    process.send_signal(signal.SIGKILL)
    return process.wait(timeout=HANG) == -signal.SIGKILL


def phase(out: Path) -> str:
    """What a kill left: where in the run it struck."""
    if not (out / "config.json").exists():
        return "start (no run created)"
    n = len(records(out))
    if n == 0:
        return "first decision (run created, nothing heard)"
    if n < N:
        return f"steps (after {n} heard)"
    if not (out / "summary.json").exists():
        return "outputs (final checkpoint, table, summary)"
    return "outputs (written, exiting)"


def write_torn(out: Path) -> None:
    """What a kill in the middle of writing the checkpoint and the table leaves: their
    temporary files cut short (the renames that replace the real files never happened)."""
    checkpoint = out / "checkpoint.pt"
    data = checkpoint.read_bytes() if checkpoint.exists() else b"PK\x03\x04" * 1000
    (out / "checkpoint.pt.tmp").write_bytes(data[: len(data) // 2])
    (out / "steps.csv.tmp").write_text("step,candidate,ari_C\n1,4,0.")


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> tuple[Path, Timeline]:
    out = tmp_path_factory.mktemp("reference") / "whole"
    return out, timeline(out)


def trigger(target: str, rng: random.Random, times: Timeline, out: Path, pid: int):
    """When to kill: once ``ready()`` holds, after a delay drawn from the phase's length in
    the timed run, or when ``over()`` says the phase is ending."""
    heard = logged(out)
    step = (times.last - times.first) / (N - 1)  # seconds per step
    locked = functools.partial(holds_lock, out, pid)
    if target == "start":  # from the process's start: imports, checks
        return (lambda: True), rng.uniform(0.0, times.locked), locked
    if target in ("first decision", "replay"):  # from the lock: loading, replay, 1st decision
        more = (lambda: logged(out) > heard) if heard < N else (lambda: False)
        return locked, rng.uniform(0.0, times.first - times.locked), more
    if target == "steps":  # once 1 to 3 more observations are heard: inside the next step
        at = min(heard + rng.randint(1, 3), N)
        ready = lambda: locked() and logged(out) >= at  # noqa: E731
        return ready, rng.uniform(0, step), lambda: logged(out) > at
    # outputs: once the last observation is heard (the final checkpoint, table, summary)
    ready = lambda: locked() and logged(out) >= N  # noqa: E731
    done = (out / "summary.json").exists
    return ready, rng.uniform(0, times.summary - times.last), done


@pytest.mark.parametrize("every", [1, 3])
def test_killed_runs_resume_to_the_uninterrupted_run(tmp_path, reference, every):
    whole, times = reference
    rng = random.Random(SEED + every)
    out = tmp_path / "run"
    fresh = [*RUN, "--checkpoint-every", str(every), "--out", str(out)]
    kills: list[Kill] = []
    left_by = None  # the pid in the lock file a killed process left
    for k, target in enumerate([*TARGETS, "finish"]):
        args = ["--resume", str(out)] if (out / "config.json").exists() else fresh
        started = time.time()
        process = start(args, out, f"process{k}")
        said = tmp_path / f"run-process{k}.out"
        if target == "finish":
            assert process.wait(timeout=HANG) == 0, said.read_text()
        else:
            ready, delay, over = trigger(target, rng, times, out, process.pid)
            kill = Kill(target, delay)
            kill.landed = kill_when(process, ready, delay, over)
        if left_by is not None:  # the lock the last kill left was taken over, and said so
            assert f"left by process {left_by}, which is not running" in said.read_text()
            assert "taken over" in said.read_text()
        if target == "finish":
            break
        if kill.landed and (out / LOCK).exists():  # stale: it names the killed process
            assert (out / LOCK).read_text().strip() in ("", str(process.pid))
            left_by = process.pid
        else:
            left_by = None
        before = len(kills[-1].heard) if kills else 0
        kill.phase, kill.heard = phase(out), records(out)
        if kill.landed and kill.phase.startswith("steps") and len(kill.heard) == before:
            kill.phase += ", nothing new heard (loading, replaying or deciding)"
        tmp = out / "checkpoint.pt.tmp"
        if tmp.exists() and tmp.stat().st_mtime >= started:  # written by the killed process
            kill.phase += ", inside a checkpoint write"
        if target == "steps" and every == 3 and "planted" not in str(kills):
            write_torn(out)
            kill.phase += ", torn checkpoint and table files planted"
        kills.append(kill)
        if not kill.landed:
            assert process.returncode == 0, said.read_text()
        elif kill.phase.split(" ")[0] not in ("start", "outputs"):
            assert left_by == process.pid  # a run that had started held the lock
    final = records(out)
    assert [r["step"] for r in final] == list(range(1, N + 1))
    for kill in kills:  # heard before a kill: in the log, once, where it was
        assert final[: len(kill.heard)] == kill.heard, kill
    assert_same_run(out, whole)
    assert not (out / LOCK).exists()
    landed = [kill for kill in kills if kill.landed]
    report = "\n".join(f"{kill.target:>15} {kill.delay:6.3f}s -> {kill.phase}" for kill in landed)
    print(f"\n--checkpoint-every {every}: {len(landed)} kills landed ({times})\n{report}")
    assert len(landed) >= 5, report
    phases = {kill.phase.split(" ")[0] for kill in landed}
    assert {"start", "steps"} <= phases, report
