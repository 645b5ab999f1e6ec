"""What a behaviour-tree tick costs: the same trials through the tree and through the runner.

    python benchmarks/bench_tree.py [--scenes 20] [--objects 10]

Both run DARSS on foss over the same scenes (one core); the tree adds its ticks, the blackboard
and the node bookkeeping. Goal: <= 5 % more wall time than the episode runner.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import one_core

one_core()

from staxbt.bt.trial import run_tree_trial  # noqa: E402
from staxbt.config import DEFAULT  # noqa: E402
from staxbt.episode import run_trial  # noqa: E402
from staxbt.render.renderer import visibility_for  # noqa: E402
from staxbt.robots.foss import FossRobot  # noqa: E402
from staxbt.world.generate import generate_scenes  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--scenes", type=int, default=20)
    parser.add_argument("--objects", type=int, default=10)
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    scenes = generate_scenes(args.objects, args.scenes, 7, DEFAULT, visibility_for(DEFAULT))
    horizon = DEFAULT.horizon(args.objects)
    runner_s, tree_s, steps = [], [], 0
    for _ in range(args.rounds):  # alternate to share any drift of the machine
        start = time.perf_counter()
        for scene in scenes:
            steps += run_trial(scene, "darss", DEFAULT).steps
        runner_s.append(time.perf_counter() - start)
        start = time.perf_counter()
        for scene in scenes:
            run_tree_trial(FossRobot(DEFAULT, scene), DEFAULT, scene, horizon=horizon,
                           seed=scene.seed)
        tree_s.append(time.perf_counter() - start)
    runner, tree = min(runner_s), min(tree_s)
    print(f"{args.scenes} trials of {args.objects} objects, DARSS on foss, one core, best of "
          f"{args.rounds}: {steps // args.rounds} steps")
    print(f"episode runner : {runner:7.2f} s")
    print(f"behaviour tree : {tree:7.2f} s  ({100 * (tree - runner) / runner:+.1f} %)")


if __name__ == "__main__":
    main()
