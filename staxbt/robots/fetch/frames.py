"""Rigid transforms as ROS carries them, and the Fetch's head-camera chain.

A pose is a 4x4 homogeneous matrix; on the wire it is a ``geometry_msgs/Transform``
(translation, rotation as a quaternion x, y, z, w: tf's order). The head chain's numbers are
Fetch's ``fetch.urdf`` (fetch_description): torso_lift_joint, head_pan_joint, head_tilt_joint
and the fixed joints down to ``head_camera_rgb_optical_frame``. The peer publishes them as tf;
staxbt on the robot only ever reads tf, so a real Fetch's own numbers win there.

Units: metres, radians.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from scipy.spatial.transform import Rotation

BASE_FRAME = "base_link"
TORSO_FRAME = "torso_lift_link"
PAN_FRAME = "head_pan_link"
TILT_FRAME = "head_tilt_link"
CAMERA_FRAME = "head_camera_rgb_optical_frame"

# fetch.urdf: joint origins (parent -> child), the moving joints' axes.
TORSO_ORIGIN = (-0.086875, 0.0, 0.37743)  # torso_lift_joint, prismatic along +z
PAN_ORIGIN = (0.053125, 0.0, 0.603001417713939)  # head_pan_joint, about +z
TILT_ORIGIN = (0.14253, 0.0, 0.057999)  # head_tilt_joint, about +y (positive looks down)
PAN_LIMITS = (-1.57, 1.57)
TILT_LIMITS = (-0.76, 1.45)
# head_tilt_link -> head_camera_link -> head_camera_rgb_frame -> the optical frame (z forward,
# x right, y down): three fixed joints, published on /tf_static.
STATIC_CHAIN = (
    (TILT_FRAME, "head_camera_link", (0.055, 0.0, 0.0225), (0.0, 0.0, 0.0)),
    ("head_camera_link", "head_camera_rgb_frame", (0.0, 0.02, 0.0), (0.0, 0.0, 0.0)),
    ("head_camera_rgb_frame", CAMERA_FRAME, (0.0, 0.0, 0.0),
     (-math.pi / 2, 0.0, -math.pi / 2)),
)


def pose(translation: Sequence[float], quaternion: Sequence[float] = (0.0, 0.0, 0.0, 1.0)
         ) -> np.ndarray:
    """A 4x4 pose from a translation and a quaternion (x, y, z, w)."""
    out = np.eye(4)
    out[:3, :3] = Rotation.from_quat(np.asarray(quaternion, dtype=float)).as_matrix()
    out[:3, 3] = translation
    return out


def from_rpy(translation: Sequence[float], rpy: Sequence[float]) -> np.ndarray:
    """A 4x4 pose from a URDF origin (xyz, fixed-axis roll-pitch-yaw)."""
    out = np.eye(4)
    out[:3, :3] = Rotation.from_euler("xyz", rpy).as_matrix()
    out[:3, 3] = translation
    return out


def planar(x: float, y: float, yaw: float, z: float = 0.0) -> np.ndarray:
    """A pose on the ground: position (x, y, z) and heading ``yaw`` about +z."""
    out = np.eye(4)
    c, s = math.cos(yaw), math.sin(yaw)
    out[:2, :2] = [[c, -s], [s, c]]
    out[:3, 3] = (x, y, z)
    return out


def yaw_of(p: np.ndarray) -> float:
    """Heading about +z of a pose."""
    return math.atan2(p[1, 0], p[0, 0])


def to_transform(p: np.ndarray) -> dict:
    """A 4x4 pose as a ``geometry_msgs/Transform`` message."""
    x, y, z, w = Rotation.from_matrix(p[:3, :3]).as_quat()
    t = p[:3, 3]
    return {"translation": {"x": float(t[0]), "y": float(t[1]), "z": float(t[2])},
            "rotation": {"x": float(x), "y": float(y), "z": float(z), "w": float(w)}}


def from_transform(msg: dict) -> np.ndarray:
    """A ``geometry_msgs/Transform`` (or Pose: position/orientation) message as a 4x4 pose;
    ValueError when a field is missing or not a finite number."""
    t = msg.get("translation", msg.get("position"))
    r = msg.get("rotation", msg.get("orientation"))
    try:
        xyz = [float(t[k]) for k in "xyz"]
        q = [float(r[k]) for k in "xyzw"]
    except (TypeError, KeyError) as exc:
        raise ValueError(f"not a transform: {exc!r} in {msg!r}") from None
    if not all(math.isfinite(v) for v in xyz + q) or np.linalg.norm(q) < 1e-9:
        raise ValueError(f"transform with a non-finite value or a zero quaternion: {msg!r}")
    return pose(xyz, q)


def head_chain(torso: float, pan: float, tilt: float) -> list[tuple[str, str, np.ndarray]]:
    """The moving part of the head chain: (parent, child, pose) from base_link to the tilt."""
    x, y, z = TORSO_ORIGIN
    pan_pose = from_rpy(PAN_ORIGIN, (0.0, 0.0, pan))
    tilt_pose = from_rpy(TILT_ORIGIN, (0.0, tilt, 0.0))
    return [(BASE_FRAME, TORSO_FRAME, from_rpy((x, y, z + torso), (0.0, 0.0, 0.0))),
            (TORSO_FRAME, PAN_FRAME, pan_pose), (PAN_FRAME, TILT_FRAME, tilt_pose)]


def static_chain() -> list[tuple[str, str, np.ndarray]]:
    """The fixed joints from the tilt link to the optical frame."""
    return [(parent, child, from_rpy(xyz, rpy)) for parent, child, xyz, rpy in STATIC_CHAIN]


def camera_in_base(torso: float, pan: float, tilt: float) -> np.ndarray:
    """T_base_camera: the RGB optical frame in base_link."""
    out = np.eye(4)
    for _, _, p in head_chain(torso, pan, tilt) + static_chain():
        out = out @ p
    return out


def point_head(target: Sequence[float], torso: float) -> tuple[float, float]:
    """Pan and tilt (rad, within the joints' limits) that aim the head's x axis at
    ``target`` (base_link), as Fetch's point_head controller does."""
    x, y, z = TORSO_ORIGIN
    pan_origin = np.array([x, y, z + torso]) + PAN_ORIGIN
    d = np.asarray(target, dtype=float) - pan_origin
    pan = float(np.clip(math.atan2(d[1], d[0]), *PAN_LIMITS))
    # The tilt axis sits TILT_ORIGIN ahead of the pan axis, turned with it.
    tilt_origin = pan_origin + np.array([math.cos(pan) * TILT_ORIGIN[0],
                                         math.sin(pan) * TILT_ORIGIN[0], TILT_ORIGIN[2]])
    d = np.asarray(target, dtype=float) - tilt_origin
    tilt = float(np.clip(math.atan2(-d[2], math.hypot(d[0], d[1])), *TILT_LIMITS))
    return pan, tilt
