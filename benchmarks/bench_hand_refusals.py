"""How often the hand filter's refusals by a believed object are false, against the truth.

    python benchmarks/bench_hand_refusals.py                          # 5 shelves, exact frames
    python benchmarks/bench_hand_refusals.py --config configs/fetch_head.toml --shelves 1

DARSS runs on ``sim`` (generated 10-object shelves, seed 0; with ``--config`` the trial's own
default shelf, as ``python -m staxbt.run`` has it, when ``--shelves 1``). At every decision each
generated action that the ``ReachFilter`` refuses because the hand (wrist, palm, tool) would
meet a believed object (the estimates' outer prisms) is checked again against the true
objects: a **true** refusal meets a real object too, a **false** one only the estimate's
conservative outer prism. Refusals by the shelf are the same either way and not counted.
"""

from __future__ import annotations

import argparse
from collections import Counter
from pathlib import Path

from _common import single_threaded

single_threaded()  # before numpy loads

from staxbt.config import DEFAULT, Config  # noqa: E402
from staxbt.episode import pair, run_episode  # noqa: E402
from staxbt.motion.collision import ShelfBox  # noqa: E402
from staxbt.motion.hand import path_samples  # noqa: E402
from staxbt.motion.path import tool_path  # noqa: E402
from staxbt.perception.belief import Belief  # noqa: E402
from staxbt.policies.base import make_policy  # noqa: E402
from staxbt.render.renderer import visibility_for  # noqa: E402
from staxbt.robots.reach import ReachFilter, estimate  # noqa: E402
from staxbt.robots.sim import SimRobot  # noqa: E402
from staxbt.world.generate import generate_scene, generate_scenes, scene_seed  # noqa: E402


def _true_hit(robot: SimRobot, reach: ReachFilter, belief: Belief, action) -> bool:
    """Whether the hand meets a true object (the one the tool physically moves aside)."""
    moved = robot.resolve(action).object_id
    others = tuple(ShelfBox.of_prism(o.id, o.prism)
                   for o in robot.true_state().all_objects() if o.id != moved)
    segments = tool_path(action, estimate(belief, action.object_id), reach.config)
    tcps, _ = path_samples(segments, reach.config.motion.ik_step)
    tool = {("bluction_link", b.name) for b in others}
    return reach.hand.first_hit(tcps, others, reach.config.motion.collision_margin,
                                skip=tool) is not None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--config", type=Path)
    parser.add_argument("--shelves", type=int, default=5)
    args = parser.parse_args()
    config = Config.load(args.config) if args.config else DEFAULT
    visibility = visibility_for(config)
    scenes = ([generate_scene(10, scene_seed(10, 0, 0), config, visibility)]
              if args.shelves == 1 else generate_scenes(10, args.shelves, 0, config, visibility))
    counts: Counter = Counter()
    for scene in scenes:
        robot = SimRobot(config, scene)
        policy = make_policy("darss", config, robot.camera)
        reach = ReachFilter(config)
        rank = policy.rank

        def audited(belief: Belief, rank=rank, robot=robot, reach=reach, policy=policy):
            policy.reach = None
            candidates = policy.candidates(belief)
            for action in candidates:
                why = reach.why_not(belief, action)
                if why is None or "would hit" not in why or "shelf" in why:
                    continue
                counts["true" if _true_hit(robot, reach, belief, action) else "false"] += 1
            pair(policy, robot)
            return rank(belief)

        policy.rank = audited
        result = run_episode(robot, policy, config, config.horizon(scene.n_objects),
                             seed=scene.seed or 0)
        print(f"shelf seed {scene.seed}: {'success' if result.success else 'failure'} after "
              f"{result.steps} steps", flush=True)
    total = counts["true"] + counts["false"]
    print(f"refusals by a believed object: {total}; true {counts['true']}, false "
          f"{counts['false']} ({100 * counts['false'] / max(1, total):.0f} %)")


if __name__ == "__main__":
    main()
