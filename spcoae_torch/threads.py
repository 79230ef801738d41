"""How many intra-op threads torch uses: a fixed number, or ``auto``, chosen before each
decision and update from what else is running on the machine.

torch's default, one OpenMP thread per core, is the fastest on a quiet machine and several
times slower when another process keeps a core busy: every parallel region waits for its
slowest thread, and one thread waits for a core (benchmarks/ ``--contention`` measures it;
the README's Performance section has the table). A robot runs SLAM, navigation and speech
beside the learner, so the ``auto`` policy looks, before each :meth:`Explorer.ask` and
:meth:`Explorer.tell`, at the number of runnable tasks the kernel reports now (the fourth
field of ``/proc/loadavg``, an instantaneous count, not the 1-minute average) and gives torch
the cores that no other task is running on, at least one. Where ``/proc/loadavg`` does not
exist it uses the 1-minute load average.

Results under ``auto`` are the same to rounding but not always to the bit: a reduction split
over two threads adds in another order than over one. Runs that must be bit-for-bit
reproducible (the experiments' workers, the tests) use a fixed number.

The policy comes from ``--threads N|auto`` on the command line, else from ``$SPCOAE_THREADS``,
else torch's own setting is left alone.
"""

from __future__ import annotations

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
    """Runnable tasks other than this one, now (``/proc/loadavg``'s ``running/total``, less
    the reading thread itself), or the rounded 1-minute load average where that file is
    missing."""
    try:
        with open("/proc/loadavg", encoding="ascii") as handle:
            running = int(handle.read().split()[3].split("/")[0])
        return max(0, running - 1)
    except (OSError, IndexError, ValueError):
        return round(os.getloadavg()[0]) if hasattr(os, "getloadavg") else 0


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
