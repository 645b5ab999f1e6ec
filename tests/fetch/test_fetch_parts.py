"""The Fetch path's pure parts: the controller's rules, frames, calibration, frames from ROS
images, and trajectory goals, each on cases whose answer is known."""

from __future__ import annotations

import base64
import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from staxbt.motion.kinematics import ARM_JOINTS, TORSO_JOINT
from staxbt.robots.fetch import frames
from staxbt.robots.fetch.arm import goal_message, pieces
from staxbt.robots.fetch.calibration import Calibration, CalibrationError, fit
from staxbt.robots.fetch.camera import FrameError, observation
from staxbt.robots.fetch.peer.controller import (
    INVALID_GOAL,
    INVALID_JOINTS,
    GoalError,
    parse_goal,
)
from staxbt.robots.fetch.tf import TfBuffer, TfError

JOINTS = (TORSO_JOINT, *ARM_JOINTS)


def _goal(names, points):
    return {"trajectory": {"header": {"stamp": {"secs": 0, "nsecs": 0}}, "joint_names": names,
                           "points": points}}


def _point(positions, t, velocities=None):
    secs = int(t)
    return {"positions": positions, "velocities": velocities or [],
            "time_from_start": {"secs": secs, "nsecs": round((t - secs) * 1e9)}}


def test_controller_runs_a_goal_by_joint_name_and_holds_the_others():
    current = np.zeros(8)
    goal = _goal(["elbow_flex_joint"], [_point([1.0], 1.0), _point([2.0], 2.0)])
    traj = parse_goal(goal, JOINTS, current, now=10.0)
    elbow = JOINTS.index("elbow_flex_joint")
    assert traj.at(10.0)[elbow] == pytest.approx(0.0)
    assert traj.at(10.5)[elbow] == pytest.approx(0.5)  # linear: no velocities given
    assert traj.at(11.5)[elbow] == pytest.approx(1.5)
    assert traj.at(99.0)[elbow] == pytest.approx(2.0)
    assert np.all(np.delete(traj.at(11.5), elbow) == 0.0)


def test_controller_hermite_spline_passes_its_points_with_their_velocities():
    goal = _goal(list(JOINTS), [_point([0.1] * 8, 1.0, [0.2] * 8),
                                _point([0.3] * 8, 2.0, [0.0] * 8)])
    traj = parse_goal(goal, JOINTS, np.zeros(8), now=0.0)
    assert traj.at(1.0) == pytest.approx(np.full(8, 0.1))
    eps = 1e-5
    slope = (traj.at(1.0 + eps) - traj.at(1.0 - eps)) / (2 * eps)
    assert slope == pytest.approx(np.full(8, 0.2), abs=1e-3)


@pytest.mark.parametrize(("names", "points", "code"), [
    (["gripper_joint"], [_point([0.0], 1.0)], INVALID_JOINTS),
    (["elbow_flex_joint", "elbow_flex_joint"], [_point([0.0, 0.0], 1.0)], INVALID_JOINTS),
    ([], [_point([], 1.0)], INVALID_JOINTS),
    (["elbow_flex_joint"], [], INVALID_GOAL),
    (["elbow_flex_joint"], [_point([0.0], 2.0), _point([1.0], 1.0)], INVALID_GOAL),
    (["elbow_flex_joint"], [_point([0.0, 1.0], 1.0)], INVALID_GOAL),
    (["elbow_flex_joint"], [_point([None], 1.0)], INVALID_GOAL),
])
def test_controller_refuses_bad_goals_with_their_codes(names, points, code):
    with pytest.raises(GoalError) as info:
        parse_goal(_goal(names, points), JOINTS, np.zeros(8), now=0.0)
    assert info.value.code == code


def test_head_points_its_camera_at_the_target():
    target = np.array([1.2, -0.3, 0.6])
    torso = 0.2
    pan, tilt = frames.point_head(target, torso)
    camera = frames.camera_in_base(torso, pan, tilt)
    towards = target - camera[:3, 3]
    axis = camera[:3, 2]  # the optical axis
    angle = math.acos(np.dot(axis, towards) / np.linalg.norm(towards))
    # The camera sits 2-5 cm off the tilt axis, so it aims within a couple of degrees.
    assert angle < math.radians(3)


