"""The allocator setting every command applies (staxbt.memory)."""

from __future__ import annotations

import ctypes
import platform

import pytest

from staxbt.memory import keep_freed_memory


@pytest.mark.skipif(platform.libc_ver()[0] != "glibc", reason="a glibc setting")
def test_glibc_takes_the_settings_and_memory_still_comes_back():
    assert keep_freed_memory() is True
    assert keep_freed_memory() is True  # idempotent: each command's run_cli applies it
    libc = ctypes.CDLL(None)
    libc.malloc.restype = ctypes.c_void_p
    block = libc.malloc(8 << 20)  # under the new mmap threshold: from the heap, usable
    assert block
    ctypes.memset(block, 1, 8 << 20)
    libc.free(ctypes.c_void_p(block))
