"""Arm motions as ``control_msgs/FollowJointTrajectory`` goals, and what their results mean.

A planned motion (:class:`~staxbt.motion.planner.MotionPlan`, ruckig-timed and sampled every
``MotionConfig.sample_period``) is cut where the vacuum switches: the valve is commanded
between goals, never by timing inside one. Each piece becomes one goal for
``arm_with_torso_controller`` (the torso first, held at the placement's height), with the
positions, velocities and accelerations of every sample and header stamp 0 (start now).

Units: seconds, radians (the torso in metres).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from staxbt.motion.kinematics import ARM_JOINTS, TORSO_JOINT
from staxbt.motion.planner import MotionPlan

CONTROLLER_JOINTS = (TORSO_JOINT, *ARM_JOINTS)
ERROR_CODES = {0: "SUCCESSFUL", -1: "INVALID_GOAL", -2: "INVALID_JOINTS",
               -3: "OLD_HEADER_TIMESTAMP", -4: "PATH_TOLERANCE_VIOLATED",
               -5: "GOAL_TOLERANCE_VIOLATED"}
# The goal cannot run as sent (a kinematic failure); the others stop a running motion.
PLANNING_CODES = (-1, -2, -3)


@dataclass(frozen=True)
class Piece:
    """Samples of one goal: ``times`` (T,) s from its start, ``q`` (T, 8) torso + arm."""

    name: str
    times: np.ndarray
    q: np.ndarray

    @property
    def duration(self) -> float:
        return float(self.times[-1])


def pieces(plan: MotionPlan, torso: float) -> list[Piece]:
    """The plan cut at its vacuum dwells ("vacuum on", "vacuum off"), which the valve does:
    one piece for a push, three (to the grasp, the carry, the way out) for a suction move."""
    joints = plan.joints
    names = [s.name for s in plan.segments]
    cut = [i for i, n in enumerate(names) if n in ("vacuum on", "vacuum off")]
    bounds = [-1, *cut, len(names)]
    out = []
    for lo, hi in itertools.pairwise(bounds):
        keep = np.flatnonzero((joints.segment > lo) & (joints.segment < hi))
        if len(keep) == 0:
            continue
        first = max(keep[0] - 1, 0)  # start from the previous piece's last sample
        index = np.arange(first, keep[-1] + 1)
        q = np.column_stack((np.full(len(index), torso), joints.q[index]))
        label = "+".join(dict.fromkeys(names[s] for s in joints.segment[keep]))
        out.append(Piece(label, joints.times[index] - joints.times[index[0]], q))
    return out


def read_joints(msg: dict) -> tuple[float, np.ndarray]:
    """The torso and the arm joints (ARM_JOINTS order) of a ``sensor_msgs/JointState``, by
    name; ValueError naming a joint that is missing or not a finite number."""
    by_name = dict(zip(msg.get("name") or [], msg.get("position") or [], strict=False))
    values = []
    for joint in CONTROLLER_JOINTS:
        v = by_name.get(joint)
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            why = ("missing" if joint not in by_name else
                   "null (NaN on the wire)" if v is None else f"{v!r}")
            raise ValueError(f"{joint} is {why}")
        values.append(float(v))
    return values[0], np.array(values[1:])


def goal_message(piece: Piece) -> dict:
    """The FollowJointTrajectory goal of ``piece``: every sample after the first (the arm is
    there already), with finite-difference velocities and accelerations."""
    t, q = piece.times, piece.q
    if len(t) < 2:
        t, q = np.array([0.0, 1e-2]), np.vstack((q, q))
    v = np.gradient(q, t, axis=0)
    a = np.gradient(v, t, axis=0)
    v[-1] = 0.0  # the motion ends at rest
    a[-1] = 0.0
    points = []
    for k in range(1, len(t)):
        secs = int(t[k])
        points.append({"positions": [float(x) for x in q[k]],
                       "velocities": [float(x) for x in v[k]],
                       "accelerations": [float(x) for x in a[k]], "effort": [],
                       "time_from_start": {"secs": secs,
                                           "nsecs": round((t[k] - secs) * 1e9)}})
    return {"trajectory": {"header": {"seq": 0, "stamp": {"secs": 0, "nsecs": 0},
                                      "frame_id": ""},
                           "joint_names": list(CONTROLLER_JOINTS), "points": points},
            "path_tolerance": [], "goal_tolerance": [],
            "goal_time_tolerance": {"secs": 0, "nsecs": 0}}


def describe_error(result: dict) -> str:
    """``error_code`` and ``error_string`` of a FollowJointTrajectory result, for a message."""
    code = int(result.get("error_code", 0) or 0)
    text = result.get("error_string") or ""
    name = ERROR_CODES.get(code, "UNKNOWN")
    return f"{name} ({code})" + (f": {text}" if text else "")
