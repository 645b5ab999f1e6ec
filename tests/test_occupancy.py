"""The geometric occupancy distribution: exact against the renderer, sound on real scenes."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from staxbt.config import DEFAULT
from staxbt.perception.belief import perceive
from staxbt.perception.objects import estimate_objects
from staxbt.perception.occupancy import history, occupancy_model
from staxbt.render.camera import Camera
from staxbt.render.renderer import target_visibility

from helpers import box, generated, make_state, observe, target_at

CAMERA = Camera.from_config(DEFAULT.camera)
MODEL = occupancy_model(DEFAULT, CAMERA)


def test_one_occluder_casts_the_shadow_geometry_predicts():
    """A 0.2 m wide, 0.2 m tall wall at the front: poses are possible only in its shadow."""
    wall = box("wall", (0.2, 0.04, 0.2), (0.1, 0.18, 0.0))  # front face at y = 0.2, depth 0.9
    hider = box("hider", (0.2, 0.04, 0.2), (-0.29, 0.18, 0.0))  # the target hides out of the way
    state = make_state([wall, hider], target=target_at(-0.29, 0.1))
    obs = observe(state)
    occ = MODEL.compute(obs.depth, [wall.prism, hider.prism])[1.0]
    gx, gy = np.meshgrid(MODEL.xs, MODEL.ys)
    right = gx > -0.1  # away from the hider's shadow
    # The wall spans slopes x / depth in [0, 0.2 / 0.9] (its front face is the silhouette). A
    # 6 cm cube hides when its nearest corners stay inside, and its top below the sightline.
    near = 1.1 - (gy + 0.03)
    inside = (gx - 0.03 > 0.0 + 1e-3 * near) & ((gx + 0.03) / near < 0.2 / 0.9 - 1e-3)
    assert occ.possible[inside & (gy < 0.1)].all()
    assert not occ.possible[right & ((gx - 0.03) / (near + 0.06) < -1e-3)].any()
    assert not occ.possible[right & ((gx + 0.03) / (near + 0.06) > 0.2 / 0.9 + 1e-3)].any()
    assert not occ.possible[right & (gy > 0.13 + 1e-6)].any()  # in front of or inside it
    cols = np.nonzero(occ.p1d[:200] > 0)[0]  # image left of the hider's shadow
    u_wall = np.sort(CAMERA.project(np.array([[0.0, 0.2, 0.1], [0.2, 0.2, 0.1]]))[0])
    assert u_wall[0] - 1 <= cols.min() and cols.max() <= u_wall[1] + 1  # the shadow's columns
    assert occ.p2d.sum() == pytest.approx(occ.p1d.sum())
    assert occ.p2d.max() <= 1.0


def test_possible_means_exactly_hidden_for_the_renderer():
    """The hidden test agrees with rendering the target at the pose, at random poses."""
    rng = np.random.default_rng(0)
    for scene in generated(12, 4, 7):
        state = scene.state
        obs = observe(state)
        xs, ys = rng.uniform(-0.37, 0.37, 150), rng.uniform(-0.22, 0.22, 150)
        for ratio in DEFAULT.occupancy.aspect_ratios:
            h = DEFAULT.target.width * ratio
            possible = MODEL.possible_at(xs, ys, ratio, obs.depth, [])
            for x, y, p in zip(xs, ys, possible, strict=True):
                t = dataclasses.replace(state.target, position=(x, y, 0.0), size=(0.06, 0.06, h))
                hidden = target_visibility(dataclasses.replace(state, target=t), CAMERA) == 0
                assert hidden == p


@pytest.mark.parametrize("n", [6, 10, 16, 20])
def test_the_true_target_pose_is_always_possible(n):
    for scene in generated(n, 15, 13):
        state = scene.state
        obs = observe(state)
        inner = [o.inner for o in estimate_objects(obs, DEFAULT)]
        x, y, _ = state.target.position
        assert MODEL.possible_at([x], [y], 1.0, obs.depth, inner)[0]
        occ = MODEL.compute(obs.depth, inner)[1.0]
        assert occ.n_possible > 0


def test_history_is_the_running_minimum():
    a, b = np.array([0.2, 0.5, 0.0]), np.array([0.3, 0.1, 0.4])
    first = history(None, a)
    assert np.array_equal(first.value, a) and first.value is not a
    assert np.array_equal(history(first, b).value, [0.2, 0.1, 0.0])


def test_a_partly_visible_target_collapses_the_distribution_onto_it():
    target = target_at(0.0, -0.10)
    occluder = box("occ", (0.2, 0.06, 0.2), (0.1, -0.035, 0.0))  # hides the +x half
    wall = box("wall", (0.2, 0.05, 0.2), (-0.25, 0.1, 0.0))  # another shadow elsewhere
    state = make_state([occluder, wall], target=target)
    belief = perceive(observe(state), DEFAULT)
    occ = belief.occupancy[1.0]
    assert occ.collapsed and occ.n_possible > 0
    cols = np.nonzero(occ.p1d > 0)[0]
    target_cols = np.nonzero(belief.target_mask.any(axis=0))[0]
    assert cols.min() >= target_cols.min() - 12 and cols.max() <= target_cols.max() + 12
    assert belief.visibility == pytest.approx(0.5, abs=0.03)


def test_distribution_shapes_and_normalisation():
    scene = generated(10, 1, 3)[0]
    belief = perceive(observe(scene.state), DEFAULT)
    for ratio, occ in belief.occupancy.items():
        assert occ.p2d.shape == (240, 320) and occ.p1d.shape == (320,)
        assert occ.possible.shape == MODEL.grid_shape
        assert np.allclose(occ.p2d.sum(axis=0), occ.p1d)
        sizes = MODEL.silhouette_pixels(ratio)[occ.possible.ravel()]
        expected = sizes.mean() if len(sizes) else 0.0  # the expected target pixel count
        assert occ.p2d.sum() == pytest.approx(expected)


def test_a_view_with_no_possible_pose_updates_like_any_other():
    # Depth far beyond the shelf everywhere: every pose would be seen, none is possible; the
    # column counts are still real numbers, so an incremental update (MCTSSS, REVEAL) adds to
    # them when a wall appears.
    wall = box("wall", (0.3, 0.04, 0.2), (0.0, 0.18, 0.0))
    with_wall = observe(make_state([wall], target=target_at(0.0, 0.0))).depth
    through = np.full_like(with_wall, 50.0)
    parent = MODEL.tables(1.0, MODEL.view(through), [])
    assert not parent.possible.any()
    assert parent.columns.dtype == np.float64 and not parent.columns.any()
    depth, cols = with_wall, np.arange(CAMERA.width)  # the whole frame changed
    updated = MODEL.updated(parent, MODEL.view(depth), cols, None, wall.prism)
    fresh = MODEL.tables(1.0, MODEL.view(depth), [wall.prism])
    assert updated.possible.any()
    assert np.array_equal(updated.possible, fresh.possible)
    assert np.array_equal(updated.columns, fresh.columns)


def _hidden_target_shelf():
    target = target_at(0.0, -0.10)
    occluder = box("occ", (0.2, 0.06, 0.2), (0.0, -0.035, 0.0))  # hides all of it
    state = make_state([occluder], target=target)
    obs = observe(state)
    assert not (obs.segmentation == obs.target_label).any()
    return state, obs, [occluder.prism]


def test_target_pixels_that_no_pose_explains_leave_the_distribution_uncollapsed():
    # A stray line of "target" pixels high on the back wall, where no target pose's silhouette
    # reaches (a rectified frame's hole taking the target's label did this): nothing is known
    # of the target from them, so the distribution is the one without them, and no bound on
    # the target's place keeps the actions off the shelf's floor.
    _, obs, inner = _hidden_target_shelf()
    stray = np.zeros(obs.depth.shape, bool)
    stray[20:26, 200] = True
    plain = MODEL.compute(obs.depth, inner)
    occupancy = MODEL.compute(obs.depth, inner, stray)
    assert occupancy[1.0].n_possible > 0  # (a taller target could not hide behind it)
    for ratio, occ in occupancy.items():
        assert not occ.collapsed
        assert np.array_equal(occ.possible, plain[ratio].possible)
        assert np.array_equal(occ.p1d, plain[ratio].p1d)
        assert MODEL.bound(occ) is None


def test_target_pixels_some_pose_explains_still_collapse_the_distribution():
    # The same shelf with the pixels where a hidden pose's silhouette would put them (behind
    # the occluder's top edge): they collapse onto the poses that cover them.
    state, obs, inner = _hidden_target_shelf()
    t = state.target.prism
    u, v, _ = CAMERA.project(np.array([(t.x0 + t.x1) / 2, (t.y0 + t.y1) / 2, t.z1 / 2]))
    seen = np.zeros(obs.depth.shape, bool)
    seen[int(v) - 1:int(v) + 2, int(u) - 1:int(u) + 2] = True
    occ = MODEL.compute(np.where(seen, 0.0, obs.depth), inner, seen)[1.0]
    assert occ.collapsed and 0 < occ.n_possible < MODEL.compute(obs.depth, inner)[1.0].n_possible
    bound = MODEL.bound(occ)
    assert bound is not None and bound.x0 <= t.x0 and t.x1 <= bound.x1
