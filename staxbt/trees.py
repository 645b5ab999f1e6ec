"""``python -m staxbt.trees``: check a behaviour tree, or write the node model for Groot2.

    python -m staxbt.trees check trees/stax_ray.xml
    python -m staxbt.trees model > staxbt_nodes.xml
    python -m staxbt.trees table

Exit status: 0 when the tree is valid, 2 (with one line naming file, line and problem) if not.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from staxbt.bt.cli import main_check, main_model, main_table
from staxbt.bt.nodes import staxbt_registry


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m staxbt.trees", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    check = sub.add_parser("check", help="validate a tree before any tick")
    check.add_argument("file", type=Path)
    model = sub.add_parser("model", help="write the <TreeNodesModel> of the staxbt nodes")
    model.add_argument("--out", type=Path, help="file to write (default: standard output)")
    sub.add_parser("table", help="print the Markdown table of the staxbt nodes")
    args = parser.parse_args(argv)
    registry = staxbt_registry(None)
    if args.command == "check":
        return main_check(args.file, registry)
    if args.command == "model":
        return main_model(registry, args.out or "-")
    return main_table(registry, "-", include_builtin=False)


if __name__ == "__main__":
    sys.exit(main())
