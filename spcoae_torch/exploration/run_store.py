"""The output folder of a run: nothing a user recorded is lost.

- ``config.json``: how the run was made (to resume it);
- ``observations.jsonl``: every observation, appended and flushed to disk as it arrives;
- ``checkpoint.pt``: the explorer and filter state with the metric rows, written atomically
  (a temporary file renamed over the old one) every ``checkpoint_every`` steps;
- ``steps.csv``, ``summary.json``, ``final.png`` and ``tensorboard/`` at the end;
- ``lock``: the process id of the one process writing here (:meth:`RunFolder.lock`), while
  it runs.
"""

from __future__ import annotations

import csv
import json
import math
import os
import shutil
import time
import warnings
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from spcoae_torch.errors import UserError
from spcoae_torch.exploration.run_files import (
    TornLogWarning,
    read_checkpoint,
    read_log,
    rewrite_log,
    write_checkpoint,
)

try:
    import fcntl
except ImportError:  # not POSIX: the lock falls back on whether its pid is alive
    fcntl = None

CONFIG, LOG, CHECKPOINT, LOCK = "config.json", "observations.jsonl", "checkpoint.pt", "lock"
#: A lock file younger than this that holds no pid yet is being written by its holder.
LOCK_BEING_WRITTEN_S = 10.0
OUTPUTS = (CONFIG, LOG, CHECKPOINT, "steps.csv", "summary.json", "final.png", "tensorboard")


