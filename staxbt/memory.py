"""The C allocator's settings for a process that perceives frame after frame.

Perception allocates and frees hundreds of image-sized arrays per frame (one 320x240 plane of
float64 is 600 KiB). By default glibc's malloc serves blocks that large with a fresh ``mmap``
each and hands freed heap back to the kernel at 128 KiB, so every such array faults its pages
in anew: on this project's 2-core VM about 5 ms of a level frame's 45 and 9 ms of a head
frame's 65 (``benchmarks/bench_allocator.py``). Keeping freed blocks for reuse removes that. It
costs only memory the process already used at its peak, and changes no result.
"""

from __future__ import annotations

import ctypes

# glibc's mallopt parameters (malloc.h).
_M_TRIM_THRESHOLD, _M_TOP_PAD, _M_MMAP_THRESHOLD = -1, -2, -3
# Blocks up to 32 MiB (a few whole frames) come from the heap; up to 128 MiB of freed heap is
# kept; the heap grows 16 MiB at a time.
_SETTINGS = ((_M_MMAP_THRESHOLD, 32 << 20), (_M_TRIM_THRESHOLD, 128 << 20),
             (_M_TOP_PAD, 16 << 20))


def keep_freed_memory() -> bool:
    """Have glibc's malloc keep freed image-sized blocks for reuse instead of returning them to
    the kernel. Whether it applied: False on a C library other than glibc (nothing changes)."""
    libc = ctypes.CDLL(None)
    if not hasattr(libc, "gnu_get_libc_version") or not hasattr(libc, "mallopt"):
        return False
    return all(libc.mallopt(param, value) == 1 for param, value in _SETTINGS)
