"""``python -m staxbt.fetch calibrate`` against the peer: touching the marked points with the
tool (the arm jogged there over the wire) measures the shelf's true pose."""

from __future__ import annotations

import numpy as np

from staxbt.config import DEFAULT
from staxbt.motion.tool import working_pose
from staxbt.robots.fetch.actionlib import ActionClient
from staxbt.robots.fetch.arm import Piece, goal_message, read_joints
from staxbt.robots.fetch.bridge import Bridge
from staxbt.robots.fetch.calibration import TOUCH_POINTS, Calibration
from staxbt.robots.fetch.peer.peer import Peer
from staxbt.robots.fetch.touch import calibrate
from staxbt.robots.reach import stations
from staxbt.world.scene import Scene

from helpers import box, make_state, target_at


def test_touching_the_marked_points_recovers_the_shelf_pose(tmp_path):
    scene = Scene(make_state([box("b", (0.06, 0.06, 0.06), (0.3, -0.15, 0.0))],
                             target=target_at(-0.3, -0.18)), seed=3)
    peer = Peer(DEFAULT, scene, port=0, rate=10, log=lambda line: None)
    peer.start()
    try:
        config = DEFAULT.with_overrides(fetch={"bridge": peer.bridge_url})
        arm = stations(DEFAULT).arms[0]  # the peer's robot stands at station 0
        with Bridge(peer.bridge_url) as bridge:
            client = ActionClient(bridge, config.fetch.arm_action,
                                  "control_msgs/FollowJointTrajectory")
            assert client.wait_for_server(5)
            joints = bridge.latest(config.fetch.joint_states_topic, "sensor_msgs/JointState")

            def jog(k: int, point) -> None:  # the operator's part: the cup onto mark k
                torso, q0 = read_joints(joints.get(timeout=5))
                q1 = next(q for seed in arm.seeds(q0)
                          if (q := arm.ik(working_pose(np.array(point)), seed)) is not None)
                s = np.linspace(0.0, 1.0, 51)[:, None]
                path = np.column_stack((np.full(51, torso), q0 + s * (q1 - q0)))
                goal = client.send(goal_message(Piece("jog", np.linspace(0.0, 3.0, 51), path)))
                assert goal.wait(30).succeeded

            calibration = calibrate(config, jog)
        truth = np.linalg.inv(peer.sim.shelf_odom)
    finally:
        peer.stop()
    assert calibration.residual_mm < 1.0
    assert np.allclose(calibration.odom_shelf[:3, 3], truth[:3, 3], atol=1e-3)
    assert np.allclose(calibration.odom_shelf[:3, :3], truth[:3, :3], atol=1e-3)
    path = tmp_path / "cal.toml"
    calibration.save(path)
    assert np.allclose(Calibration.load(path).odom_shelf, calibration.odom_shelf)
    assert len(TOUCH_POINTS) >= 3
