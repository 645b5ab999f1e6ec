"""``python -m staxbt.trees``: check a behaviour tree, or write the node model for Groot2.

    python -m staxbt.trees check trees/stax_ray.xml
    python -m staxbt.trees model > staxbt_nodes.xml
    python -m staxbt.trees table
    python -m staxbt.trees run trees/examples/retry_counter.xml --json

``run`` ticks a tree of built-in nodes (controls, decorators, Script, Precondition,
SetBlackboard, Sleep, ...) with no robot, one tick as BT.CPP's ``tickExactlyOnce()``, and
prints the root's final status and the tick count.

Exit status: 0 when the tree is valid, 2 (with one line naming file, line and problem) if not.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from staxbt.bt.cli import main_check, main_model, main_run, main_table
from staxbt.bt.nodes import staxbt_registry
from staxbt.bt.registry import builtin_registry


def _positive(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def _seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of seconds") from None
    if not 0 <= value <= 10:
        raise argparse.ArgumentTypeError(f"must lie in 0..10 seconds, got {value}")
    return value


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m staxbt.trees", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    check = sub.add_parser("check", help="validate a tree before any tick")
    check.add_argument("file", type=Path)
    model = sub.add_parser("model", help="write the <TreeNodesModel> of the staxbt nodes")
    model.add_argument("--out", type=Path, help="file to write (default: standard output)")
    sub.add_parser("table", help="print the Markdown table of the staxbt nodes")
    run = sub.add_parser("run", help="tick a tree of built-in nodes, with no robot")
    run.add_argument("file", type=Path, help="a BehaviorTree.CPP v4 XML file of built-in nodes")
    run.add_argument("--max-ticks", type=_positive, default=100,
                     help="stop after this many ticks (default 100)")
    run.add_argument("--period", type=_seconds, default=0.01,
                     help="seconds between two RUNNING ticks (default 0.01, as BT.CPP's "
                          "tickWhileRunning)")
    run.add_argument("--json", action="store_true",
                     help='print {"status": ..., "ticks": ...} as JSON')
    run.add_argument("--blackboard", action="store_true",
                     help="also print the blackboard after the last tick")
    args = parser.parse_args(argv)
    registry = staxbt_registry(None)
    if args.command == "run":
        return main_run(args.file, builtin_registry(), registry, max_ticks=args.max_ticks,
                        period=args.period, as_json=args.json, blackboard=args.blackboard)
    if args.command == "check":
        return main_check(args.file, registry)
    if args.command == "model":
        return main_model(registry, args.out or "-")
    return main_table(registry, "-", include_builtin=False)


if __name__ == "__main__":
    sys.exit(main())
