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


class _BlindAfter(FossRobot):
    """A foss robot whose camera returns no depth from its ``good``-th frame on."""

    def __init__(self, config, scene, good: int) -> None:
        super().__init__(config, scene)
        self.good = good

    def observe(self) -> Observation:
        frame = super().observe()
        self.good -= 1
        if self.good >= 0:
            return frame
        return dataclasses.replace(frame, depth=np.zeros(frame.depth.shape, np.uint16))


@pytest.mark.parametrize("good", [0, 1])
def test_the_tree_reports_a_blind_frame(good):
    from staxbt.bt.trial import run_tree_trial

    scene = generated(10, 1, 3)[0]
    result = run_tree_trial(_BlindAfter(DEFAULT, scene, good), DEFAULT, scene, horizon=20)
    assert not result.success
    assert result.failure.startswith("no usable depth: 0% of the pixels returned depth")


def test_restoration_recovers_hand_built_surfaces():
    """A lone box and a lone cylinder under carmine: the fitted shape, depth within half a
    millimetre on the median pixel and within 2 mm on nine in ten (the rest: a top face too
    thin to fit, or the cylinder's grazing edge), the shelf exactly as calibrated."""
    from staxbt.perception.depth import restore

    from helpers import box, cyl, make_state, target_at

    for obj, shape in ((box("b", (0.12, 0.08, 0.15), (0.1, 0.05, 0.0)), "cuboid"),
                       (cyl("c", 0.05, 0.15, (-0.1, 0.0, 0.0)), "cylinder")):
        obs = observe(make_state([obj], target=target_at(0.25, -0.2)))
        for seed in range(5):
            restored = restore(Sensor(CARMINE.sensor, seed).apply(obs), CARMINE)
            label = next(k for k, v in obs.labels.items() if v == obj.id)
            mask = obs.segmentation == label
            err = np.abs(restored.observation.depth[mask] - obs.depth[mask])
            assert restored.shapes[label] == shape
            assert np.median(err) < 5e-4 and np.mean(err < 2e-3) > 0.9, (obj.id, seed)
            background = obs.segmentation == 0
            assert np.array_equal(restored.observation.depth[background], obs.depth[background])


def test_a_hole_given_to_a_segment_is_never_measured():
    """Rows above a tall box's front, in its segment but with no reading (a rectified frame's
    label spreading gives holes to the nearest segment): restored, they are drawn at the
    front's depth, and if taken for measured they would raise the box's certain top by their
    rows (by 10 mm here, and the stack test then missed what rests on such a box)."""
    from staxbt.perception.depth import restore

    from helpers import box, make_state, target_at

    obs = observe(make_state([box("b", (0.12, 0.08, 0.30), (0.1, 0.05, 0.0))],
                             target=target_at(0.25, -0.2)))
    label = next(k for k, v in obs.labels.items() if v == "b")
    rows, cols = np.nonzero(obs.segmentation == label)
    top_row = rows.min()
    for seed in range(3):
        frame = Sensor(CARMINE.sensor, seed).apply(obs)
        holes = np.zeros(obs.segmentation.shape, bool)
        holes[top_row - 3:top_row, cols.min() + 2:cols.max() - 1] = True
        depth = np.where(holes, np.nan, depth_metres(frame.depth)).astype(np.float32)
        seg = np.where(holes, label, frame.segmentation)
        restored = restore(dataclasses.replace(frame, depth=depth, segmentation=seg), CARMINE)
        assert not restored.measured[holes].any()
        mine = (restored.observation.segmentation == label) & restored.measured
        r = np.nonzero(mine)[0]
        z = CAMERA.position[2] + CAMERA.row_slope(r) * restored.observation.depth[mine]
        pixel = float(restored.observation.depth[mine].max()) / CAMERA.fy
        assert z.max() <= 0.30 + pixel, seed


def test_a_contradicting_frame_restarts_the_history():
    from staxbt.perception.occupancy import history

    first = history(None, np.array([0.5, 0.5, 0.0, 0.0]))
    assert np.array_equal(history(first, np.array([0.0, 0.5, 0.5, 0.0])).value, [0, 0.5, 0, 0])
    # Nothing left possible by the minimum: the frame wins over the history.
    assert np.array_equal(history(first, np.array([0.0, 0.0, 0.5, 0.5])).value,
                          [0, 0, 0.5, 0.5])
    assert np.array_equal(first.value, [0.5, 0.5, 0, 0])


