"""The placement study's measures on a few points and lines (the full study is reach.main)."""

from __future__ import annotations

from staxbt.motion.kinematics import FetchArm
from staxbt.motion.reach import ShelfGrid, reachable_fraction, traversable_fraction


def test_default_grid_spans_the_shelf() -> None:
    grid = ShelfGrid.default()
    assert len(grid) == 15 * 12 * 9
    assert min(grid.zs) == 0.06 and max(grid.zs) < 0.40 + 1e-9


def test_the_middle_of_the_shelf_is_reachable(arm: FetchArm) -> None:
    grid = ShelfGrid((-0.2, 0.0, 0.2), (-0.15, 0.0, 0.15), (0.06, 0.18))
    assert reachable_fraction(arm, grid) == 1.0


def test_mid_lines_are_traversable_and_lines_at_shoulder_height_are_not(arm: FetchArm) -> None:
    assert traversable_fraction(arm, (-0.2, 0.0, 0.2), (0.10, 0.20, 0.30)) == 1.0
    # Near the shoulder's height (about 0.45 m above a floor 0.55 m up), in front of it, the
    # elbow cannot fold the wrist in close enough to bring the tool out of the shelf (see
    # assets/fetch/README.md); the side stations serve those lines.
    assert traversable_fraction(arm, (0.0,), (0.40, 0.45)) == 0.0
