"""Sensor models and perception on a real camera's frames (16UC1, holes, NaN, noise)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from staxbt.config import DEFAULT
from staxbt.episode import run_episode
from staxbt.perception.belief import perceive
from staxbt.perception.depth import NoUsableDepthError
from staxbt.perception.occupancy import occupancy_model
from staxbt.policies.base import make_policy
from staxbt.render.camera import Camera
from staxbt.render.observation import Observation
from staxbt.render.renderer import target_visibility
from staxbt.render.sensor import Sensor, axial_sigma, depth_metres
from staxbt.robots.foss import FossRobot

from helpers import generated, observe

CAMERA = Camera.from_config(DEFAULT.camera)
CARMINE = DEFAULT.with_overrides(sensor={"model": "carmine"})
L515 = DEFAULT.with_overrides(sensor={"model": "l515"})


def _frame(depth: np.ndarray) -> Observation:
    h, w = depth.shape
    return Observation(np.zeros((h, w, 3), np.uint8), depth.astype(np.float32),
                       np.zeros((h, w), np.int32), CAMERA)


def _plane(z: float) -> Observation:
    return _frame(np.full((CAMERA.height, CAMERA.width), z))


@pytest.mark.parametrize("z", [0.6, 1.0, 1.3])
def test_carmine_axial_noise_follows_nguyen(z):
    out = Sensor(CARMINE.sensor, 1).apply(_plane(z))
    assert out.depth.dtype == np.uint16  # 16UC1 millimetres
    err = out.depth.astype(float) / 1000 - z
    # sigma_z = 0.0012 + 0.0019 (z - 0.4)^2, plus the 1 mm quantum's own 0.29 mm
    expected = np.hypot(float(axial_sigma(CARMINE.sensor, z)), 0.001 / np.sqrt(12))
    assert err.std() == pytest.approx(expected, rel=0.05)
    assert abs(err.mean()) < 2e-4


def test_quantisation_is_one_millimetre():
    quiet = dataclasses.replace(CARMINE.sensor, carmine_axial=(0.0, 0.0, 0.0),
                                carmine_lateral_px=0.0)
    out = Sensor(quiet, 1).apply(_plane(1.0004))
    assert set(np.unique(out.depth)) == {1000}


def test_projector_shadow_and_edge_dropouts():
    """Near surface on the right: the far surface loses f b (1/z_near - 1/z_far) columns
    beside the edge; elsewhere every pixel returns depth."""
    depth = np.full((CAMERA.height, CAMERA.width), 1.2)
    depth[:, 160:] = 0.8
    out = Sensor(CARMINE.sensor, 3).apply(_frame(depth)).depth
    lost = (out == 0).mean(axis=0)
    width = CAMERA.fx * CARMINE.sensor.carmine_baseline * (1 / 0.8 - 1 / 1.2)
    shadow = np.flatnonzero(lost[:160] == 1.0)
    assert abs(len(shadow) - width) <= 1.5 and shadow.max() == 159
    assert lost[:140].max() == 0 and lost[162:].max() == 0


def test_l515_noise_bias_and_mixed_pixels():
    errs, biases = [], []
    for seed in range(8):
        out = Sensor(L515.sensor, seed).apply(_plane(1.0)).depth.astype(float) / 1000
        biases.append(np.median(out) - 1.0)
        errs.append(out.std())
    assert max(abs(b) for b in biases) <= 0.005 + 1e-3  # the bias bound at 1 m
    assert np.mean(errs) == pytest.approx(0.0025, rel=0.1)
    depth = np.full((CAMERA.height, CAMERA.width), 1.2)
    depth[:, 160:] = 0.8
    out = Sensor(L515.sensor, 5).apply(_frame(depth)).depth.astype(float) / 1000
    edge = out[:, 159:161]
    between = (edge > 0.85) & (edge < 1.15)
    assert between.mean() > 0.1  # flying pixels between the two surfaces
    assert (out[:, 159:161] == 0).any()


def test_same_seed_same_frames():
    obs = observe(generated(10, 1, 4)[0].state)
    a, b = Sensor(CARMINE.sensor, 9), Sensor(CARMINE.sensor, 9)
    first, again = a.apply(obs), b.apply(obs)
    assert np.array_equal(first.depth, again.depth) and np.array_equal(first.rgb, again.rgb)
    assert not np.array_equal(first.depth, a.apply(obs).depth)  # the next frame differs
    assert first.target_label is None and first.target_pixels_alone is None


def test_depth_encodings():
    mm = np.array([[0, 1000, 65535]], np.uint16)
    assert np.allclose(depth_metres(mm), [[np.nan, 1.0, 65.535]], equal_nan=True)
    f = np.array([[np.nan, 0.5, np.inf, 0.0]], np.float32)
    assert np.allclose(depth_metres(f), [[np.nan, 0.5, np.nan, np.nan]], equal_nan=True)


def test_exact_frame_in_16uc1_or_with_holes_gives_the_same_objects():
    rng = np.random.default_rng(0)
    for scene in generated(10, 4, 12):
        obs = observe(scene.state)
        exact = perceive(obs, DEFAULT)
        mm = dataclasses.replace(obs, depth=np.rint(obs.depth * 1000).astype(np.uint16))
        holed = obs.depth.copy()
        holed[rng.random(holed.shape) < 0.1] = np.nan
        for frame in (mm, dataclasses.replace(obs, depth=holed)):
            belief = perceive(frame, DEFAULT)
            assert np.isfinite(belief.observation.depth).all()
            assert [o.id for o in belief.objects] == [o.id for o in exact.objects]
            for a, b in zip(exact.objects, belief.objects, strict=True):
                assert abs(a.top - b.top) < 0.006
                assert abs(a.front - b.front) < 0.006


@pytest.mark.parametrize("fill", [0, np.nan])
def test_a_frame_without_depth_is_refused_and_the_episode_says_so(fill):
    obs = observe(generated(6, 1, 2)[0].state)
    blind = dataclasses.replace(obs, depth=np.full(obs.depth.shape, fill, np.float32))
    with pytest.raises(NoUsableDepthError, match="no usable depth: 0%"):
        perceive(blind, DEFAULT)

    class BlindRobot(FossRobot):
        def observe(self) -> Observation:
            return dataclasses.replace(super().observe(), depth=blind.depth)

    scene = generated(6, 1, 2)[0]
    result = run_episode(BlindRobot(DEFAULT, scene), make_policy("darss", DEFAULT, CAMERA),
                         DEFAULT, 12)
    assert not result.success and result.failure_reason.startswith("no usable depth")


def test_hsv_visibility_under_carmine_tracks_the_exact_one():
    """The colour mask and the estimated denominator against the simulator's visibility."""
    errors, agree = [], []
    for scene in generated(10, 12, 8):
        state = scene.state
        for o in [o for o in state.objects if state.is_top(o.id)][:3]:
            shown = dataclasses.replace(
                state, objects=tuple(x for x in state.objects if x.id != o.id),
                support={k: v for k, v in state.support.items() if k != o.id})
            truth = target_visibility(shown, CAMERA)
            frame = Sensor(CARMINE.sensor, scene.seed).apply(observe(shown))
            est = perceive(frame, CARMINE).visibility
            errors.append(abs(est - truth))
            agree.append((est >= 0.8) == (truth >= 0.8))
    assert len(errors) >= 20
    assert np.mean(errors) < 0.06
    assert np.mean(agree) >= 0.9


@pytest.mark.parametrize("config", [CARMINE, L515], ids=["carmine", "l515"])
def test_the_true_target_pose_stays_possible(config):
    """Property: under the sensor model the target's true pose is possible in >= 99 %."""
    model = occupancy_model(config, CAMERA)
    kept = total = 0
    for n in (6, 10, 16):
        for scene in generated(n, 12, 31):
            frame = Sensor(config.sensor, scene.seed).apply(observe(scene.state))
            belief = perceive(frame, config)
            t = scene.state.target.prism
            kept += bool(model.possible_at([(t.x0 + t.x1) / 2], [(t.y0 + t.y1) / 2], 1.0,
                                           belief.observation.depth,
                                           [o.inner for o in belief.objects])[0])
            total += 1
    assert kept >= 0.99 * total
