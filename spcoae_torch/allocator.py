"""Keep large freed buffers for reuse instead of handing them back to the kernel.

glibc's ``malloc`` serves every request of 32 MiB and more (its largest dynamic mmap threshold
on 64-bit Linux) with a fresh ``mmap`` and unmaps it on ``free``, so the next buffer of that
size faults each of its 4 KiB pages in again (zero-filled by the kernel). The planners size
their chunks to ``max_elements`` = 2²² values, 32 MiB in float64 (planners/base.py), so every
chunk's largest buffers take that path: on this project's 2-core machine ``torch.zeros`` of an
Experiment II chunk's pseudo-bags (``[20 670, 200]``, 33 MB) took 27 ms fresh and 2.9 ms
from the heap. :func:`retain_freed_memory` sets glibc's mmap threshold to
:data:`MMAP_THRESHOLD` and its trim threshold to :data:`TRIM_THRESHOLD` (``mallopt``), so
such buffers come from the heap and reuse its pages; the process then keeps up to the trim
threshold of freed memory. No value changes, only where the bytes live.

The command line (every ``spcoae`` command), the experiments' worker processes and the
benchmarks call it; a program using the library calls it once itself if it wants it.
``$SPCOAE_MALLOC=default`` leaves the allocator alone. Elsewhere than on glibc (macOS,
Windows, musl) it does nothing.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
from collections.abc import Callable

#: Requests below this are served from the heap (glibc's ``M_MMAP_THRESHOLD``).
MMAP_THRESHOLD = 64 << 20
#: Freed memory at the heap's top kept up to this (glibc's ``M_TRIM_THRESHOLD``).
TRIM_THRESHOLD = 128 << 20
#: The environment variable that turns it off (``default``).
ENV_VAR = "SPCOAE_MALLOC"
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3  # glibc's malloc.h


def retain_freed_memory() -> bool:
    """Raise glibc's mmap and trim thresholds (module docstring); ``True`` if they were set,
    ``False`` where ``$SPCOAE_MALLOC`` is ``default`` or the C library is not glibc."""
    if os.environ.get(ENV_VAR, "").strip().lower() == "default":
        return False
    mallopt = _glibc_mallopt()
    if mallopt is None:
        return False
    return bool(mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD)) and bool(
        mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD)
    )


def _glibc_mallopt() -> Callable[[int, int], int] | None:
    """glibc's ``mallopt``, or ``None`` where the C library is not glibc."""
    name = ctypes.util.find_library("c")
    if name is None:
        return None
    try:
        libc = ctypes.CDLL(name)
        libc.gnu_get_libc_version()  # only glibc has it
    except (OSError, AttributeError):
        return None
    mallopt = libc.mallopt
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    return mallopt
