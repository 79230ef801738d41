"""spcoae_torch/allocator.py: after ``retain_freed_memory`` a planner-chunk-sized buffer
(33 MB) comes from glibc's heap, not from its own ``mmap``; read from glibc's own accounting
(``mallinfo2``: ``hblkhd``, the bytes in mmapped blocks), each case in a fresh interpreter so
the test process's allocator is not the one measured. No timing."""

from __future__ import annotations

import ctypes.util
import os
import subprocess
import sys

import pytest

from spcoae_torch import allocator

PROBE = """
import ctypes, sys
import torch
from spcoae_torch.allocator import retain_freed_memory

class Info(ctypes.Structure):
    _fields_ = [(name, ctypes.c_size_t) for name in (
        "arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks", "fsmblks", "uordblks",
        "fordblks", "keepcost")]

libc = ctypes.CDLL(None)
libc.mallinfo2.restype = Info
applied = retain_freed_memory() if sys.argv[1] == "retain" else False
before = libc.mallinfo2().hblkhd
chunk = torch.zeros(20670, 200, dtype=torch.float64)  # an Experiment II chunk's bags, 33 MB
print(applied, libc.mallinfo2().hblkhd - before)
"""


def probe(mode: str, **env: str) -> tuple[bool, int]:
    """``(applied, bytes newly in mmapped blocks)`` while the 33 MB buffer is held."""
    out = subprocess.run(
        [sys.executable, "-c", PROBE, mode],
        capture_output=True, text=True, check=True, env={**os.environ, **env},
    )  # fmt: skip
    applied, mapped = out.stdout.split()
    return applied == "True", int(mapped)


def glibc_with_mallinfo2() -> bool:
    name = ctypes.util.find_library("c")
    if name is None:
        return False
    libc = ctypes.CDLL(name)
    return hasattr(libc, "gnu_get_libc_version") and hasattr(libc, "mallinfo2")


needs_glibc = pytest.mark.skipif(
    not glibc_with_mallinfo2(), reason="glibc >= 2.33 (mallinfo2) is needed to read its accounting"
)


@needs_glibc
def test_a_chunk_sized_buffer_comes_from_the_heap_once_retained():
    applied, mapped = probe("retain")
    assert applied
    assert mapped < 1 << 20
    applied, mapped = probe("default")  # glibc's own default: the buffer is its own mmap
    assert not applied
    assert mapped >= 33_000_000


@needs_glibc
def test_spcoae_malloc_default_leaves_the_allocator_alone():
    applied, mapped = probe("retain", SPCOAE_MALLOC="default")
    assert not applied
    assert mapped >= 33_000_000


def test_without_glibc_it_does_nothing(monkeypatch):
    monkeypatch.setattr(allocator.ctypes.util, "find_library", lambda name: None)
    monkeypatch.delenv(allocator.ENV_VAR, raising=False)
    assert allocator.retain_freed_memory() is False
