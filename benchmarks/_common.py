"""Shared benchmark helpers: pin to one core and time a callable robustly."""

from __future__ import annotations

import os
import re
import statistics
import time
from collections.abc import Callable


def single_threaded() -> None:
    """Single-threaded numerical libraries: call before numpy is first imported (they read
    these once, when they load)."""
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")


_SET_UP = False


def one_core(keep_memory: bool = True) -> None:
    """Run on a single CPU core with single-threaded numerical libraries, and the allocator
    set as every ``python -m staxbt.<tool>`` sets it (``staxbt.memory``) unless not
    ``keep_memory`` (glibc's defaults, to measure what that setting is worth). The first call
    decides: a benchmark module imported by another one leaves its setting alone."""
    global _SET_UP
    if _SET_UP:
        return
    _SET_UP = True
    single_threaded()
    if keep_memory:
        from staxbt.memory import keep_freed_memory

        keep_freed_memory()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})


def per_second(fn: Callable[[], object], repeat: int, rounds: int = 5) -> float:
    """Best-of-rounds median rate (calls per second) of ``fn``."""
    rates = []
    for _ in range(rounds):
        start = time.perf_counter()
        for _ in range(repeat):
            fn()
        rates.append(repeat / (time.perf_counter() - start))
    return statistics.median(rates)


def trial_verdict(stdout: str, stderr: str = "", code: int = 0) -> tuple[bool, str, int]:
    """A ``python -m staxbt.run``'s output read: revealed, its verdict line, the steps it
    printed (RuntimeError when it printed no verdict)."""
    verdict = next((line for line in stdout.splitlines()
                    if line.startswith(("SUCCESS: ", "FAILURE: "))), None)
    if verdict is None:
        raise RuntimeError(f"no verdict (exit {code}):\n{stdout}{stderr}")
    steps = len(re.findall(r"^step +\d+: ", stdout, re.MULTILINE))
    return verdict.startswith("SUCCESS"), verdict, steps


def revealed(rows: list[dict]) -> str:
    """'trials | revealed (share) | median steps of those revealed' of trial rows (each with
    ``success`` and ``steps``), as the first cells of a Markdown table row."""
    won = [r for r in rows if r["success"]]
    median = statistics.median(r["steps"] for r in won) if won else float("nan")
    return f"| {len(rows)} | {len(won)} ({100 * len(won) / len(rows):.0f} %) | {median:g} |"
