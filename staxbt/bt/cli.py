"""Command bodies for tree files: check one, or write the Groot2 model / node table.

Each prints one clear message per outcome (problems one per line, never a traceback) and
returns the process exit code — 0 when all is well, 2 when the user must fix something — so a
command-line entry point is a two-line wrapper::

    def check(args):  # staxbt/trees.py
        return main_check(args.tree, domain_registry())
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TextIO

from staxbt.bt.loader import analyse_tree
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
