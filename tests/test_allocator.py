"""spcoae_torch/allocator.py: after ``retain_freed_memory`` a buffer of the planners' chunk size
(2²² float64 values, 32 MiB), freed and allocated again, comes from glibc's heap, not from a
fresh ``mmap`` (checked: a 30 MiB mmap threshold fails here); by default it is its own
``mmap`` every time, whose 8192 pages all fault in again. Read from glibc's own accounting
(``mallinfo2``: ``hblkhd``, the bytes in mmapped blocks) and the kernel's (``ru_minflt``,
minor page faults), each case in a fresh interpreter so the test process's allocator is not
the one measured. No timing. On the heap the pages are mostly already there, but not always
(a third such buffer faulted all its pages in again in 1 of 3 runs of a fresh CI clone, and
in 8 runs of seven buffers, 5 of the 40 after the first two did), so the heap's page faults are
not asserted."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from spcoae_torch import allocator

PROBE = """
import ctypes, resource, sys
import torch
from spcoae_torch.allocator import retain_freed_memory

class Info(ctypes.Structure):
    _fields_ = [(name, ctypes.c_size_t) for name in (
        "arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks", "fsmblks", "uordblks",
        "fordblks", "keepcost")]

libc = ctypes.CDLL(None)
libc.mallinfo2.restype = Info
applied = retain_freed_memory() if sys.argv[1] == "retain" else False
for _ in range(2):  # the heap grows to hold it (twice, here)
    chunk = torch.zeros(1 << 22, dtype=torch.float64)  # a planner chunk, 32 MiB
    del chunk
before, faults = libc.mallinfo2().hblkhd, resource.getrusage(resource.RUSAGE_SELF).ru_minflt
chunk = torch.zeros(1 << 22, dtype=torch.float64)  # the next one
faults = resource.getrusage(resource.RUSAGE_SELF).ru_minflt - faults
print(applied, libc.mallinfo2().hblkhd - before, faults)
"""
PAGES = (1 << 22) * 8 // 4096  # the buffer's 4 KiB pages: 8192


def probe(mode: str, **env: str) -> tuple[bool, int, int]:
    """``(applied, bytes newly in mmapped blocks, minor page faults)`` for the third buffer."""
    out = subprocess.run(
        [sys.executable, "-c", PROBE, mode],
        capture_output=True, text=True, check=True, env={**os.environ, **env},
    )  # fmt: skip
    applied, mapped, faults = out.stdout.split()
    return applied == "True", int(mapped), int(faults)


version = allocator.glibc_version()
needs_glibc = pytest.mark.skipif(
    version is None or version < (2, 35),
    reason=f"glibc >= 2.35 is what retain_freed_memory acts on (this C library: {version})",
)


@needs_glibc
def test_a_chunk_sized_buffer_comes_from_the_heap_once_retained():
    applied, mapped, _ = probe("retain")
    assert applied
    assert mapped < 1 << 20
    applied, mapped, faults = probe("default")  # glibc's own: each such buffer its own mmap
    assert not applied
    assert mapped >= 1 << 25
    assert faults >= PAGES


@needs_glibc
def test_spcoae_malloc_default_leaves_the_allocator_alone():
    applied, mapped, _ = probe("retain", SPCOAE_MALLOC="default")
    assert not applied
    assert mapped >= 1 << 25


@pytest.mark.parametrize("found", [None, (2, 31)])
def test_without_glibc_2_35_it_does_nothing(monkeypatch, found):
    monkeypatch.setattr(allocator, "glibc_version", lambda: found)
    monkeypatch.delenv(allocator.ENV_VAR, raising=False)
    assert allocator.retain_freed_memory() is False
