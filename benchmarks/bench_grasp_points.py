"""Where the suction candidates' cups meet the true shelf: off the top face, or too high.

    python benchmarks/bench_grasp_points.py                       # 10 shelves, Fetch's pose
    python benchmarks/bench_grasp_points.py --shelves 20 --config configs/fetch_head.toml

On generated ten-object shelves (``--objects``), the first frame of the first-order robot
under ``--config`` (default: the Fetch's observation pose, carmine, RGB-D segmentation), every
suction candidate the generator proposes from the belief, its object resolved to the true one:
how many put the cup point (x, y) off the object's true top face, and the cup's height above
the true top (the belief's top where the cup stops): percentiles, and how many lie outside
the peer's bellows cup window (``fetch_sim.GRIP_TOLERANCE`` below to ``BELLOWS_STROKE`` above).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from staxbt.actions.generate import generate_actions
from staxbt.actions.planning import scene_from_belief
from staxbt.config import DEFAULT, Config
from staxbt.perception.belief import perceive
from staxbt.render.camera import Camera
from staxbt.render.renderer import visibility_for
from staxbt.robots.fetch.peer.fetch_sim import BELLOWS_STROKE, GRIP_TOLERANCE
from staxbt.robots.foss import FossRobot
from staxbt.world.generate import generate_scene, scene_seed
from staxbt.world.geometry import Prism

# The camera where the Fetch looks from (the base at [fetch] observe_y, the torso down, the
# head pointed at the shelf), as the peer's tf puts it, with the Fetch's perception.
FETCH_POSE = {"perception": {"segmentation": "rgbd"},
              "sensor": {"model": "carmine", "position": (0.02, 1.1320, 0.495), "tilt": 15.86}}


def on_face(p: Prism, x: float, y: float) -> bool:
    if p.circle:
        cx, cy = p.centre
        return (x - cx) ** 2 + (y - cy) ** 2 <= p.radius ** 2
    return p.x0 <= x <= p.x1 and p.y0 <= y <= p.y1


def measure(config: Config, objects: int, shelves: int, seed: int) -> tuple[int, int, list]:
    """(cups off the face, candidates, cup heights above the true top in m)."""
    camera = Camera.from_config(config.camera)
    off, total, heights = 0, 0, []
    for index in range(shelves):
        scene = generate_scene(objects, scene_seed(objects, seed, index), config,
                               visibility_for(config))
        robot = FossRobot(config, scene)
        belief = perceive(robot.observe(), config)
        for action in generate_actions(scene_from_belief(belief), config, camera):
            if not action.is_suction:
                continue
            true = scene.state.get(robot.resolve(action).object_id)
            total += 1
            if not on_face(true.prism, action.q[0], action.q[1]):
                off += 1
            else:
                heights.append(action.q[2] - true.top)
    return off, total, heights


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--config", type=Path, help="TOML overrides (default: the Fetch's pose)")
    parser.add_argument("--objects", type=int, default=10)
    parser.add_argument("--shelves", type=int, default=10)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    config = DEFAULT.with_overrides(**FETCH_POSE) if args.config is None \
        else Config.load(args.config)
    off, total, heights = measure(config, args.objects, args.shelves, args.seed)
    mm = 1000 * np.asarray(heights)
    outside = int(np.sum((mm < -1000 * GRIP_TOLERANCE) | (mm > 1000 * BELLOWS_STROKE)))
    print(f"{args.shelves} shelves of {args.objects} objects, config "
          f"{args.config or 'the Fetch observation pose (carmine, RGB-D)'}")
    print(f"cup point off the true top face: {off} of {total} suction candidates")
    print("cup height above the true top (mm), percentiles 1 / 5 / 25 / 50 / 75 / 95 / 99: "
          + " / ".join(f"{v:.1f}" for v in np.percentile(mm, [1, 5, 25, 50, 75, 95, 99])))
    print(f"outside the bellows cup's window [-{1000 * GRIP_TOLERANCE:g}, "
          f"+{1000 * BELLOWS_STROKE:g}] mm: {outside} of {len(mm)} on the face")


if __name__ == "__main__":
    main()