@given(st.floats(-0.5, 0.5), st.floats(-0.5, 0.5), st.floats(-math.pi, math.pi),
       st.floats(-0.02, 0.02))
@settings(max_examples=60, deadline=None)
def test_calibration_fit_recovers_a_rigid_transform(x, y, yaw, noise):
    truth = frames.planar(x, y, yaw, 0.55)
    points = np.array([[-0.3, 0.15, 0.0], [0.3, 0.15, 0.0], [-0.3, -0.1, 0.0], [0.3, -0.1, 0.0]])
    touched = (truth[:3, :3] @ points.T).T + truth[:3, 3]
    found, residual = fit(points, touched)
    assert np.allclose(found, truth, atol=1e-9)
    assert residual < 1e-6
    del noise


def test_calibration_refuses_points_on_one_line():
    with pytest.raises(CalibrationError, match="one line"):
        fit([[0, 0, 0], [0.1, 0, 0], [0.2, 0, 0]], [[0, 0, 0], [0.1, 0, 0], [0.2, 0, 0]])


def test_calibration_file_round_trip_and_bad_files(tmp_path):
    pose = frames.planar(0.1, -0.9, 1.2, 0.55)
    path = tmp_path / "cal.toml"
    Calibration(pose, "odom", "touch", 0.4).save(path)
    loaded = Calibration.load(path)
    assert np.allclose(loaded.odom_shelf, pose)
    assert loaded.residual_mm == pytest.approx(0.4)
    path.write_text('translation = [1, 2]\nquaternion = [0, 0, 0, 1]\n')
    with pytest.raises(CalibrationError, match="translation: must be a list of 3"):
        Calibration.load(path)
    with pytest.raises(CalibrationError, match="no calibration file"):
        Calibration.load(tmp_path / "missing.toml")


def test_tf_buffer_chains_and_names_missing_frames():
    buffer = TfBuffer()
    a = frames.planar(1.0, 0.0, math.pi / 2)
    b = frames.from_rpy((0.0, 0.5, 0.2), (0.1, 0.2, 0.3))
    buffer.on_message({"transforms": [
        {"header": {"frame_id": "odom"}, "child_frame_id": "base_link",
         "transform": frames.to_transform(a)},
        {"header": {"frame_id": "/base_link"}, "child_frame_id": "camera",
         "transform": frames.to_transform(b)}]})
    assert np.allclose(buffer.lookup("odom", "camera"), a @ b)
    assert np.allclose(buffer.lookup("camera", "odom"), np.linalg.inv(a @ b))
    assert np.allclose(buffer.lookup("base_link", "base_link"), np.eye(4))
    with pytest.raises(TfError, match="no transform between 'odom' and 'map'"):
        buffer.lookup("odom", "map")


