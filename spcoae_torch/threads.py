"""How many intra-op threads torch uses: a fixed number, or ``auto``, chosen before each
decision and update from what else is running on the machine.

torch's default, one OpenMP thread per core, is the fastest on a quiet machine and several
times slower when another process keeps a core busy: every parallel region waits for its
slowest thread, and one thread waits for a core (benchmarks/ ``--contention`` measures it;
the README's Performance section has the table). A robot runs SLAM, navigation and speech
beside the learner, so the ``auto`` policy looks, before each :meth:`Explorer.ask` and
:meth:`Explorer.tell`, at the number of runnable tasks the kernel reports now (the fourth
field of ``/proc/loadavg``, an instantaneous count, not the 1-minute average) less this
process's own runnable threads, and gives torch the cores that no other task is running on,
at least one. Where ``/proc/loadavg`` does not
exist it uses the 1-minute load average.

Results under ``auto`` are the same to rounding but not always to the bit: a reduction split
over two threads adds in another order than over one. Runs that must be bit-for-bit
reproducible (the experiments' workers, the tests) use a fixed number.

The policy comes from ``--threads N|auto`` on the command line, else from ``$SPCOAE_THREADS``,
else torch's own setting is left alone.
"""

from __future__ import annotations

import glob
import os
from dataclasses import dataclass

import torch

from spcoae_torch.errors import UserError

#: The environment variable read when ``--threads`` is not given.
ENV_VAR = "SPCOAE_THREADS"


@dataclass(frozen=True)
class ThreadPolicy:
    """``threads``: a fixed count (>= 1), or ``None`` for ``auto``."""

    threads: int | None

    def choose(self) -> int:
        """The threads to use now: the fixed count, or the cores no other task runs on."""
        if self.threads is not None:
            return self.threads
        cores = os.cpu_count() or 1
        return max(1, min(cores, cores - busy_elsewhere()))

    def apply(self) -> int:
        """Set torch's intra-op threads to :meth:`choose` (only when it changes); returns it."""
        threads = self.choose()
        if torch.get_num_threads() != threads:
            torch.set_num_threads(threads)
        return threads


def busy_elsewhere() -> int:
    """Runnable tasks of other processes, now: ``/proc/loadavg``'s ``running/total`` less this
    process's own runnable threads (the reading thread, and torch's OpenMP workers, which spin
    for a while after each parallel region and would otherwise count as another process's
    load); where ``/proc`` is missing, the rounded 1-minute load average. The own threads are
    read just before and just after the load, and the fewer of the two taken: a worker that
    wakes between the two reads is not taken from another process's count."""
    own = own_running()
    try:
        with open("/proc/loadavg", encoding="ascii") as handle:
            running = int(handle.read().split()[3].split("/")[0])
    except (OSError, IndexError, ValueError):
        return round(os.getloadavg()[0]) if hasattr(os, "getloadavg") else 0
    return max(0, running - min(own, own_running()))


def own_running() -> int:
    """This process's threads in state R (``/proc/self/task/*/stat``), at least 1: the one
    reading."""
    count = 0
    for stat in glob.glob("/proc/self/task/*/stat"):
        try:
            with open(stat, encoding="ascii", errors="replace") as handle:
                text = handle.read()
        except OSError:  # the thread ended meanwhile
            continue
        count += text[text.rindex(")") + 2 : text.rindex(")") + 3] == "R"
    return max(1, count)


def parse_threads(value: str | int, source: str = "--threads") -> ThreadPolicy:
    """``auto`` or a positive integer (``source`` names where it came from in the error)."""
    if isinstance(value, str) and value.strip().lower() == "auto":
        return ThreadPolicy(None)
    try:
        threads = int(value)
    except (TypeError, ValueError):
        raise UserError(f"{source} must be a positive integer or 'auto', got {value!r}") from None
    if threads < 1:
        raise UserError(f"{source} must be a positive integer or 'auto', got {value!r}")
    return ThreadPolicy(threads)


#: The process's policy (:func:`configure`); ``None``: torch's own setting is left alone.
_policy: ThreadPolicy | None = None


def configure(value: str | int | None = None) -> ThreadPolicy | None:
    """Set the process's policy from ``value`` (``--threads``), else ``$SPCOAE_THREADS``, else
    none; applies it once now and returns it."""
    global _policy
    if value is not None:
        _policy = parse_threads(value)
    elif os.environ.get(ENV_VAR, "").strip():
        _policy = parse_threads(os.environ[ENV_VAR], f"${ENV_VAR}")
    else:
        _policy = None
    if _policy is not None:
        _policy.apply()
    return _policy


def apply() -> None:
    """Apply the process's policy (before a decision or an update); nothing without one."""
    if _policy is not None and _policy.threads is None:
        _policy.apply()
