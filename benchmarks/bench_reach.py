"""What the Fetch arm can make of the actions the first-order model accepts, and why not.

    python benchmarks/bench_reach.py                 # 8 generated 10-object shelves
    python benchmarks/bench_reach.py --shelves 20 --objects 16

On each generated shelf (the benchmark's scenes, seed 0) every generated action of the initial
state that the guarded first-order model makes (not refused, not a blocked step) is planned from
home over every base station (``staxbt.robots.reach.reachable``, the truth's geometry, no other
objects: the arm's reach alone). It prints the share planned, by kind, and the planner's
refusals by the link they name: the **hand** (wrist, palm and tool, placed by the tool's path
alone: ``staxbt.motion.hand``) against the shelf, which the ``ReachFilter`` finds without IK
before ranking — how many of those it finds is printed too — and the rest (IK limits, branch
switches, the other links).
"""

from __future__ import annotations

import argparse
import time
from collections import Counter

from _common import single_threaded

single_threaded()  # before numpy loads

from staxbt.actions.generate import generate_actions  # noqa: E402
from staxbt.actions.planning import scene_from_state  # noqa: E402
from staxbt.config import DEFAULT  # noqa: E402
from staxbt.motion.collision import shelf_boxes  # noqa: E402
from staxbt.motion.hand import HAND_LINKS, path_samples  # noqa: E402
from staxbt.motion.path import tool_path  # noqa: E402
from staxbt.render.camera import Camera  # noqa: E402
from staxbt.render.renderer import visibility_for  # noqa: E402
from staxbt.robots.guarded import guarded_move  # noqa: E402
from staxbt.robots.reach import reachable, stations  # noqa: E402
from staxbt.world.generate import generate_scenes  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--shelves", type=int, default=8)
    parser.add_argument("--objects", type=int, default=10)
    args = parser.parse_args()
    config = DEFAULT
    camera = Camera.from_config(config.camera)
    hand = stations(config).arms[0].hand
    shelf = shelf_boxes(config.shelf, config.sim.shelf_elevation)
    kinds, planned, reasons = Counter(), Counter(), Counter()
    hand_refusals = found_by_filter = 0
    start = time.perf_counter()
    for scene in generate_scenes(args.objects, args.shelves, 0, config, visibility_for(config)):
        state = scene.state
        for action in generate_actions(scene_from_state(state), config, camera):
            executed, prediction = guarded_move(action, state, config)
            if not prediction.moved or prediction.status == "blocked":
                continue
            kinds[action.kind] += 1
            obj = state.get(action.object_id)
            failure = reachable(executed, obj, config)
            if failure is None:
                planned[action.kind] += 1
                continue
            is_hand = any(f"{link} hits the shelf" in failure.reason for link in HAND_LINKS)
            reasons["hand against the shelf" if is_hand else "IK and the other links"] += 1
            if is_hand:
                hand_refusals += 1
                tcps, _ = path_samples(tool_path(executed, obj, config), config.motion.ik_step)
                found_by_filter += hand.first_hit(tcps, shelf,
                                                  config.motion.collision_margin) is not None
    total = sum(kinds.values())
    print(f"{args.shelves} generated {args.objects}-object shelves, {total} actions the "
          f"guarded first-order model makes ({time.perf_counter() - start:.0f} s)")
    print(f"planned: {sum(planned.values())} of {total} "
          f"({100 * sum(planned.values()) / total:.1f} %)")
    for kind in sorted(kinds):
        print(f"  {kind}: {planned[kind]} of {kinds[kind]}")
    refused = total - sum(planned.values())
    print(f"refused: {refused}")
    for reason, count in reasons.most_common():
        print(f"  {reason}: {count}")
    print(f"the hand filter finds {found_by_filter} of the {hand_refusals} hand refusals "
          "without IK")


if __name__ == "__main__":
    main()
