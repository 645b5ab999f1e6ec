"""A ``--robot fetch`` trial's recording against the peer, decoded through the schema libraries:
every arm link's transform from the joint states and odometry on the wire, the head camera's
delivered frame beside the level view perception drew from it."""

from __future__ import annotations

import numpy as np

from staxbt.config import DEFAULT
from staxbt.motion.kinematics import ARM_LINKS, BODY_LINKS, TCP_LINK
from staxbt.motion.tool import DEFAULT_TOOL

from fetch_wire import interrupted_recording
from foxglove_decode import decode_all, matrix, transforms

TRIAL_TIMEOUT = 180


def test_a_fetch_recording_has_every_arm_link_and_both_cameras(tmp_path):
    code, run = interrupted_recording(tmp_path, TRIAL_TIMEOUT)
    assert code == 130, run.text
    messages, _ = decode_all(tmp_path / "trial.mcap")
    last = {}
    for t in transforms(messages):
        assert t.parent_frame_id == "shelf"
        last[t.child_frame_id] = matrix(t)
    assert set(last) >= {*BODY_LINKS, *ARM_LINKS, TCP_LINK, "tool", "camera", "camera_raw"}
    # Forward kinematics, not copies of one pose: the TCP where the URDF mounts it on the
    # gripper, the tool at the TCP.
    in_gripper = np.linalg.inv(last["gripper_link"]) @ last[TCP_LINK]
    assert np.allclose(in_gripper[:3, 3], DEFAULT_TOOL.tcp_in_gripper, atol=1e-6)
    assert np.allclose(last["tool"], last[TCP_LINK])
    assert np.isclose(last["base_link"][2, 3], -DEFAULT.sim.shelf_elevation)  # on the ground
    # The head camera's own frame and calibration for the delivered depth.
    raw = messages["/camera/depth_raw"][-1]
    calibration = messages["/camera/depth_raw/calibration"][-1]
    assert raw.frame_id == calibration.frame_id == "camera_raw"
    assert (calibration.width, calibration.height) == (raw.width, raw.height)
