"""What the head camera measures of an object from above (staxbt.perception.rectify.seen_backs).

A camera looking down at the shelf sees a top face whole; the ray just beyond the face's far
edge that hits something farther passed over the object, so the object ends in front of where
that ray crosses the top's height. The level view a head frame is rectified into cannot say
this, so without it a rectified box's depth stayed unknown (measured: 30 % of the objects of
20 shelves of 16 at the head pose under ``carmine`` had a known depth, 68 % at the level pose).
A bound here must never cut into a box: an outer prism in front of its true back would
let the planner push or place into it.
"""

from __future__ import annotations

import pytest

from staxbt.config import CAMERA_POSES, DEFAULT
from staxbt.perception.belief import perceive
from staxbt.perception.rectify import seen_backs
from staxbt.render.camera import Camera
from staxbt.render.observation import observe_state
from staxbt.render.sensor import Sensor

from helpers import box, generated, make_state

HEAD = DEFAULT.with_overrides(sensor=CAMERA_POSES["head"])
CARMINE_HEAD = DEFAULT.with_overrides(sensor={**CAMERA_POSES["head"], "model": "carmine"})
CAMERA = Camera.sensing(HEAD.camera, HEAD.sensor)


def _frame(state, config=HEAD, seed: int = 0):
    exact = observe_state(state, CAMERA)
    return Sensor(config.sensor, seed).apply(exact), exact


def _back(state, oid: str, config=HEAD, seed: int = 0) -> float | None:
    frame, exact = _frame(state, config, seed)
    label = {v: k for k, v in exact.labels.items()}[oid]
    return seen_backs(frame, exact.segmentation, config.sensor).get(label)


@pytest.mark.parametrize("config", [HEAD, CARMINE_HEAD], ids=["ideal", "carmine"])
def test_a_lone_box_ends_just_in_front_of_the_bound(config) -> None:
    # 0.10 deep, its back at y = -0.05; the floor behind it is in view of the head camera.
    state = make_state([box("b", (0.12, 0.10, 0.10), (0.0, 0.0, 0.0))])
    back = _back(state, "b", config)
    assert back is not None
    assert -0.05 - 0.03 < back <= -0.05  # behind the true back by the rays' footprint


def test_a_taller_box_touching_behind_gives_no_bound_past_the_truth() -> None:
    # The ray beyond the front box's top meets the tall box's face at once: nothing passed.
    state = make_state([box("front", (0.12, 0.08, 0.08), (0.0, 0.04, 0.0)),
                        box("tall", (0.20, 0.08, 0.30), (0.0, -0.04, 0.0))])
    back = _back(state, "front")
    assert back is None or back <= 0.0


def test_a_box_whose_top_is_hidden_has_none() -> None:
    # A tall box right in front hides the short one's top from the head camera too.
    state = make_state([box("tall", (0.20, 0.06, 0.35), (0.0, 0.12, 0.0)),
                        box("short", (0.10, 0.08, 0.06), (0.0, 0.03, 0.0))])
    assert _back(state, "short") is None


@pytest.mark.parametrize("config", [HEAD, CARMINE_HEAD], ids=["ideal", "carmine"])
def test_no_bound_cuts_into_an_object_and_most_boxes_get_one(config) -> None:
    # Measured on these 20 shelves of 16 under carmine: 114 of 184 visible cuboids bounded,
    # each 7 to 73 mm (5th to 95th percentile) behind the true back, none in front of it.
    bounded = cuboids = 0
    for scene in generated(16, 20, 0):
        frame, exact = _frame(scene.state, config, scene.seed or 0)
        seen = seen_backs(frame, exact.segmentation, config.sensor)
        for label, oid in exact.labels.items():
            if oid == "target":
                continue
            true = scene.state.get(oid).prism
            if true.circle:  # the bound is a box's (a straight far edge)
                continue
            if label in seen:
                assert seen[label] <= true.y0 + 1e-4, (scene.seed, oid)
                bounded += 1
            cuboids += (exact.segmentation == label).sum() > 50
    assert bounded >= 0.5 * cuboids


def test_with_the_bound_the_head_pose_knows_most_box_depths() -> None:
    # Without the bound 30 % of the head pose's objects had a known depth, with it 66 % (20
    # shelves of 16, carmine); on these 10 shelves of 10 objects at least half.
    known = total = 0
    for scene in generated(10, 10, 21):
        frame, _ = _frame(scene.state, CARMINE_HEAD, scene.seed or 0)
        belief = perceive(frame, CARMINE_HEAD)
        known += sum(o.depth_known for o in belief.objects)
        total += len(belief.objects)
    assert known >= 0.5 * total
