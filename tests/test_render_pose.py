"""The ray caster from any camera pose: depth of known points, the level camera unchanged,
hand-computed depth from the Fetch's head camera, and whether a camera sees the opening."""

from __future__ import annotations

import math

import numpy as np
import pytest

from staxbt.config import DEFAULT
from staxbt.render.camera import (
    R_SHELF_CAMERA,
    Camera,
    _as_rotation,
    from_quaternion,
    opening_problem,
    opening_window,
    tilted,
)
from staxbt.render.raycast import cast_prism
from staxbt.render.renderer import render, render_state, state_labels, target_visibility
from staxbt.world.geometry import Prism

from helpers import box, generated

TOL = 1e-6  # m: float32 depth at about 1 m is good to 1e-7
SHELF = DEFAULT.shelf
LEVEL = Camera.from_config(DEFAULT.camera)
HEAD_TILT, HEAD_POSITION = 17.0, (0.0, 1.15, 0.55)  # the Fetch's head camera


def _posed(position, rotation) -> Camera:
    return Camera(LEVEL.width, LEVEL.height, LEVEL.fx, LEVEL.fy, LEVEL.cx, LEVEL.cy,
                  position, rotation)


HEAD = _posed(HEAD_POSITION, tilted(HEAD_TILT))
# Off to the right, turned 25 degrees back towards the shelf, pitched down 20 degrees.
_yaw = math.radians(25.0)
_YAWED = np.array([[math.cos(_yaw), -math.sin(_yaw), 0.0], [math.sin(_yaw), math.cos(_yaw), 0.0],
                   [0.0, 0.0, 1.0]]) @ np.array(tilted(20.0))
ASIDE = _posed((-0.35, 1.2, 0.45), _as_rotation(_YAWED))


def _on_prism(p: np.ndarray, prism: Prism) -> bool:
    """Whether ``p`` lies on the surface of ``prism`` (within TOL)."""
    x, y, z = p
    on_caps = min(abs(z - prism.z0), abs(z - prism.z1)) <= TOL
    if not prism.z0 - TOL <= z <= prism.z1 + TOL:
        return False
    if prism.circle:
        cx, cy = prism.centre
        r = math.hypot(x - cx, y - cy)
        return r <= prism.radius + TOL and (abs(r - prism.radius) <= TOL or on_caps)
    inside = (prism.x0 - TOL <= x <= prism.x1 + TOL) and (prism.y0 - TOL <= y <= prism.y1 + TOL)
    sides = min(abs(x - prism.x0), abs(x - prism.x1), abs(y - prism.y0), abs(y - prism.y1))
    return inside and (sides <= TOL or on_caps)


def _strictly_inside(p: np.ndarray, prism: Prism) -> bool:
    x, y, z = p
    if not prism.z0 + TOL < z < prism.z1 - TOL:
        return False
    if prism.circle:
        cx, cy = prism.centre
        return math.hypot(x - cx, y - cy) < prism.radius - TOL
    return prism.x0 + TOL < x < prism.x1 - TOL and prism.y0 + TOL < y < prism.y1 - TOL


def _on_shelf(p: np.ndarray) -> bool:
    """On the interior's walls, back, floor or ceiling, or on the front panel around the opening."""
    x, y, z = p
    w, d, h = SHELF.width / 2, SHELF.depth / 2, SHELF.height
    if abs(y - d) <= TOL:  # the opening's plane: the panel, outside the opening
        return abs(x) >= w - TOL or z <= TOL or z >= h - TOL
    interior = abs(x) <= w + TOL and -d - TOL <= y <= d + TOL and -TOL <= z <= h + TOL
    planes = min(abs(abs(x) - w), abs(y + d), abs(z), abs(z - h))
    return interior and planes <= TOL


@pytest.mark.parametrize("camera", [HEAD, ASIDE], ids=["head", "aside"])
def test_a_posed_cameras_depth_lands_on_the_surface_it_labels(camera: Camera) -> None:
    state = generated(16, 1, 11)[0].state
    r = render_state(state, camera)
    labels = state_labels(state)
    by_label = {labels[o.id]: o for o in state.all_objects()}
    assert len(set(np.unique(r.segmentation)) - {0}) >= 8  # most objects in view
    rng = np.random.default_rng(3)
    pixels = [tuple(p) for p in rng.integers((0, 0), r.depth.shape, size=(300, 2))]
    for label in np.unique(r.segmentation):  # and some of every label seen
        rows, cols = np.nonzero(r.segmentation == label)
        pixels += [(rows[i], cols[i]) for i in rng.integers(0, len(rows), 20)]
    rows, cols = np.array(pixels).T
    points = camera.unproject(r.depth.astype(float))[rows, cols]
    u, v, depth = camera.project(points)
    assert np.abs(u - (cols + 0.5)).max() < 1e-6
    assert np.abs(v - (rows + 0.5)).max() < 1e-6
    assert np.abs(depth - r.depth[rows, cols]).max() < TOL  # metres along the optical axis
    for p, label in zip(points, r.segmentation[rows, cols], strict=True):
        if label == 0:
            assert _on_shelf(p), p
        else:
            assert _on_prism(p, by_label[label].prism), (label, p)
        # The nearest surface: no object holds the point.
        assert not any(_strictly_inside(p, o.prism) for o in state.all_objects()), p


