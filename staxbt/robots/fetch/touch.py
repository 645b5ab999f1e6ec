"""Calibration by touching known points with the tool (``python -m staxbt.fetch calibrate``).

For each of :data:`~staxbt.robots.fetch.calibration.TOUCH_POINTS` the operator brings the
suction cup's face onto the marked point (jogging the arm, or moving it by hand with the
controllers relaxed) and confirms; staxbt reads the torso and arm joints from
``/joint_states`` and the base's pose from ``odom``, places the cup by the arm's forward
kinematics in ``odom``, and fits the shelf frame to the points
(:func:`~staxbt.robots.fetch.calibration.fit`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from staxbt.config import Config
from staxbt.motion.kinematics import BasePlacement, FetchArm
from staxbt.robots.fetch import frames
from staxbt.robots.fetch.arm import read_joints
from staxbt.robots.fetch.bridge import Bridge, BridgeError
from staxbt.robots.fetch.calibration import (
    MAX_RESIDUAL_MM,
    TOUCH_POINTS,
    Calibration,
    CalibrationError,
    fit,
)

# Called with the point's index and its shelf-frame position; returns once it is touched.
Prompt = Callable[[int, Sequence[float]], None]


def tcp_in_base(arm: FetchArm, torso: float, q: np.ndarray) -> np.ndarray:
    """The cup's pose in base_link for torso height ``torso`` and arm joints ``q``: the
    torso lifts the whole arm along base z."""
    return links_in_base(arm, torso, q, ("tcp",))[0]


def links_in_base(arm: FetchArm, torso: float, q: np.ndarray,
                  names: tuple[str, ...]) -> np.ndarray:
    """The named links' poses (len(names), 4, 4) in base_link, as :func:`tcp_in_base`."""
    in_base = np.linalg.inv(arm.base_pose) @ arm.poses_of(q, names)
    in_base[:, 2, 3] += torso - arm.placement.torso
    return in_base


def calibrate(config: Config, prompt: Prompt,
              points: Sequence[Sequence[float]] = TOUCH_POINTS) -> Calibration:
    """Touch ``points`` one by one (``prompt`` returns once the cup is on point k) and fit."""
    fc = config.fetch
    arm = FetchArm(config, BasePlacement.station(config.sim))
    touched = []
    with Bridge(fc.bridge, connect_timeout=fc.connect_timeout,
                lost_after=fc.bridge_timeout) as bridge:
        try:
            bridge.connect()
        except BridgeError as exc:
            raise CalibrationError(str(exc)) from None
        joints = bridge.latest(fc.joint_states_topic, "sensor_msgs/JointState")
        odom = bridge.latest(fc.odom_topic, "nav_msgs/Odometry")
        for k, point in enumerate(points):
            prompt(k, point)
            bridge.check()
            msg = joints.get(timeout=fc.connect_timeout, newer=True)
            if msg is None:
                raise CalibrationError(f"no {fc.joint_states_topic} from the robot")
            try:
                torso, q = read_joints(msg)
            except ValueError as exc:
                raise CalibrationError(f"joint state: {exc}") from None
            base_msg = odom.get(timeout=fc.connect_timeout, newer=True)
            if base_msg is None:
                raise CalibrationError(f"no {fc.odom_topic} from the robot")
            base = frames.from_transform(base_msg["pose"]["pose"])
            touched.append((base @ tcp_in_base(arm, torso, q))[:3, 3])
    odom_shelf, residual = fit(points, touched)
    if residual > MAX_RESIDUAL_MM:
        raise CalibrationError(f"the touched points fit the shelf only to {residual:.1f} mm "
                               f"(at most {MAX_RESIDUAL_MM:g}): touch them again")
    return Calibration(odom_shelf, fc.odom_frame, "touch", residual)