def to_json(value: Any) -> Any:
    """Plain JSON values from numpy/torch values (arrays become lists, paths strings)."""
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    if isinstance(value, torch.Tensor | np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Mapping):
        return {str(k): to_json(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [to_json(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


class RunLocked(UserError):
    """Another process is writing to the run folder (its pid is in the folder's lock file)."""


class StaleLockWarning(UserWarning):
    """A run folder's lock was left by a process that no longer runs (a crash, a kill): taken
    over."""


def _pid_alive(pid: int) -> bool:
    """Whether a process ``pid`` exists (one of another user counts as alive)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    except (OverflowError, ValueError):
        return False
    return True


def _read_pid(fd: int) -> int | None:
    """The pid written in the lock file open as ``fd`` (None: empty or not a pid)."""
    try:
        text = os.pread(fd, 64, 0).decode("ascii").strip()
        pid = int(text)
    except (OSError, UnicodeDecodeError, ValueError):
        return None
    return pid if pid > 0 else None


def _names(fd: int, path: Path) -> bool:
    """Whether ``path`` still names the file open as ``fd`` (not unlinked or replaced)."""
    try:
        here, there = os.fstat(fd), os.stat(path)
    except FileNotFoundError:
        return False
    return (here.st_dev, here.st_ino) == (there.st_dev, there.st_ino)


class RunLock:
    """The lock :meth:`RunFolder.lock` took; :meth:`release` (or leaving a ``with`` block)
    deletes the lock file. A process that dies without releasing it leaves a stale lock that
    the next process takes over."""

    def __init__(self, path: Path, fd: int) -> None:
        self.path, self._fd = path, fd

    @property
    def held(self) -> bool:
        return self._fd is not None

    def release(self) -> None:
        """Delete the lock file and let go of it (again: nothing)."""
        if self._fd is None:
            return
        try:
            if _names(self._fd, self.path):
                self.path.unlink()
        finally:
            os.close(self._fd)  # drops the flock
            self._fd = None

    def __enter__(self) -> RunLock:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


class RunFolder:
    """One run's output folder."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        if self.path.exists() and not self.path.is_dir():
            raise UserError(f"{self.path} is a file, not a run folder")

    def holds_a_run(self) -> bool:
        return (self.path / CONFIG).exists() or (self.path / LOG).exists()

    def create(self, config: Mapping[str, Any], *, overwrite: bool = False) -> None:
        """Start a new run here; refuses a folder holding another run unless ``overwrite``."""
        if self.holds_a_run():
            if not overwrite:
                raise UserError(
                    f"{self.path} holds another run: pass --resume {self.path} to continue "
                    "it or --overwrite to replace it"
                )
            for name in OUTPUTS:
                target = self.path / name
                if target.is_dir():
                    shutil.rmtree(target)
                elif target.exists():
                    target.unlink()
        self.path.mkdir(parents=True, exist_ok=True)
        self.write_json(CONFIG, config)

    def lock(self) -> RunLock:
        """Make this process the one writer of the (existing) folder, until released.

        The lock file ``lock`` is created atomically (``O_CREAT | O_EXCL``) and holds this
        process's pid; while the process runs it also holds an exclusive ``flock`` on it, which
        the system drops when the process dies however it dies (a kill, a power cut of the
        process). A lock file that nobody holds was left by a process that no longer runs: it
        is taken over with a :class:`StaleLockWarning`.

        Raises:
            RunLocked: another process holds the lock; the message names its pid.
        """
        path = self.path / LOCK
        for _ in range(100):  # only a lock released or replaced meanwhile makes it go round
            created = True
            try:
                fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o644)
            except FileExistsError:
                created = False
                try:
                    fd = os.open(path, os.O_RDWR)
                except FileNotFoundError:
                    continue  # released meanwhile: try to create it again
            try:
                held_by_us = self._hold(fd, path, created)
            except BaseException:
                os.close(fd)
                raise
            if held_by_us:
                return RunLock(path, fd)
            os.close(fd)
        raise RunLocked(f"{path}: could not take the lock (it keeps changing hands)")

    def _hold(self, fd: int, path: Path, created: bool) -> bool:
        """Take the lock through ``fd``; False: the file was released or replaced meanwhile."""
        holder = _read_pid(fd)
        if fcntl is not None:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                free = True
            except BlockingIOError:
                free = False
        else:
            young = time.time() - os.fstat(fd).st_mtime < LOCK_BEING_WRITTEN_S
            free = created or not (_pid_alive(holder) if holder is not None else young)
        if not free:
            holder = _read_pid(fd) or holder
            who = f"process {holder}" if holder is not None else "another process"
            raise RunLocked(
                f"{self.path} is in use: {who} is writing this run (lock file {path}, "
                f"holding pid {holder}); two writers would mix their steps. Wait for it to "
                f"finish or stop it (kill {holder}), then continue with "
                f"spcoae explore --resume {self.path}"
            )
        if not _names(fd, path):
            return False  # its holder released it between our open and our flock
        if not created:
            old = _read_pid(fd)
            if old is None:
                state = "a process that wrote no pid"
            elif _pid_alive(old):
                state = f"process {old}, which no longer holds it"
            else:
                state = f"process {old}, which is not running"
            warnings.warn(
                f"{path} was left by {state} (a crash or a kill): taken over by process "
                f"{os.getpid()}",
                StaleLockWarning,
                stacklevel=3,
            )
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode("ascii"), 0)
        os.fsync(fd)
        return True

    def config(self, *, resuming: bool = False) -> dict[str, Any]:
        """The run's ``config.json``; ``resuming``: the error says how to start it again."""
        try:
            return json.loads((self.path / CONFIG).read_text())
        except FileNotFoundError:
            never = " (it was stopped before it started: start it again without --resume)"
            raise UserError(
                f"{self.path} holds no run (no {CONFIG})"
                + (never if resuming and self.path.is_dir() else "")
            ) from None
        except json.JSONDecodeError as error:
            raise UserError(f"{self.path / CONFIG} is corrupt: {error}") from None

    # -- the observation log -----------------------------------------------------------------
    def append_observation(self, record: Mapping[str, Any]) -> None:
        """Append one record to the log and force it to disk."""
        with open(self.path / LOG, "a", encoding="utf-8") as handle:
            handle.write(json.dumps(to_json(record), ensure_ascii=False) + "\n")
            handle.flush()
            os.fsync(handle.fileno())

    def observations(self) -> list[dict[str, Any]]:
        """Every complete record of the log, checked (:func:`~.run_files.read_log`): a torn
        last line is left out with a :class:`~.run_files.TornLogWarning`.

        Raises:
            LogError: a damaged line before the last, or a record with a wrong field.
        """
        return read_log(self.path / LOG).records

    def truncate_log(self, keep: int) -> None:
        """Keep the first ``keep`` records: a torn tail is dropped from the file (rewritten
        atomically) before appending again; a clean log of at most ``keep`` records is left
        as it is."""
        path = self.path / LOG
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", TornLogWarning)  # observations() has said it
            contents = read_log(path)
        if path.exists() and (not contents.clean or keep < len(contents.lines)):
            rewrite_log(path, contents.lines[:keep])

    # -- checkpoints -------------------------------------------------------------------------
    def save_checkpoint(self, state: Mapping[str, Any]) -> None:
        """Write ``state`` atomically, as plain data only (:func:`~.run_files.plain_state`)."""
        write_checkpoint(self.path / CHECKPOINT, state)

    def load_checkpoint(self) -> dict[str, Any] | None:
        """The checkpoint, loaded with ``weights_only=True``; ``None`` when there is none.

        Raises:
            CheckpointError: a damaged file, not a checkpoint, or one holding objects.
        """
        path = self.path / CHECKPOINT
        if not path.exists():
            return None
        return read_checkpoint(path, self.path / LOG)

    # -- final outputs -----------------------------------------------------------------------
    def write_json(self, name: str, value: Any) -> None:
        tmp = self.path / (name + ".tmp")
        tmp.write_text(
            json.dumps(to_json(value), indent=2, ensure_ascii=False) + "\n", encoding="utf-8"
        )
        os.replace(tmp, self.path / name)

    def write_csv(
        self, name: str, rows: Iterable[Mapping[str, Any]], columns: Sequence[str]
    ) -> None:
        """Write a table atomically (a temporary file renamed over it: a kill mid-write
        leaves the old table or the new one, never half of one)."""
        tmp = self.path / (name + ".tmp")
        with open(tmp, "w", newline="", encoding="utf-8") as handle:
            writer = csv.DictWriter(handle, fieldnames=list(columns), extrasaction="ignore")
            writer.writeheader()
            for row in rows:
                writer.writerow({k: to_json(row.get(k)) for k in columns})
        os.replace(tmp, self.path / name)
