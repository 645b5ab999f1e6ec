"""How much of the shelf the arm reaches from its placement: the study behind the default.

Two measures, both with the tool in the working orientation (level, pointing into the shelf,
cup down) and every link clear of the shelf:

- **points**: the fraction of a grid of TCP positions inside the shelf (object-top heights,
  across the width, from the back to the front) that have an IK solution;
- **lines**: the fraction of straight tool lines along y, from the back of the shelf out to
  the entry pose in front of it, along which the arm can move continuously. Every action
  enters and leaves the shelf along such a line, and a suction action pulls its object out
  along one, so this is the measure that decides whether actions are feasible.

Run ``python -m staxbt.motion.reach`` for the numbers of the default placement (a minute).
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from staxbt.config import DEFAULT, Config
from staxbt.motion.kinematics import FetchArm
from staxbt.motion.path import entry_y
from staxbt.motion.tool import working_pose

Point = tuple[float, float, float]


@dataclass(frozen=True)
class ShelfGrid:
    """TCP positions in the shelf frame (m): x across, y back to front, z heights."""

    xs: tuple[float, ...]
    ys: tuple[float, ...]
    zs: tuple[float, ...]

    @classmethod
    def default(cls) -> ShelfGrid:
        """15 x 12 x 9 positions: |x| <= 0.35, y from -0.22 to 0.22, z from 0.06 to 0.38."""
        return cls(tuple(np.linspace(-0.35, 0.35, 15)), tuple(np.linspace(-0.22, 0.22, 12)),
                   tuple(np.arange(0.06, 0.401, 0.04)))

    def __len__(self) -> int:
        return len(self.xs) * len(self.ys) * len(self.zs)


def reachable_fraction(arm: FetchArm, grid: ShelfGrid) -> float:
    """Fraction of ``grid`` with a collision-free IK solution, each row along y seeded with
    its neighbour's solution and then with the arm's fixed seeds."""
    reached = 0
    for z, x in itertools.product(grid.zs, grid.xs):
        previous = None
        for y in grid.ys:
            q = _solve(arm, (x, y, z), arm.seeds(previous))
            if q is not None:
                reached += 1
                previous = q
    return reached / len(grid)


def traversable_fraction(arm: FetchArm, xs: Iterable[float], zs: Iterable[float],
                         config: Config = DEFAULT, step: float = 0.01) -> float:
    """Fraction of the tool lines at (x, z) that the arm follows without a break from the
    entry pose in front of the shelf to the back (y = -0.20 m)."""
    lines = list(itertools.product(xs, zs))
    ys = np.arange(entry_y(config), -0.2 - 1e-9, -step)
    return sum(_traversable(arm, x, z, ys) for x, z in lines) / len(lines)


def _traversable(arm: FetchArm, x: float, z: float, ys: np.ndarray) -> bool:
    for seed in arm.seeds():
        q = _solve(arm, (x, ys[0], z), [seed])
        if q is not None and _follows(arm, x, z, ys[1:], q):
            return True
    return False


def _follows(arm: FetchArm, x: float, z: float, ys: np.ndarray, q: np.ndarray) -> bool:
    """Whether warm-started IK follows the line through ``ys`` from ``q`` without a break."""
    for y in ys:
        nxt = _solve(arm, (x, y, z), [q])
        if nxt is None or np.max(np.abs(nxt - q)) > 0.25:
            return False
        q = nxt
    return True


def _solve(arm: FetchArm, position: Point, seeds: list[np.ndarray]) -> np.ndarray | None:
    for seed in seeds:
        q = arm.ik(working_pose(position), seed)
        if q is not None and arm.shelf_contact(q) is None:
            return q
    return None


def main() -> None:
    arm = FetchArm()
    p = arm.placement
    print(f"base at (x={p.x:.2f}, y={p.y:.2f}) m facing the opening, torso {p.torso:.3f} m, "
          f"shelf floor {arm.config.sim.shelf_elevation:.2f} m above the ground")
    grid = ShelfGrid.default()
    print(f"points reachable: {reachable_fraction(arm, grid):.3f} of {len(grid)}")
    xs, zs = np.linspace(-0.30, 0.30, 7), np.arange(0.02, 0.43, 0.04)
    print(f"lines traversable (entry to back): {traversable_fraction(arm, xs, zs):.3f} "
          f"of {len(xs) * len(zs)}")


if __name__ == "__main__":
    main()
