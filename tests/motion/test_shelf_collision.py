"""Links against the shelf: the primitive tests, and arm poses driven into the walls."""

from __future__ import annotations

import numpy as np

from staxbt.config import DEFAULT
from staxbt.motion.collision import PrimitiveBuilder, ShelfBox, ShelfCollider, shelf_boxes
from staxbt.motion.kinematics import OBJECT_LINKS, FetchArm
from staxbt.motion.tool import working_pose

WALL = [ShelfBox("wall", (0.40, -0.25, 0.0), (0.42, 0.25, 0.5))]


def _pose(x: float, y: float, z: float, yaw: float = 0.0) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    pose = np.eye(4)
    pose[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    pose[:3, 3] = (x, y, z)
    return pose


def _collider(build) -> ShelfCollider:
    builder = PrimitiveBuilder("link")
    build(builder)
    return ShelfCollider([builder.build()], WALL, margin=0.0)


def test_sphere_against_a_wall() -> None:
    collider = _collider(lambda b: b.sphere(np.eye(4), 0.05))
    assert collider.first_hit(_pose(0.36, 0, 0.2)[None]) == ("link", "wall")
    assert collider.first_hit(_pose(0.34, 0, 0.2)[None]) is None


def test_capsule_reaches_as_far_as_its_end_sphere() -> None:
    collider = _collider(lambda b: b.cylinder(np.eye(4), 0.02, 0.10, axis=0))
    assert collider.first_hit(_pose(0.29, 0, 0.2)[None]) == ("link", "wall")  # 0.29+0.12 > 0.4
    assert collider.first_hit(_pose(0.27, 0, 0.2)[None]) is None


def test_rotated_box_corner_touches_but_its_bounding_sphere_alone_does_not_decide() -> None:
    collider = _collider(lambda b: b.box(np.eye(4), (0.05, 0.01, 0.01)))
    # Turned 45 degrees its corner reaches 0.05*cos45 + 0.01*sin45 = 0.0424 in x.
    assert collider.first_hit(_pose(0.36, 0, 0.2, yaw=np.pi / 4)[None]) == ("link", "wall")
    assert collider.first_hit(_pose(0.355, 0, 0.2, yaw=np.pi / 4)[None]) is None
    # Along y it is only 0.01 thick: well clear although its bounding sphere touches.
    assert collider.first_hit(_pose(0.385, 0, 0.2, yaw=np.pi / 2)[None]) is None


def test_shelf_interior_is_free() -> None:
    boxes = shelf_boxes(DEFAULT.shelf, DEFAULT.sim.shelf_elevation)
    names = {b.name for b in boxes}
    assert {"floor", "ceiling", "left wall", "right wall", "back wall", "stand"} <= names
    assert sum(n.startswith("front frame") for n in names) == 4
    builder = PrimitiveBuilder("probe")
    builder.sphere(np.eye(4), 0.2)
    collider = ShelfCollider([builder.build()], boxes, DEFAULT.motion.collision_margin)
    assert collider.first_hit(_pose(0.0, 0.0, 0.25)[None]) is None
    assert collider.first_hit(_pose(0.0, 0.0, 0.33)[None])[1] == "ceiling"


def _solve(arm: FetchArm, position: tuple[float, float, float]) -> np.ndarray:
    for seed in arm.seeds():
        q = arm.ik(working_pose(position), seed)
        if q is not None:
            return q
    raise AssertionError(f"no IK for {position}")


def test_arm_driven_into_a_side_wall_is_detected(arm: FetchArm) -> None:
    # The tool fits beside the wall, the wrist behind it does not.
    for x, wall in ((0.38, "right wall"), (-0.38, "left wall")):
        hit = arm.shelf_contact(_solve(arm, (x, -0.1, 0.1)))
        assert hit is not None and hit[1] == wall


def test_arm_driven_into_the_ceiling_is_detected(arm: FetchArm) -> None:
    hit = arm.shelf_contact(_solve(arm, (0.0, -0.1, 0.45)))
    assert hit is not None and hit[1] == "ceiling"


def test_arm_in_the_middle_of_the_shelf_is_clear(arm: FetchArm) -> None:
    assert arm.shelf_contact(_solve(arm, (0.0, -0.1, 0.2))) is None


def _every_sphere_and_box(collider: ShelfCollider, poses: np.ndarray) -> tuple[str, str] | None:
    """The first touching (sphere, box) pair by brute force: every sphere against every box."""
    for i, (link, centre) in enumerate(zip(collider._sphere_link, collider._sphere_centres,
                                           strict=True)):
        c = poses[link][:3, :3] @ centre + poses[link][:3, 3]
        for k in range(len(collider.box_names)):
            gap = np.maximum(collider._lo[k] - c, 0.0) + np.maximum(c - collider._hi[k], 0.0)
            if np.linalg.norm(gap) < collider._sphere_radii[i] + collider.margin:
                return collider.link_names[link], collider.box_names[k]
    return None


def test_the_spheres_broad_phase_finds_what_testing_every_pair_finds(arm: FetchArm) -> None:
    # Random joints, near the shelf's walls and objects as well as clear of them: the links'
    # bounding spheres only skip what cannot touch, so the first contact is the same.
    rng = np.random.default_rng(3)
    boxes = list(shelf_boxes(DEFAULT.shelf, DEFAULT.sim.shelf_elevation)) + [
        ShelfBox("object", (x - 0.05, y - 0.05, 0.0), (x + 0.05, y + 0.05, 0.15))
        for x, y in rng.uniform((-0.35, -0.2), (0.35, 0.2), size=(6, 2))]
    collider = arm.object_collider(boxes)
    lo, hi = arm.limits.lower, arm.limits.upper
    hits = 0
    for _ in range(300):
        q = rng.uniform(lo, hi)
        poses = arm.poses_of(q, OBJECT_LINKS)
        expected = _every_sphere_and_box(collider, poses)
        assert collider._sphere_hit(poses) == expected
        hits += expected is not None
    assert 20 <= hits <= 280  # both kinds of pose were tried (29 touch)