def test_one_bad_frame_cannot_wipe_a_column_out_on_noisy_frames():
    """Robust history: a column one frame ruled out comes back once the next frame allows it;
    two frames ruling it out keep it out, as the paper's history does at once."""
    from staxbt.perception.occupancy import history

    ok, bad = np.array([0.25, 0.25, 0.25, 0.25]), np.array([0.0, 1 / 3, 1 / 3, 1 / 3])
    paper = history(history(history(None, ok), bad), ok)
    robust = history(history(history(None, ok, True), bad, True), ok, True)
    assert paper.value[0] == 0.0 and robust.value[0] == 0.25
    twice = history(history(robust, bad, True), ok, True)
    assert twice.value[0] == 0.0 and twice.value[1] == 0.25


class _OneBlindFrame(FossRobot):
    """A foss robot whose second frame has no depth; the others are fine."""

    frames = 0

    def observe(self) -> Observation:
        frame = super().observe()
        self.frames += 1
        if self.frames != 2:
            return frame
        return dataclasses.replace(frame, depth=np.full(frame.depth.shape, np.nan, np.float32))


def test_a_tree_can_look_again_after_a_blind_frame(tmp_path):
    from staxbt.bt.trial import DEFAULT_TREE, run_tree_trial

    xml = DEFAULT_TREE.read_text().replace(
        '<Perceive name="look again" belief="{belief}"/>',
        '<RetryUntilSuccessful num_attempts="3">'
        '<Perceive name="look again" belief="{belief}"/></RetryUntilSuccessful>')
    assert "RetryUntilSuccessful num_attempts" in xml
    tree = tmp_path / "retry.xml"
    tree.write_text(xml)
    scene = generated(10, 1, 3)[0]
    plain = run_tree_trial(_OneBlindFrame(DEFAULT, scene), DEFAULT, scene, horizon=20)
    assert not plain.success and plain.failure.startswith("no usable depth")
    robot = _OneBlindFrame(DEFAULT, scene)
    patient = run_tree_trial(robot, DEFAULT, scene, tree, horizon=20)
    assert patient.success and robot.frames > 2


def test_sim_delivers_the_sensor_models_frames_too():
    """sim's frames go through the same camera model as foss's: 16UC1 under carmine, the same
    noise for the same scene seed, and perception works on them."""
    from staxbt.robots.sim.robot import SimRobot

    scene = generated(6, 1, 7)[0]
    frames = [SimRobot(CARMINE, scene).observe() for _ in range(2)]
    assert frames[0].depth.dtype == np.uint16 and frames[0].target_label is None
    assert np.array_equal(frames[0].depth, frames[1].depth)  # seeded by the scene
    foss = FossRobot(CARMINE, scene).observe()
    assert np.array_equal(foss.depth, frames[0].depth)  # the ray caster draws both
    assert perceive(frames[0], CARMINE).objects


def test_a_noisy_trial_is_the_same_on_every_run():
    from staxbt.episode import run_trial

    scene = generated(10, 1, 9)[0]
    first, again = (run_trial(scene, "darss", CARMINE) for _ in range(2))
    assert [r.action for r in first.records] == [r.action for r in again.records]
    assert first.final_visibility == again.final_visibility
    assert first.true_success is not None and first.true_success == again.true_success


def test_the_circle_fits_three_by_three_solve_matches_numpys_and_refuses_a_singular_one() -> None:
    from staxbt.perception.depth import _solve3

    rng = np.random.default_rng(5)
    for _ in range(200):
        m, b = rng.normal(size=(3, 3)), rng.normal(size=3)
        assert np.allclose(_solve3(m, b), np.linalg.solve(m, b), rtol=1e-9, atol=1e-9)
    line = np.array([[1.0, 2.0, 3.0], [2.0, 4.0, 6.0], [0.5, 1.0, 1.5]])  # rank one
    assert _solve3(line, np.ones(3)) is None
    assert _solve3(np.eye(3) * 1e-9, np.ones(3)) == pytest.approx([1e9] * 3)  # scale-free