def _image(array: np.ndarray, encoding: str) -> dict:
    h, w = array.shape[:2]
    return {"header": {"stamp": {"secs": 1, "nsecs": 0}, "frame_id": "cam"}, "height": h,
            "width": w, "encoding": encoding, "is_bigendian": 0,
            "step": array.nbytes // h, "data": base64.b64encode(array.tobytes()).decode()}


def test_frames_decode_decimate_and_keep_the_rays():
    rgb = np.random.default_rng(0).integers(0, 255, (480, 640, 3), dtype=np.uint8)
    depth = np.full((480, 640), 1234, dtype="<u2")
    depth[0, 0] = 0
    info = {"width": 640, "height": 480, "K": [554.0, 0, 320.0, 0, 554.0, 240.0, 0, 0, 1]}
    pose = frames.from_rpy((0.0, 1.2, 0.5), (-2.0, 0.0, math.pi))
    obs = observation(_image(rgb, "rgb8"), _image(depth, "16UC1"), info, pose, decimation=2)
    assert obs.rgb.shape == (240, 320, 3) and obs.depth.shape == (240, 320)
    assert np.array_equal(obs.rgb, rgb[::2, ::2])
    assert obs.depth.dtype == np.uint16  # 16UC1 millimetres, as perception reads them
    assert obs.depth[0, 0] == 0 and obs.depth[5, 5] == 1234
    # The decimated pixel (j, i) looks along the same ray as the original pixel (2j, 2i),
    # whose centre ROS's K (OpenCV's convention) puts at (2j, 2i).
    u, v = 37, 91
    orig = np.array([(2 * u - 320.0) / 554.0, (2 * v - 240.0) / 554.0])
    new = np.array([(u + 0.5 - obs.camera.cx) / obs.camera.fx,
                    (v + 0.5 - obs.camera.cy) / obs.camera.fy])
    assert np.allclose(orig, new)
    assert np.allclose(obs.camera.position, (0.0, 1.2, 0.5))
    with pytest.raises(FrameError, match="encoding 'mono8'"):
        observation(_image(rgb[..., 0].copy(), "mono8"), _image(depth, "16UC1"), info, pose)
    with pytest.raises(FrameError, match="one size"):
        observation(_image(rgb[:240], "rgb8"), _image(depth, "16UC1"), info, pose)


def test_a_suction_plan_is_cut_at_its_vacuum_switches(config):
    from staxbt.motion.planner import plan
    from staxbt.robots.reach import stations
    from staxbt.world.action import Action
    from staxbt.world.objects import ShelfObject

    box = ShelfObject.cuboid("box", (0.08, 0.08, 0.10), (0.0, 0.1, 0.0))
    action = Action("rearrange", "box", dx=0.15, dy=0.0, dz=0.0, lift_z=0.2, place_z=0.2,
                    q=(0.0, 0.1, 0.10))
    arm = stations(config).arms[0]
    planned = plan(action, box, arm, config)
    if not hasattr(planned, "joints"):
        pytest.skip(f"this move is out of the arm's reach: {planned}")
    parts = pieces(planned, 0.386)
    assert [p.name.split("+")[-1] for p in parts] == ["contact", "lower", "retract"]
    # The pieces join up: each starts where the last ended, and together they are the plan.
    for a, b in itertools.pairwise(parts):
        assert np.allclose(a.q[-1], b.q[0])
    assert np.allclose(parts[-1].q[-1, 1:], planned.final_q)
    goal = goal_message(parts[0])
    points = goal["trajectory"]["points"]
    assert goal["trajectory"]["joint_names"][0] == TORSO_JOINT
    assert goal["trajectory"]["header"]["stamp"] == {"secs": 0, "nsecs": 0}
    assert points[-1]["velocities"] == [0.0] * 8
    times = [p["time_from_start"]["secs"] + 1e-9 * p["time_from_start"]["nsecs"]
             for p in points]
    assert all(b > a for a, b in itertools.pairwise(times))


def test_transform_messages_round_trip():
    pose = frames.from_rpy((0.3, -0.2, 1.0), (0.4, -0.5, 2.0))
    assert np.allclose(frames.from_transform(frames.to_transform(pose)), pose)
    with pytest.raises(ValueError, match="non-finite"):
        frames.from_transform({"translation": {"x": math.nan, "y": 0, "z": 0},
                               "rotation": {"x": 0, "y": 0, "z": 0, "w": 1}})
    q = Rotation.from_matrix(pose[:3, :3]).as_quat()
    assert np.allclose(frames.pose(pose[:3, 3], q), pose)


def test_the_fetch_command_refuses_bad_input_in_one_line(capsys):
    from staxbt.fetch import main
    from staxbt.robots.fetch.peer.fetch_sim import FAULTS

    assert main(["peer", "--fault", "help"]) == 0
    listed = capsys.readouterr().out
    assert all(name in listed for name in FAULTS)
    assert main(["peer", "--fault", "bogus"]) == 2
    assert "--fault bogus: unknown" in capsys.readouterr().err
    assert main(["peer", "--rate", "0"]) == 2
    assert "--rate must lie in (0, 50]" in capsys.readouterr().err
    assert main(["check", "--bridge", "http://nowhere"]) == 2
    assert "[fetch] bridge: must be a websocket URL" in capsys.readouterr().err
