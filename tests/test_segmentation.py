"""RGB-D instance segmentation (staxbt.perception.segmentation) on frames with a known answer.

Hand-built shelves are rendered by the project's ray caster, from the level camera and from the
Fetch's head camera (segmentation runs in the camera's own frame), exact (``ideal``) and as the
Carmine delivers them (seeded noise), segmented by :func:`segment` and scored by
:func:`match_instances` against the simulator's segmentation of the same frame. A property test
then pools recall and precision over generated shelves under ``carmine``.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from staxbt.config import CAMERA_POSES, DEFAULT, Config
from staxbt.perception.segmentation import match_instances, segment
from staxbt.perception.visibility import target_mask, target_segments
from staxbt.render.camera import Camera
from staxbt.render.observation import Observation, observe_state
from staxbt.render.renderer import render_state, state_labels, target_visibility
from staxbt.render.sensor import Sensor
from staxbt.world.state import ShelfState

from helpers import box, cyl, generated, make_state, target_at

RED, BLUE, PURPLE = (200, 60, 60), (60, 60, 200), (170, 60, 200)
SENSORS = ("ideal", "carmine")
POSES = ("level", "head")
SEEDS = range(5)  # carmine: noise draws per case (ideal frames are exact: one)


def _config(sensor: str, pose: str) -> Config:
    return DEFAULT.with_overrides(sensor={"model": sensor, **CAMERA_POSES[pose]},
                                  perception={"segmentation": "rgbd"})


def _camera(config: Config) -> Camera:
    return Camera.sensing(config.camera, config.sensor)


def _frames(state: ShelfState, config: Config) -> list[tuple[Observation, np.ndarray]]:
    """(the frame the camera delivers, the simulator's segmentation of it) per noise draw."""
    exact = observe_state(state, _camera(config))
    seeds = [0] if config.sensor.model == "ideal" else SEEDS
    return [(Sensor(config.sensor, seed).apply(exact), exact.segmentation) for seed in seeds]


def _segmented(obs: Observation, config: Config) -> np.ndarray:
    return segment(obs.rgb, obs.depth, obs.camera, config)


def _assert_one_segment_each(found: np.ndarray, truth: np.ndarray) -> dict[int, int]:
    """Every true object (all are >= 50 px here) matched at IoU >= 0.5 by its own segment,
    and no segment besides."""
    objects = set(np.unique(truth).tolist()) - {0}
    matched = match_instances(found, truth)
    assert set(matched) == objects, (sorted(matched), sorted(objects))
    assert len(set(matched.values())) == len(objects)
    assert set(np.unique(found).tolist()) - {0} == set(matched.values())
    return matched


def _visible_share(state: ShelfState, oid: str, camera: Camera) -> float:
    """The object's visible pixels over its pixels alone on the empty shelf."""
    label = state_labels(state)[oid]
    seen = int((render_state(state, camera, with_rgb=False).segmentation == label).sum())
    alone = replace(state, objects=tuple(o for o in state.objects if o.id == oid),
                    support={k: v for k, v in state.support.items()
                             if k in (oid, state.target.id)})
    return seen / int((render_state(alone, camera, with_rgb=False).segmentation ==
                       state_labels(alone)[oid]).sum())


def side_by_side() -> ShelfState:
    """Two boxes of one size touching along x = 0: the same front depth, different colours."""
    return make_state([box("a", (0.10, 0.10, 0.15), (-0.05, 0.0, 0.0), RED),
                       box("b", (0.10, 0.10, 0.15), (0.05, 0.0, 0.0), BLUE)])


def stack(top_color=BLUE) -> ShelfState:
    """A narrower box standing on a box."""
    return make_state([box("base", (0.12, 0.12, 0.12), (0.0, 0.0, 0.0), RED),
                       box("top", (0.08, 0.08, 0.08), (0.0, 0.0, 0.12), top_color)],
                      support={"top": "base"})


def cylinder_behind() -> ShelfState:
    """A tall cylinder behind a low box, half of it behind the box's edge."""
    return make_state([box("front", (0.12, 0.06, 0.10), (0.0, 0.12, 0.0), RED),
                       cyl("c", 0.05, 0.18, (0.05, -0.08, 0.0), BLUE)])


def target_behind() -> ShelfState:
    """The target with its +x half behind a box."""
    return make_state([box("occ", (0.10, 0.05, 0.12), (0.05, 0.05, 0.0), RED)],
                      target=target_at(0.0, -0.1))


@pytest.mark.parametrize("pose", POSES)
@pytest.mark.parametrize("sensor", SENSORS)
def test_two_boxes_touching_side_by_side_are_two_segments(sensor: str, pose: str) -> None:
    config = _config(sensor, pose)
    for obs, truth in _frames(side_by_side(), config):
        _assert_one_segment_each(_segmented(obs, config), truth)


@pytest.mark.parametrize("pose", POSES)
@pytest.mark.parametrize("sensor", SENSORS)
def test_a_box_on_a_box_of_another_colour_is_two_segments(sensor: str, pose: str) -> None:
    config = _config(sensor, pose)
    for obs, truth in _frames(stack(), config):
        _assert_one_segment_each(_segmented(obs, config), truth)


@pytest.mark.parametrize("pose", POSES)
def test_the_stack_cut_splits_a_box_on_a_box_of_the_same_colour(pose: str) -> None:
    # Colour cannot tell them apart; the layers (a top face with a narrower layer above) do.
    config = _config("ideal", pose)
    for obs, truth in _frames(stack(top_color=RED), config):
        _assert_one_segment_each(_segmented(obs, config), truth)


@pytest.mark.xfail(strict=True, reason=(
    "under carmine's depth noise (about 2 mm at 1.1 m) the stack cut misses the base's top "
    "face as the level camera sees it (a strip a few rows high): measured 0 of 20 noise draws "
    "split this stack, the head camera's frames 13 of 20"))
def test_the_stack_cut_splits_a_same_coloured_stack_under_carmine_at_the_level_pose() -> None:
    config = _config("carmine", "level")
    for obs, truth in _frames(stack(top_color=RED), config):
        _assert_one_segment_each(_segmented(obs, config), truth)


@pytest.mark.parametrize("pose", POSES)
@pytest.mark.parametrize("sensor", SENSORS)
def test_a_cylinder_partly_hidden_behind_a_box_is_its_own_segment(sensor: str,
                                                                   pose: str) -> None:
    config = _config(sensor, pose)
    state = cylinder_behind()
    assert 0.3 < _visible_share(state, "c", _camera(config)) < 0.95  # partly hidden
    for obs, truth in _frames(state, config):
        _assert_one_segment_each(_segmented(obs, config), truth)


@pytest.mark.parametrize("pose", POSES)
@pytest.mark.parametrize("sensor", SENSORS)
def test_a_partly_hidden_target_is_one_segment_that_the_colour_names(sensor: str,
                                                                     pose: str) -> None:
    config = _config(sensor, pose)
    state = target_behind()
    assert 0.2 < target_visibility(state, _camera(config)) < 0.8
    target = state_labels(state)["target"]
    for obs, truth in _frames(state, config):
        found = _segmented(obs, config)
        matched = _assert_one_segment_each(found, truth)
        # As perception sees the frame: no simulator labels, the target by its HSV window.
        frame = replace(obs, segmentation=found, labels={}, target_label=None,
                        target_pixels_alone=None)
        assert target_segments(frame, target_mask(frame, config.target)) == {matched[target]}


def _pooled_scores(scenes, config: Config) -> tuple[float, float]:
    """Recall and precision at IoU 0.5 over objects (target included) of >= 50 px, pooled."""
    hits = true_objects = segments = 0
    camera = _camera(config)
    for scene in scenes:
        exact = observe_state(scene.state, camera)
        obs = Sensor(config.sensor, scene.seed).apply(exact)
        found = _segmented(obs, config)
        matched = match_instances(found, exact.segmentation, smallest=50, iou=0.5)
        t_size = np.bincount(exact.segmentation.ravel())
        f_size = np.bincount(found.ravel())
        true_objects += int((t_size[1:] >= 50).sum())
        segments += int((f_size[1:] >= 50).sum())
        hits += len(matched)
        assert all(f_size[f] >= 50 for f in matched.values())  # so precision <= 1
    return hits / true_objects, hits / segments


@pytest.mark.parametrize("pose", POSES)
def test_recall_and_precision_on_generated_shelves_under_carmine(pose: str) -> None:
    # Measured on these 20 shelves of 10 objects (seed 7):
    #   level: recall 0.973, precision 0.984;  head: recall 0.942, precision 0.947
    # (benchmarks/bench_segmentation.py measures 30 shelves each of 6, 10 and 16 objects).
    recall, precision = _pooled_scores(generated(10, 20, 7), _config("carmine", pose))
    assert recall >= 0.9 and precision >= 0.9, (recall, precision)
