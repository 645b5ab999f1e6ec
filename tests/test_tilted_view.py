"""Perception from the Fetch's head camera agrees with perception at the level pose.

The same generated shelves are perceived twice with exact frames and the simulator's
segmentation: from the level camera (the design's view) and from the head camera (position
(0, 1.15, 0.55), tilted 17 degrees down: config.CAMERA_POSES["head"]), whose frames perception
rectifies into the level view (staxbt.perception.rectify). The two beliefs must see the same
objects, place them consistently and spread the target's occupancy alike; and rectifying an
exact head frame must reproduce the level render's labels and depth where it draws them.

The bounds were measured first (the numbers are in the comments): on these 10 shelves of 10
objects (helpers.generated(10, 10, 21)) and, for spread, on 60 (seeds 21 and 5, 30 each).
"""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np
import pytest

from staxbt.config import CAMERA_POSES, DEFAULT
from staxbt.perception.belief import Belief, perceive
from staxbt.perception.rectify import rectify
from staxbt.render.camera import Camera
from staxbt.render.observation import Observation, observe_state
from staxbt.world.geometry import Prism

from helpers import box, generated, make_state, target_at

HEAD_CONFIG = DEFAULT.with_overrides(sensor=CAMERA_POSES["head"])
LEVEL = Camera.from_config(DEFAULT.camera)
HEAD = Camera.sensing(HEAD_CONFIG.camera, HEAD_CONFIG.sensor)
SCENES = 10


@lru_cache(maxsize=1)
def _perceived() -> tuple[tuple[object, Observation, Observation, Belief, Belief], ...]:
    """Per shelf: the scene, its exact level and head frames, and the belief from each."""
    out = []
    for scene in generated(10, SCENES, 21):
        level = observe_state(scene.state, LEVEL)
        head = observe_state(scene.state, HEAD)
        out.append((scene, level, head, perceive(level, DEFAULT), perceive(head, HEAD_CONFIG)))
    return tuple(out)


def _shared(a: Belief, b: Belief) -> list[str]:
    return sorted({o.id for o in a.objects} & {o.id for o in b.objects})


def test_the_frames_are_the_two_poses() -> None:
    assert LEVEL.level and not HEAD.level
    assert HEAD.position == (0.0, 1.15, 0.55)
    for _, level, head, from_level, from_head in _perceived():
        assert level.camera == LEVEL and head.camera == HEAD
        assert from_level.delivered is None  # perceived as it came
        assert from_head.delivered is head and from_head.observation.camera == LEVEL


def test_both_poses_see_every_object_the_level_view_sees_well() -> None:
    # Measured: no object with >= 200 px in the level view (5 to 10 per shelf) is missing
    # from the head camera's belief on any of 60 shelves; the head camera, looking down over
    # the front objects, sees one more object on 4 of the 60 (1 of these 10), which is allowed.
    for scene, level, _, from_level, from_head in _perceived():
        pixels = {oid: int((level.segmentation == label).sum())
                  for label, oid in level.labels.items()}
        well_seen = {o.id for o in from_level.objects if pixels[o.id] >= 200}
        assert well_seen, scene.seed
        assert well_seen <= {o.id for o in from_head.objects}, scene.seed


def _tv(p: np.ndarray, q: np.ndarray) -> float:
    """Total-variation distance of two 1-D distributions (each normalised)."""
    return 0.5 * float(np.abs(p / p.sum() - q / q.sum()).sum())


def test_the_target_occupancy_agrees_between_the_poses() -> None:
    # Total variation of the two normalised p_target (1-D over the level view's columns), on
    # the shelves where neither belief sees a target pixel (5 of these 10; 45 of 60): measured
    # 0.115, 0.128, 0.165, 0.222, 0.401 (60 shelves: median 0.22, max 0.40). Where the
    # rectified head frame shows target pixels (which it should not: see the xfail below) the
    # head's occupancy gathers round them: 0.54 to 0.85 here (to 0.97 on 60). Both beliefs
    # leave the true target's column possible on all 60.
    distances = []
    for scene, _, _, from_level, from_head in _perceived():
        t = scene.state.target.prism
        u, _, _ = LEVEL.project(np.array([(t.x0 + t.x1) / 2, (t.y0 + t.y1) / 2, t.z1 / 2]))
        for belief in (from_level, from_head):  # both leave the true target possible
            assert belief.p_target[int(u)] > 0, scene.seed
        if not from_level.target_seen and not from_head.target_seen:
            distances.append(_tv(from_level.p_target, from_head.p_target))
    assert len(distances) >= 4
    assert max(distances) <= 0.45, distances


