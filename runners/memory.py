"""Keep freed memory in the process instead of handing it back to the kernel.

glibc serves every allocation above its mmap threshold (at most 32 MB) with a
fresh ``mmap`` and unmaps it on free, so a tensor that size is page-faulted
in, zeroed by the kernel, at every step that makes it. The wide Cartpole cells
([2048]: [8192, 2048] float32 activations and gradients, 64 MB each) spend
much of an update doing that (bench/bench_roofline.py measures it). With
:func:`keep_freed_memory` tells glibc (``mallopt``) to take every block from
its heap and never trim it, so freed pages are reused. What is computed is
unchanged: torch aligns its CPU buffers to 64 bytes either way, and MKL's
pinned mode (``MKL_CBWR``, runners/numerics.py) does not depend on where a
buffer lies. The cost is that the process keeps its peak memory until it
exits. A sweep's job processes do it by default (``executor.keep_freed_memory``,
applied by sweep/worker.py); any other process that imports ``runners``
(``python -m runners``, a benchmark, a notebook) does it with
``SWEEP_KEEP_FREED_MEMORY=1``.
"""
from __future__ import annotations

import ctypes
import ctypes.util
import os

KEEP_ENV = "SWEEP_KEEP_FREED_MEMORY"
"""``1``: keep freed memory (:func:`keep_freed_memory` at import); unset or ``0``: glibc's defaults."""
_M_TRIM_THRESHOLD, _M_MMAP_MAX = -1, -4  # glibc's malloc.h
_NEVER_TRIM = 2 ** 31 - 1


def keep_freed_memory() -> bool:
    """No mmap for large blocks and no trimming of the heap, for the rest of
    this process. False where the C library is not glibc (nothing changed)."""
    name = ctypes.util.find_library("c")
    try:
        libc = ctypes.CDLL(name or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    return bool(mallopt(_M_MMAP_MAX, 0)) and bool(mallopt(_M_TRIM_THRESHOLD, _NEVER_TRIM))


def apply_from_env() -> bool:
    """:func:`keep_freed_memory` where ``SWEEP_KEEP_FREED_MEMORY=1``; whether it took effect."""
    value = os.environ.get(KEEP_ENV, "0").strip()
    return value == "1" and keep_freed_memory()
