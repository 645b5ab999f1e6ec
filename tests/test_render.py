"""The renderer against hand-computed depth, labels and visibility."""

from __future__ import annotations

import math

import numpy as np
import pytest

from staxbt.config import DEFAULT
from staxbt.render.renderer import render, render_state, shelf_background, target_visibility

from helpers import box, cyl, make_state, target_at

FX = FY = 277.0
CX, CY = 160.0, 120.0
CAM_Y, CAM_Z = 1.10, 0.25


def test_box_front_and_top_face_depth(camera):
    b = box("b", (0.10, 0.10, 0.20), (0.0, 0.05, 0.0))  # front face at y = 0.10
    r = render([b], [7], camera, DEFAULT.shelf)
    # Pixel (u=160, v=150): its ray reaches depth 1.0 at z = 0.25 - 30.5/277, inside the face.
    assert r.depth[150, 160] == pytest.approx(1.0, abs=1e-6)
    assert r.segmentation[150, 160] == 7
    # The top face at z = 0.20 is seen from above; row 135's ray meets z = 0.2 at depth
    # 0.05 * 277 / 15.5 = 0.8935 < 1.0 (in front of the face: not on the box) ... pick a row
    # whose ray meets z = 0.2 between depth 1.0 and 1.1 (the top face's y from 0.1 to 0.0).
    v = 133  # slope (133.5 - 120) / 277: z = 0.2 at depth 0.05 * 277 / 13.5 = 1.02593
    assert r.depth[v, 160] == pytest.approx(0.05 * FY / (v + 0.5 - CY), abs=1e-6)
    assert r.segmentation[v, 160] == 7


def test_cylinder_depth_matches_the_closed_form(camera):
    c = cyl("c", 0.05, 0.15, (0.2, 0.0, 0.0))
    r = render([c], [3], camera, DEFAULT.shelf)
    u, v = 109, 170
    s = -(u + 0.5 - CX) / FX  # x = s * t, y = 1.1 - t
    # (s t - 0.2)^2 + (1.1 - t)^2 = 0.05^2
    a, b, k = s * s + 1, -2 * (0.2 * s + 1.1), 0.2**2 + 1.1**2 - 0.05**2
    t = (-b - math.sqrt(b * b - 4 * a * k)) / (2 * a)
    z = CAM_Z - (v + 0.5 - CY) / FY * t
    assert 0 < z < 0.15
    assert r.depth[v, u] == pytest.approx(t, abs=1e-6)
    assert r.segmentation[v, u] == 3
    assert r.depth.dtype == np.float32


def test_empty_shelf_depth_back_wall_floor_and_front_panel(camera):
    depth, _ = shelf_background(camera, DEFAULT.shelf)
    assert depth[120, 160] == pytest.approx(1.35)  # back wall, straight ahead
    assert depth[0, 0] == pytest.approx(0.85)  # the front panel, outside the opening
    v = 200  # a floor pixel: z = 0 at depth 0.25 * 277 / 80.5
    assert depth[v, 160] == pytest.approx(0.25 * FY / (v + 0.5 - CY))


def test_nearer_object_wins_and_labels_follow_scene_order(camera):
    front = box("front", (0.1, 0.05, 0.2), (0.0, 0.15, 0.0))
    back = box("back", (0.2, 0.05, 0.2), (0.0, -0.1, 0.0))
    state = make_state([back, front])
    r = render_state(state, camera)
    assert r.segmentation[150, 160] == 2  # front, the second object
    assert r.depth[150, 160] == pytest.approx(CAM_Y - 0.175, abs=1e-6)
    assert set(np.unique(r.segmentation)) == {0, 1, 2, 3}  # target (label 3) visible


def test_visibility_of_a_half_hidden_target_is_one_half(camera):
    target = target_at(0.0, -0.10)  # x in [-0.03, 0.03], front at y = -0.07
    # A tall occluder right in front whose edge lies on the plane x = 0 through the camera:
    # it hides exactly the +x half of every row of the target's silhouette.
    occluder = box("occ", (0.2, 0.06, 0.2), (0.1, -0.035, 0.0))
    state = make_state([occluder], target=target)
    assert target_visibility(state, camera) == pytest.approx(0.5, abs=0.03)
    assert target_visibility(make_state([], target=target), camera) == 1.0
    wall = box("wall", (0.3, 0.05, 0.2), (0.0, 0.0, 0.0))
    assert target_visibility(make_state([wall], target=target), camera) == 0.0