def _inside(obs: Observation, labels: list[int], px: int = 2) -> np.ndarray:
    """Pixels at least ``px`` pixels inside the silhouette of one of ``labels`` in ``obs``."""
    kernel = np.ones((2 * px + 1, 2 * px + 1), np.uint8)
    out = np.zeros(obs.segmentation.shape, bool)
    for label in labels:
        out |= cv2.erode((obs.segmentation == label).astype(np.uint8), kernel).astype(bool)
    return out


@pytest.mark.parametrize("y", [0.05, 0.10, 0.15])
def test_a_box_in_front_of_the_target_hides_it_in_the_rectified_head_frame(y: float) -> None:
    # The head camera samples the box's front face in rows about 4 mm apart, the level view
    # in 3 mm: points of the target behind it land between the face's samples. Until rectify()
    # took them for gaps of the nearer surface, 12, 14 and 36 target pixels showed inside the
    # box's silhouette here (y = 0.05, 0.10, 0.15; measured); now 2, 0 and 4, where a gap
    # row of the face crosses a gap column (a hole there, which the look-up in the source
    # image fills from the ray that grazes the face's edge).
    state = make_state([box("front", (0.12, 0.04, 0.12), (0.0, y, 0.0))],
                       target=target_at(0.0, -0.12))
    level, head = observe_state(state, LEVEL), observe_state(state, HEAD)
    assert not (level.segmentation == level.target_label).any()  # the level view sees none
    drawn = rectify(head, head.segmentation, LEVEL)
    target = drawn.segmentation == head.target_label
    front = [label for label, oid in level.labels.items() if oid == "front"]
    assert (target & _inside(level, front)).sum() <= 4


def test_no_rectified_target_pixel_lies_inside_another_objects_silhouette() -> None:
    # On these 10 shelves (and on 60): no target pixel of the rectified exact head frame lies
    # 2 px or more inside another object's silhouette in the level render; before points
    # behind a surface on both sides were taken for gaps, 5 of the 10 had such pixels (82
    # pixels; 15 of 60, 127 pixels).
    for scene, level, head, _, _ in _perceived():
        drawn = rectify(head, head.segmentation, LEVEL)
        others = [label for label in level.labels if label != level.target_label]
        shown = (drawn.segmentation == head.target_label) & _inside(level, others)
        assert not shown.any(), (scene.seed, int(shown.sum()))


@pytest.mark.xfail(strict=True, reason=(
    "a top face's far edge: the head camera sees the back of a low object's top face over "
    "what stands in front of it, and a point of it lands in the level view's pixel above the "
    "face's last row, up to half a pixel off the ray that passes over the face: measured on 1 "
    "of these 10 shelves (26 px in one row, the target's), 3 of 60 (46 px)"))
def test_the_rectified_head_frame_shows_no_target_pixel_the_level_view_hides() -> None:
    for scene, level, head, _, _ in _perceived():
        drawn = rectify(head, head.segmentation, LEVEL)
        target = level.target_label
        shown = (drawn.segmentation == target) & (level.segmentation != target)
        assert not shown.any(), (scene.seed, int(shown.sum()))


def _centre_inside(inner: Prism, outer: Prism) -> bool:
    x, y = (inner.x0 + inner.x1) / 2, (inner.y0 + inner.y1) / 2
    if outer.circle:
        cx, cy = (outer.x0 + outer.x1) / 2, (outer.y0 + outer.y1) / 2
        return bool(np.hypot(x - cx, y - cy) <= (outer.x1 - outer.x0) / 2 + 1e-9)
    return outer.x0 - 1e-9 <= x <= outer.x1 + 1e-9 and outer.y0 - 1e-9 <= y <= outer.y1 + 1e-9


def _holds(outer: Prism, p: Prism, tol: float = 1e-6) -> bool:
    """Whether ``outer`` contains the true prism ``p`` (footprint and top)."""
    return (outer.x0 <= p.x0 + tol and outer.x1 >= p.x1 - tol and outer.y0 <= p.y0 + tol
            and outer.y1 >= p.y1 - tol and outer.z1 >= p.z1 - tol)


def test_each_poses_certain_footprint_lies_inside_the_others_outer_prism() -> None:
    # Over the 97 objects both beliefs see on these shelves (584 on 60 shelves): the level
    # estimate's inner footprint centre lies inside the head estimate's outer prism for
    # 97 of 97 (584 of 584), the head's inside the level's for 96 of 97 (577 of 584).
    level_in_head, head_in_level = [], []
    for _, _, _, from_level, from_head in _perceived():
        for oid in _shared(from_level, from_head):
            a, b = from_level.object(oid), from_head.object(oid)
            level_in_head.append(_centre_inside(a.inner, b.outer))
            head_in_level.append(_centre_inside(b.inner, a.outer))
    assert len(level_in_head) >= 80
    assert np.mean(level_in_head) >= 0.95, np.mean(level_in_head)
    assert np.mean(head_in_level) >= 0.95, np.mean(head_in_level)