def test_the_level_rotation_renders_the_level_cameras_images_to_the_bit() -> None:
    rotated = _posed(LEVEL.position, _as_rotation(R_SHELF_CAMERA))
    assert rotated == LEVEL and rotated.level  # one spelling of level
    # The general path itself (a tilted camera's: projected windows, the y slab) with the
    # level rotation: the same numbers, since dy = -1 makes every step exact.
    general = _posed(LEVEL.position, None)
    object.__setattr__(general, "rotation", _as_rotation(R_SHELF_CAMERA))
    assert not general.level
    for scene in generated(16, 2, 11):
        want = render_state(scene.state, LEVEL)
        for camera in (rotated, general):
            got = render_state(scene.state, camera)
            for field in ("depth", "segmentation", "rgb"):
                assert np.array_equal(getattr(got, field), getattr(want, field)), field
            assert target_visibility(scene.state, camera) == target_visibility(scene.state,
                                                                                LEVEL)


def _head_direction(u: int, v: int) -> tuple[float, float, float]:
    """The head camera's centre ray through pixel (u, v), per unit depth, by hand: image right
    is shelf -x, image down is (0, sin a, -cos a), the optical axis (0, -cos a, -sin a)."""
    a = math.radians(HEAD_TILT)
    du = (u + 0.5 - LEVEL.cx) / LEVEL.fx
    dv = (v + 0.5 - LEVEL.cy) / LEVEL.fy
    return (-du, dv * math.sin(a) - math.cos(a), -dv * math.cos(a) - math.sin(a))


def test_the_head_camera_sees_a_box_front_and_top_at_the_hand_computed_depth() -> None:
    b = box("b", (0.20, 0.10, 0.20), (0.0, 0.05, 0.0))  # front face y = 0.1, top z = 0.2
    r = render([b], [7], HEAD, SHELF)
    px, py, pz = HEAD_POSITION
    u, v = 150, 150
    dx, dy, dz = _head_direction(u, v)
    t = (0.10 - py) / dy  # the ray meets the front plane here
    assert abs(px + dx * t) < 0.1 and 0 < pz + dz * t < 0.2  # ... inside the face
    assert r.depth[v, u] == pytest.approx(t, abs=TOL)
    assert r.segmentation[v, u] == 7
    hit = cast_prism(b.prism, HEAD)
    assert hit.face[v - hit.r0, u - hit.c0] == 3  # the front (+y) face, for shading
    # Row 120 passes above the front edge and comes down on the top face.
    u, v = 160, 120
    dx, dy, dz = _head_direction(u, v)
    assert pz + dz * (0.10 - py) / dy > 0.2
    t = (0.20 - pz) / dz
    assert 0.0 < py + dy * t < 0.1 and abs(px + dx * t) < 0.1
    assert r.depth[v, u] == pytest.approx(t, abs=TOL)
    assert r.segmentation[v, u] == 7
    assert hit.face[v - hit.r0, u - hit.c0] == 5  # the top


def test_the_head_camera_sees_the_back_wall_and_the_front_panel() -> None:
    r = render([], [], HEAD, SHELF)
    px, py, pz = HEAD_POSITION
    u, v = 160, 60  # through the opening onto the back wall y = -depth/2
    dx, dy, dz = _head_direction(u, v)
    t = (-SHELF.depth / 2 - py) / dy
    assert 0 < pz + dz * t < SHELF.height
    assert r.depth[v, u] == pytest.approx(t, abs=TOL)
    u, v = 5, 5  # above and beside the opening: the front panel, y = depth/2
    dx, dy, dz = _head_direction(u, v)
    t = (SHELF.depth / 2 - py) / dy
    assert abs(px + dx * t) > SHELF.width / 2 or pz + dz * t > SHELF.height
    assert r.depth[v, u] == pytest.approx(t, abs=TOL)


def test_opening_problem_names_the_corner_a_camera_cannot_see() -> None:
    assert opening_problem(LEVEL, SHELF) is None
    assert opening_problem(HEAD, SHELF) is None
    away = opening_problem(_posed(HEAD_POSITION, tilted(70.0)), SHELF)
    assert away is not None and "opening corner (x=-0.40, y=+0.25, z=0.00)" in away
    assert "320x240 image" in away and "\n" not in away
    close = opening_problem(_posed((0.0, 0.40, 0.25), None), SHELF)
    assert close is not None and "corner" in close and "outside the 320x240 image" in close
    behind = opening_problem(_posed((0.0, 0.40, 0.25), from_quaternion((0, 0, 1, 0))), SHELF)
    assert behind is not None and "behind the camera" in behind


@pytest.mark.parametrize("camera", [LEVEL, HEAD, ASIDE], ids=["level", "head", "aside"])
def test_a_cropped_camera_sees_what_the_same_pixels_of_the_whole_image_see(camera: Camera) -> None:
    rows, cols = slice(37, 201), slice(12, 290)
    part = camera.cropped(rows, cols)
    depth = np.random.default_rng(3).uniform(0.5, 1.5, (camera.height, camera.width))
    whole = camera.unproject(depth)
    assert np.array_equal(part.unproject(depth[rows, cols]), whole[rows, cols])
    u, v, d = camera.project(whole[rows, cols])
    pu, pv, pd = part.project(whole[rows, cols])
    assert np.allclose(pu, u - cols.start) and np.allclose(pv, v - rows.start)
    assert np.array_equal(pd, d)


@pytest.mark.parametrize("camera", [LEVEL, HEAD, ASIDE], ids=["level", "head", "aside"])
def test_every_object_pixel_lies_inside_the_openings_window(camera: Camera) -> None:
    # Perception segments and rectifies only this window: an object seen outside it is lost.
    rows, cols = opening_window(camera, SHELF, 0)
    inside = np.zeros((camera.height, camera.width), bool)
    inside[rows, cols] = True
    assert inside.mean() < 0.75  # the window leaves work out, or the test shows nothing
    for scene in generated(16, 10, 41) + generated(6, 10, 42):
        seen = render_state(scene.state, camera).segmentation > 0
        assert seen.any() and not (seen & ~inside).any()
