"""Keep large freed buffers for reuse instead of handing them back to the kernel.

glibc's ``malloc`` serves every request of 32 MiB and more (its largest dynamic mmap threshold
on 64-bit Linux) with a fresh ``mmap`` and unmaps it on ``free``, and it trims the heap's top
once more than its trim threshold (twice the dynamic mmap threshold) is free there: either
way the next buffer faults its 4 KiB pages in again (zero-filled by the kernel). The planners
size their chunks to ``max_elements`` = 2²² values, 32 MiB in float64 (planners/base.py), and
a decision allocates and frees such chunks again and again. On this project's 2-core machine a
2²²-value float64 ``torch.zeros`` took about 30 ms each time (its own ``mmap``) and 3 ms once
served from the heap, and a decision at Experiment II scale took 65 000 to 98 000 minor page
faults (250 to 380 MB of zero-filled pages) by default and 0 to 5 773 once retained
(``resource.getrusage``'s ``ru_minflt`` around each of three decisions, the first included
by default; once retained the first took 27 662).

:func:`retain_freed_memory` sets glibc's mmap threshold to :data:`MMAP_THRESHOLD` and its trim
threshold to :data:`TRIM_THRESHOLD` (``mallopt``; either one also turns glibc's dynamic
thresholds off), so such buffers come from the heap and reuse its pages. No value changes,
only where the bytes live: the heap keeps up to the trim threshold free at its top, and
freed blocks inside it stay the process's as they always do (with more buffers on the heap,
more memory can stay held between decisions).

The command line (every ``spcoae`` command), the experiments' worker processes and the
benchmarks call it; a program using the library calls it once itself if it wants it.
``$SPCOAE_MALLOC=default`` leaves the allocator alone. It needs glibc 2.35 or later (earlier
versions refuse an mmap threshold above 32 MiB, and setting the trim threshold alone would
turn the dynamic mmap threshold off at its 128 KiB start); elsewhere (older glibc, macOS,
Windows, musl) it does nothing.
"""

from __future__ import annotations

import ctypes
import os

#: Requests below this are served from the heap (glibc's ``M_MMAP_THRESHOLD``).
MMAP_THRESHOLD = 64 << 20
#: Freed memory at the heap's top kept up to this (glibc's ``M_TRIM_THRESHOLD``).
TRIM_THRESHOLD = 128 << 20
#: The environment variable that turns it off (``default``).
ENV_VAR = "SPCOAE_MALLOC"
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3  # glibc's malloc.h


def retain_freed_memory() -> bool:
    """Raise glibc's mmap and trim thresholds (module docstring); ``True`` if they were set,
    ``False`` where ``$SPCOAE_MALLOC`` is ``default`` or the C library is not glibc >= 2.35."""
    if os.environ.get(ENV_VAR, "").strip().lower() == "default":
        return False
    version = glibc_version()
    if version is None or version < (2, 35):
        return False
    mallopt = ctypes.CDLL(None).mallopt
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    mapped = bool(mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD))
    trimmed = bool(mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD))
    return mapped and trimmed


def glibc_version() -> tuple[int, int] | None:
    """``(major, minor)`` of the process's glibc, or ``None`` where the C library is not glibc."""
    try:
        version = ctypes.CDLL(None).gnu_get_libc_version  # only glibc has it
    except (OSError, AttributeError):
        return None
    version.restype = ctypes.c_char_p
    major, minor = version().decode().split(".")[:2]
    return int(major), int(minor)
