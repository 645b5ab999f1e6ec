"""Target visibility from an observation: segmentation in simulation, HSV on real images."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from staxbt.config import DEFAULT
from staxbt.perception.belief import perceive
from staxbt.perception.visibility import hsv_mask, target_mask
from staxbt.render.camera import Camera
from staxbt.render.renderer import target_visibility

from helpers import box, generated, make_state, observe, target_at

CAMERA = Camera.from_config(DEFAULT.camera)


def test_hsv_window_takes_opencv_ranges():
    """H in 0-179: the target's green (hue 66) is in the window, red, blue and grey are not."""
    rgb = np.array([[DEFAULT.target.color, [255, 0, 0], [0, 0, 255], [128, 128, 128]]],
                   np.uint8)
    assert hsv_mask(rgb, DEFAULT.target.hsv_low, DEFAULT.target.hsv_high).tolist() == [
        [True, False, False, False]]


def test_hsv_threshold_finds_the_target_and_nothing_else():
    """On rendered scenes the colour window selects exactly the target's pixels."""
    for scene in generated(10, 5, 5):
        state = scene.state
        occ = next(o for o in state.objects if state.is_top(o.id))
        shown = dataclasses.replace(  # remove one occluder so part of the target may show
            state, objects=tuple(o for o in state.objects if o.id != occ.id),
            support={k: v for k, v in state.support.items() if k != occ.id})
        obs = observe(shown)
        by_colour = hsv_mask(obs.rgb, DEFAULT.target.hsv_low, DEFAULT.target.hsv_high)
        assert np.array_equal(by_colour, obs.segmentation == obs.target_label)
        real = dataclasses.replace(obs, target_label=None)
        assert np.array_equal(target_mask(real, DEFAULT.target), by_colour)


def test_visibility_from_segmentation_equals_the_simulators():
    target = target_at(0.0, -0.10)
    occluder = box("occ", (0.2, 0.06, 0.2), (0.1, -0.035, 0.0))
    state = make_state([occluder], target=target)
    belief = perceive(observe(state), DEFAULT)
    assert belief.visibility == pytest.approx(target_visibility(state, CAMERA))
    assert belief.target_seen


def test_visibility_without_the_simulators_denominator_is_estimated():
    errors = []
    for scene in generated(10, 20, 9):
        state = scene.state
        for o in state.objects:
            if not state.is_top(o.id):
                continue
            shown = dataclasses.replace(
                state, objects=tuple(x for x in state.objects if x.id != o.id),
                support={k: v for k, v in state.support.items() if k != o.id})
            truth = target_visibility(shown, CAMERA)
            if truth > 0:
                obs = dataclasses.replace(observe(shown), target_pixels_alone=None)
                errors.append(abs(perceive(obs, DEFAULT).visibility - truth))
    assert len(errors) >= 5
    assert np.mean(errors) < 0.05
    assert perceive(observe(generated(10, 1, 9)[0].state), DEFAULT).visibility == 0.0
