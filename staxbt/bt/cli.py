"""Command bodies for tree files: check one, or write the Groot2 model / node table.

Each prints one clear message per outcome (problems one per line, never a traceback) and
returns the process exit code — 0 when all is well, 2 when the user must fix something — so a
command-line entry point is a two-line wrapper::

    def check(args):  # staxbt/trees.py
        return main_check(args.tree, domain_registry())
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import py_trees

from staxbt.bt.controls import TreeLogicError, halt, was_skipped
from staxbt.bt.loader import LoadedTree, NodeSource, TreeLoadError, analyse_tree, load_tree
from staxbt.bt.ports import PortError
from staxbt.bt.registry import NodeRegistry, node_table_markdown, tree_nodes_model

OK, USER_ERROR = 0, 2


def main_check(path: str | Path, registry: NodeRegistry, *, stdout: TextIO | None = None,
               stderr: TextIO | None = None) -> int:
    """Validate a tree file; print ``OK`` or each problem as ``FILE:LINE: what — what to do``."""
    stdout = stdout or sys.stdout
    stderr = stderr or sys.stderr
    analysis = analyse_tree(path, registry)
    for warning in analysis.warnings:
        print(f"warning: {warning}", file=stderr)
    if analysis.problems:
        for problem in analysis.problems:
            print(problem, file=stderr)
        count = len(analysis.problems)
        print(f"{analysis.file}: {count} problem{'s' if count > 1 else ''}; the tree was not "
              "loaded", file=stderr)
        return USER_ERROR
    print(f"OK: {analysis.file}: main tree '{analysis.main_tree_id}' is valid "
          f"({len(analysis.tree_ids)} trees)", file=stdout)
    return OK


def _write(text: str, out: str | Path | TextIO, what: str, stdout: TextIO,
           stderr: TextIO) -> int:
    if not isinstance(out, str | Path) or str(out) == "-":
        stream = stdout if isinstance(out, str | Path) else out
        stream.write(text)
        return OK
    try:
        Path(out).write_text(text, encoding="utf-8")
    except OSError as error:
        print(f"{out}: cannot write the {what} ({error.strerror}) — check the path",
              file=stderr)
        return USER_ERROR
    print(f"wrote the {what} to {out}", file=stdout)
    return OK


def main_model(registry: NodeRegistry, out: str | Path | TextIO, *,
               include_builtin: bool = False, stdout: TextIO | None = None,
               stderr: TextIO | None = None) -> int:
    """Write the Groot2 ``<TreeNodesModel>`` to a file path, ``"-"`` (stdout) or a stream."""
    text = tree_nodes_model(registry, include_builtin=include_builtin)
    return _write(text, out, "Groot2 node model", stdout or sys.stdout, stderr or sys.stderr)


def main_table(registry: NodeRegistry, out: str | Path | TextIO, *,
               include_builtin: bool = True, stdout: TextIO | None = None,
               stderr: TextIO | None = None) -> int:
    """Write the Markdown node table to a file path, ``"-"`` (stdout) or a stream."""
    text = node_table_markdown(registry, include_builtin=include_builtin)
    return _write(text, out, "node table", stdout or sys.stdout, stderr or sys.stderr)


# BT.CPP's names of the statuses; py_trees' INVALID is BT.CPP's IDLE.
_BTCPP_STATUS = {"SUCCESS": "SUCCESS", "FAILURE": "FAILURE", "RUNNING": "RUNNING",
                 "INVALID": "IDLE"}


def main_run(path: str | Path, builtin: NodeRegistry, domain: NodeRegistry, *,
             max_ticks: int = 100, period: float = 0.01, as_json: bool = False,
             blackboard: bool = False, stdout: TextIO | None = None,
             stderr: TextIO | None = None) -> int:
    """Tick a tree of built-in nodes with no robot, one tick as BT.CPP's ``tickExactlyOnce()``,
    until it stops RUNNING or ``max_ticks``; print the root's status and the tick count.

    The tree loads with ``domain`` (the staxbt nodes too), so a tree that uses one is refused
    with its line: those need a robot. Between two RUNNING ticks it waits ``period`` seconds,
    as BT.CPP's ``tickWhileRunning`` sleeps, so Sleep, Delay and Timeout see time pass.
    """
    stdout = stdout or sys.stdout
    stderr = stderr or sys.stderr
    py_trees.blackboard.Blackboard.clear()
    try:
        loaded = load_tree(path, domain)
    except TreeLoadError as error:
        print(error, file=stderr)
        return USER_ERROR
    needs_robot = _robot_nodes(loaded, builtin)
    if needs_robot:
        first = needs_robot[0]
        print(f"{first.file}:{first.line}: <{first.node_type}> is a staxbt node, which needs a "
              f"robot — 'trees run' ticks built-in nodes only; run the trial with python -m "
              f"staxbt.run --tree {path}", file=stderr)
        return USER_ERROR
    progress = _Progress()
    try:
        report = _tick_until_done(loaded, max_ticks, period, blackboard, progress)
    except (TreeLogicError, PortError) as error:
        where = (f"halting after tick {progress.ticks}" if progress.halting
                 else f"tick {progress.ticks + 1}")
        print(f"error at {where}: {error}", file=stderr)
        return USER_ERROR
    status, ticks = report["status"], report["ticks"]
    if as_json:
        print(json.dumps(report, default=str), file=stdout)
    else:
        print(f"{loaded.file}: {status} after {ticks} tick{'s' if ticks != 1 else ''}",
              file=stdout)
        for key, value in report.get("blackboard", {}).items():
            print(f"  {key} = {value!r}", file=stdout)
    return OK


@dataclass
class _Progress:
    ticks: int = 0
    halting: bool = False


def _tick_until_done(loaded: LoadedTree, max_ticks: int, period: float, blackboard: bool,
                     progress: _Progress) -> dict[str, Any]:
    status = "IDLE"
    while progress.ticks < max_ticks:
        if progress.ticks:
            time.sleep(period)
        loaded.tree.tick()
        progress.ticks += 1
        status = ("SKIPPED" if was_skipped(loaded.root)
                  else _BTCPP_STATUS[loaded.root.status.name])
        if status != "RUNNING":
            break
    report: dict[str, Any] = {"status": status, "ticks": progress.ticks}
    if blackboard:  # as the last tick left it, before the halt below runs _onHalted
        report["blackboard"] = {key.lstrip("/"): value for key, value
                                in sorted(py_trees.blackboard.Blackboard.storage.items())}
    progress.halting = True
    halt(loaded.root)  # what still runs, as BT.CPP's haltTree (its _onHalted included)
    return report


def _robot_nodes(loaded: LoadedTree, builtin: NodeRegistry) -> list[NodeSource]:
    """The tree's nodes that are not built in (staxbt's, which need a robot), by line."""
    sources = (loaded.source_of(node) for node in loaded.root.iterate())
    return sorted((s for s in sources if s.node_type != "SubTree" and s.node_type not in builtin),
                  key=lambda s: s.line)
