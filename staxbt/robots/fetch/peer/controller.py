"""The Fetch's joint trajectory controller as the peer runs it (robot_controllers' rules).

A ``control_msgs/FollowJointTrajectory`` goal is checked and turned into a
:class:`Trajectory` that the simulated joints follow in simulated time:

- joints by name; a name the controller does not drive → INVALID_JOINTS (the goal is aborted,
  not rejected, as Fetch's SimpleActionServer does); joints the goal leaves out hold still;
- ``time_from_start`` strictly increasing and a position for every joint → else INVALID_GOAL;
- header stamp 0 means now; the way from the current positions to the first point is
  interpolated over that point's ``time_from_start``;
- between points a cubic Hermite spline on positions and velocities (linear when a goal has
  no velocities);
- at the end every joint must be within the goal tolerance (0.02 rad) of the last point.

Units: seconds (simulated), radians and metres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from staxbt.robots.fetch.arm import ERROR_CODES

SUCCESSFUL, INVALID_GOAL, INVALID_JOINTS = 0, -1, -2
OLD_HEADER_TIMESTAMP, PATH_TOLERANCE_VIOLATED, GOAL_TOLERANCE_VIOLATED = -3, -4, -5
ERROR_NAMES = ERROR_CODES  # FollowJointTrajectory's result codes, named once (arm.py)
GOAL_TOLERANCE = 0.02  # rad (m for the torso): robot_controllers' default


class GoalError(ValueError):
    """A goal the controller will not run: ``code`` is its FollowJointTrajectory error code."""

    def __init__(self, code: int, text: str) -> None:
        super().__init__(text)
        self.code = code


def duration(msg: dict) -> float:
    """A ROS duration or time ({secs, nsecs}) in seconds."""
    return float(msg.get("secs", 0)) + 1e-9 * float(msg.get("nsecs", 0))


@dataclass(frozen=True)
class Trajectory:
    """A checked goal in the controller's joint order: it starts at ``start`` (s, sim time)
    from ``q0``; ``times`` (K,) s after the start, ``positions`` and ``velocities`` (K, n)."""

    joints: tuple[str, ...]
    start: float
    q0: np.ndarray
    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray | None

    @property
    def end(self) -> float:
        return self.start + float(self.times[-1])

    @property
    def final(self) -> np.ndarray:
        return self.positions[-1]

    def at(self, t: float) -> np.ndarray:
        """The commanded positions at sim time ``t`` (held at the last point after the end)."""
        s = t - self.start
        if s >= self.times[-1]:
            return self.positions[-1].copy()
        k = int(np.searchsorted(self.times, s, side="right"))
        t0 = 0.0 if k == 0 else float(self.times[k - 1])
        p0 = self.q0 if k == 0 else self.positions[k - 1]
        v0 = np.zeros_like(p0) if k == 0 or self.velocities is None else self.velocities[k - 1]
        t1, p1 = float(self.times[k]), self.positions[k]
        v1 = np.zeros_like(p1) if self.velocities is None else self.velocities[k]
        h = t1 - t0
        u = min(max((s - t0) / h, 0.0), 1.0)
        if self.velocities is None:
            return p0 + u * (p1 - p0)
        h00, h10 = 2 * u**3 - 3 * u**2 + 1, u**3 - 2 * u**2 + u
        h01, h11 = -2 * u**3 + 3 * u**2, u**3 - u**2
        return h00 * p0 + h10 * h * v0 + h01 * p1 + h11 * h * v1


def parse_goal(goal: dict, joints: tuple[str, ...], current: np.ndarray,
               now: float) -> Trajectory:
    """The trajectory of a FollowJointTrajectory goal for a controller driving ``joints`` whose
    positions are ``current`` at sim time ``now``; GoalError with its code otherwise."""
    traj = goal.get("trajectory") or {}
    names = list(traj.get("joint_names") or [])
    unknown = [n for n in names if n not in joints]
    if not names or unknown:
        raise GoalError(INVALID_JOINTS, f"joints {unknown or names} are not driven by this "
                        f"controller ({', '.join(joints)})")
    if len(set(names)) != len(names):
        raise GoalError(INVALID_JOINTS, f"a joint is named twice in {names}")
    points = traj.get("points") or []
    if not points:
        raise GoalError(INVALID_GOAL, "a trajectory without points")
    index = [joints.index(n) for n in names]
    times, positions, velocities = [], [], []
    with_velocities = all(len(p.get("velocities") or []) == len(names) for p in points)
    for k, point in enumerate(points):
        pos = point.get("positions") or []
        if len(pos) != len(names) or any(v is None or not math.isfinite(v) for v in pos):
            raise GoalError(INVALID_GOAL, f"point {k}: needs a finite position for each of "
                            f"the {len(names)} joints")
        full = current.copy()
        full[index] = pos
        positions.append(full)
        vel = np.zeros(len(joints))
        if with_velocities:
            vel[index] = [0.0 if v is None else v for v in point["velocities"]]
        velocities.append(vel)
        times.append(duration(point.get("time_from_start") or {}))
    times_a = np.array(times)
    if times_a[0] < 0 or np.any(np.diff(times_a) <= 0) or times_a[-1] <= 0:
        raise GoalError(INVALID_GOAL, "time_from_start must increase from point to point")
    stamp = duration((traj.get("header") or {}).get("stamp") or {})
    start = now if stamp == 0 else stamp
    if start + times_a[-1] < now:
        raise GoalError(OLD_HEADER_TIMESTAMP, "every point of the trajectory is in the past")
    if times_a[0] == 0:  # a first point at the start: reached at once from where the arm is
        times_a = times_a.copy()
        times_a[0] = 1e-3
    return Trajectory(joints, start, current.copy(), times_a, np.array(positions),
                      np.array(velocities) if with_velocities else None)


def within_goal_tolerance(q: np.ndarray, trajectory: Trajectory,
                          tolerance: float = GOAL_TOLERANCE) -> bool:
    return bool(np.all(np.abs(q - trajectory.final) <= tolerance))