def test_outer_prisms_hold_the_true_objects() -> None:
    # Exact level frames keep the guarantee; rectified head frames are perceived as a sensor
    # model's (effective_sensor) and make it a rate: measured 95 of 97 (0.979; 566 of 584 on
    # 60 shelves, 0.969). Half the misses are under 3 mm, most others 10 to 27 mm, but two
    # objects of shelf 623743779799871191 (box0, box1, seen over a nearer object's top) get
    # an outer front 58 and 112 mm behind their true front, which collision checks trust.
    level_ok, head_ok = [], []
    for scene, _, _, from_level, from_head in _perceived():
        for oid in _shared(from_level, from_head):
            truth = scene.state.get(oid).prism
            level_ok.append(_holds(from_level.object(oid).outer, truth))
            head_ok.append(_holds(from_head.object(oid).outer, truth))
    assert all(level_ok)
    assert np.mean(head_ok) >= 0.93, np.mean(head_ok)


def test_rectifying_an_exact_head_frame_reproduces_the_level_render() -> None:
    # Share of the level render's object pixels (target included) that the rectified head
    # frame gives the same label: measured 0.919 to 0.951 on these 10 shelves (0.919 to
    # 0.970 on 60); median |depth error| on those pixels 0 to 0.09 mm (0.20 mm on 60).
    # What is left: pixels the head camera does not see (1.5 to 5.7 % of object pixels have
    # no depth after rectifying; benchmarks/bench_segmentation.py) and edges a pixel off.
    for scene, level, head, _, _ in _perceived():
        drawn = rectify(head, head.segmentation, LEVEL)
        assert drawn.camera == LEVEL and drawn.depth.shape == level.depth.shape
        objects = level.segmentation > 0
        agree = objects & (drawn.segmentation == level.segmentation)
        assert agree.sum() / objects.sum() >= 0.9, scene.seed
        error = np.abs(drawn.depth[agree].astype(float) - level.depth[agree].astype(float))
        error = error[np.isfinite(error)]
        assert len(error) >= 0.8 * agree.sum()
        assert np.median(error) < 1e-3, (scene.seed, float(np.median(error)))


def _spread_everywhere(labels: np.ndarray, depth: np.ndarray, drawn: np.ndarray) -> np.ndarray:
    """The label spreading of every hole, round by round, pixel by pixel (the reference)."""
    from staxbt.perception.rectify import _ROUNDS

    h, w = labels.shape
    out = labels.copy()
    near = np.where(drawn & np.isfinite(depth), depth, np.inf)
    todo = {(r, c) for r in range(h) for c in range(w) if not drawn[r, c]}
    for _ in range(_ROUNDS):
        got = {}
        for r, c in todo:
            best, pick = np.inf, out[r, c]
            for dr, dc in ((0, 1), (0, -1), (1, 0), (-1, 0)):
                if 0 <= r + dr < h and 0 <= c + dc < w and near[r + dr, c + dc] < best:
                    best, pick = near[r + dr, c + dc], out[r + dr, c + dc]
            got[r, c] = best, pick
        for (r, c), (best, pick) in got.items():
            out[r, c] = pick
            if np.isfinite(best):
                near[r, c] = best
        todo = {p for p, (best, _) in got.items() if not np.isfinite(best)}
    return out


@pytest.mark.parametrize("seed", range(6))
def test_label_spreading_of_the_holes_near_objects_only_matches_spreading_every_hole(
        seed: int) -> None:
    from staxbt.perception.rectify import _spread_labels

    rng = np.random.default_rng(seed)
    h, w = 40, 60
    labels = np.zeros((h, w), np.int32)
    for k in range(1, 4):  # a few objects, among shelf pixels
        r, c = rng.integers(0, h - 8), rng.integers(0, w - 8)
        labels[r:r + rng.integers(2, 8), c:c + rng.integers(2, 8)] = k
    # Large undrawn areas (as outside the frame's window) and scattered holes.
    drawn = rng.random((h, w)) > 0.15
    drawn[:, :rng.integers(5, 25)] = False
    depth = np.where(labels > 0, 0.8, 1.2) + rng.uniform(0, 0.05, (h, w))
    labels = np.where(drawn, labels, 0)
    assert np.array_equal(_spread_labels(labels, depth, drawn),
                          _spread_everywhere(labels, depth, drawn))
