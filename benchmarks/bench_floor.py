"""How crowded the generated shelves are: the share of the shelf floor the occluders cover
(their footprints' union, on a 1 mm grid: staxbt.world.generate.floor_cover) and the share of
objects that stand on another.

    python benchmarks/bench_floor.py

The paper gives no such figures for its shelves, so these describe ours and compare with
nothing.
"""

from __future__ import annotations

import numpy as np

from staxbt.config import DEFAULT
from staxbt.render.renderer import visibility_for
from staxbt.world.generate import floor_cover, generate_scenes
from staxbt.world.objects import FLOOR


def main(count: int = 100) -> None:
    print(f"generated shelves, {count} per object count (seed 0, the benchmark's scene sets):")
    for n in (6, 10, 16, 20):
        scenes = generate_scenes(n, count, 0, DEFAULT, visibility_for(DEFAULT))
        cover = [floor_cover(s.state) for s in scenes]
        stacked = [np.mean([s.state.support[o.id] != FLOOR for o in s.state.objects])
                   for s in scenes]
        print(f"  {n:2d} objects: floor covered {100 * np.mean(cover):4.1f} % "
              f"(min {100 * min(cover):4.1f}, max {100 * max(cover):4.1f}); objects stacked "
              f"{100 * np.mean(stacked):4.1f} %")


if __name__ == "__main__":
    main()
