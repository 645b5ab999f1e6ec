"""Where a sweep's independent tasks run: a local process pool, or a Ray cluster.

``local`` (the default, no Ray needed) is a process pool of ``workers`` on this machine.
``ray`` makes each item one Ray task, on a local Ray instance of ``workers`` CPUs or, with
``address``, on an existing cluster (``ray start --head`` / ``ray start --address``); results
come back as they finish. A task that raises, or whose worker process dies (killed, a node
lost), is run again, ``retries`` times; after that it comes back as :class:`Failed` with the
reason, so that no item is ever silently missing. Ray is the optional extra
``pip install -e '.[cluster]'``.
"""

from __future__ import annotations

import importlib
import multiprocessing
import re
import sys
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from typing import Any

EXECUTORS = ("local", "ray")
RETRIES = 2  # a Ray task that failed or was lost is run again this many times


@dataclass(frozen=True)
class Failed:
    """An item whose task failed for good, and why."""

    item: Any
    reason: str


class ExecutorError(RuntimeError):
    """The executor cannot run (Ray missing, or its cluster unreachable)."""


def run_tasks(fn: Callable[[Any], Any], items: list, workers: int,
              init: Callable[..., None] | None = None, init_args: tuple = (),
              executor: str = "local", address: str | None = None,
              retries: int = RETRIES) -> Iterator[Any]:
    """``fn(item)`` of every item, in the order they finish, each process set up once by
    ``init(*init_args)``; with ``ray``, a task lost for good is a :class:`Failed`."""
    if executor == "ray":
        yield from _ray(fn, items, workers, init, init_args, address, retries)
        return
    if executor != "local":
        raise ExecutorError(f"unknown executor {executor!r}: one of {', '.join(EXECUTORS)}")
    if workers <= 1 or len(items) <= 1:
        if init is not None:
            init(*init_args)
        yield from map(fn, items)
        return
    context = multiprocessing.get_context("fork" if sys.platform == "linux" else "spawn")
    with context.Pool(workers, init, init_args) as pool:
        yield from pool.imap_unordered(fn, items, chunksize=1)


# --- Ray ------------------------------------------------------------------------------------

_SET_UP: dict[str, bool] = {}  # in a Ray worker: the setups already run in this process


def _call(fn: Callable[[Any], Any], setup: tuple, token: str, item: Any) -> Any:
    """One task in a Ray worker: the sweep's setup once per process, then the item."""
    if token not in _SET_UP:
        init, init_args = setup
        if init is not None:
            init(*init_args)
        _SET_UP.clear()
        _SET_UP[token] = True
    return fn(item)


def _ray(fn: Callable[[Any], Any], items: list, workers: int, init, init_args: tuple,
         address: str | None, retries: int) -> Iterator[Any]:
    try:
        import ray
    except ImportError:
        raise ExecutorError("--executor ray needs Ray: pip install -e '.[cluster]'") from None
    started = not ray.is_initialized()
    if started:
        try:
            ray.init(address=address, num_cpus=None if address else workers,
                     include_dashboard=False, log_to_driver=False, configure_logging=False)
        except (ConnectionError, RuntimeError, ValueError) as exc:
            raise ExecutorError(f"cannot reach the Ray cluster at {address}: "
                                f"{str(exc).splitlines()[0]}") from None
    fn, init = _importable(fn), _importable(init)
    try:
        setup = ray.put((init, init_args))
        task = ray.remote(max_retries=retries, retry_exceptions=True)(_call)
        pending = {task.remote(fn, setup, setup.hex(), item): item for item in items}
        yield from _as_finished(ray, pending)
    finally:
        if started:
            ray.shutdown()


def _importable(fn: Callable | None) -> Callable | None:
    """``fn`` as its module, imported by name, has it. A function of ``__main__`` (a command
    run as ``python -m staxbt.bench``) would reach a Ray worker by value, each function with
    its own copy of the module's globals (a setup would fill one copy, the task read another);
    by name, the worker imports the module and both share it."""
    if fn is None or getattr(fn, "__module__", None) != "__main__":
        return fn
    spec = getattr(sys.modules["__main__"], "__spec__", None)
    if spec is None:  # a script, not a module: nothing to import it by
        return fn
    return getattr(importlib.import_module(spec.name), fn.__qualname__)


def _as_finished(ray, pending: dict) -> Iterable[Any]:
    while pending:
        ready, _ = ray.wait(list(pending), num_returns=1)
        ref = ready[0]
        item = pending.pop(ref)
        try:
            yield ray.get(ref)
        except ray.exceptions.RayError as exc:
            yield Failed(item, _reason(exc))


def _reason(exc: Exception) -> str:
    """One line: what ended a task for good (the task's own exception, if it raised one)."""
    cause = getattr(exc, "cause", None)
    shown = cause if isinstance(cause, Exception) else exc
    text = re.sub(r"\x1b\[[0-9;]*m", "", str(shown))  # Ray colours its messages
    first = next((line.strip() for line in text.splitlines() if line.strip()), "")
    return f"{type(shown).__name__}: {first}"[:200]
