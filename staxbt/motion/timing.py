"""Time-parameterisation with ruckig: jerk-limited, rest-to-rest, sampled at a fixed period.

A straight Cartesian segment is timed along its path length s (1-DoF ruckig under the tool's
velocity, acceleration and jerk limits), so the tool moves on the line exactly and only its
speed profile comes from ruckig. A joint-space move (the transit to a path's start and the
reset to home) is timed with 7-DoF ruckig, all joints synchronised to arrive together.

Durations are whole multiples of the sample period (ruckig's discrete duration), so the samples
``k * period`` end exactly on the target. Units: metres or radians, seconds.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from ruckig import DurationDiscretization, InputParameter, Result, Ruckig, Trajectory

from staxbt.config import MotionConfig


@dataclass(frozen=True)
class CartesianLimits:
    """Limits on the tool's speed along its path: m/s, m/s², m/s³."""

    velocity: float
    acceleration: float
    jerk: float

    @classmethod
    def from_config(cls, motion: MotionConfig) -> CartesianLimits:
        return cls(motion.tool_max_velocity, motion.tool_max_acceleration, motion.tool_max_jerk)

    def scaled(self, k: float) -> CartesianLimits:
        """Limits that give the same motion ``1/k`` times slower (v·k, a·k², j·k³)."""
        return CartesianLimits(self.velocity * k, self.acceleration * k**2, self.jerk * k**3)


@dataclass(frozen=True)
class Timing:
    """Samples of a timed motion: ``times`` (T,) from 0, and (T, n) positions, velocities and
    accelerations (n = 1 for a path length, 3 for a line, 7 for joints)."""

    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray

    @property
    def duration(self) -> float:
        return float(self.times[-1])


class TimingError(RuntimeError):
    """ruckig found no trajectory (invalid limits or input); a programming error, not a plan
    outcome."""


def time_path(length: float, limits: CartesianLimits, sample_period: float) -> Timing:
    """Path length s(t) from 0 to ``length`` (m), at rest at both ends; (T, 1) arrays."""
    return _time(np.zeros(1), np.array([length]), np.array([limits.velocity]),
                 np.array([limits.acceleration]), np.array([limits.jerk]), sample_period)


def time_line(start: np.ndarray, end: np.ndarray, limits: CartesianLimits,
              sample_period: float) -> Timing:
    """Tool positions along the straight line from ``start`` to ``end`` (shelf frame, m)."""
    start, end = np.asarray(start, dtype=float), np.asarray(end, dtype=float)
    length = float(np.linalg.norm(end - start))
    path = time_path(length, limits, sample_period)
    direction = (end - start) / length if length > 0 else np.zeros(3)
    return Timing(path.times, start + path.positions * direction,
                  path.velocities * direction, path.accelerations * direction)


def time_joint_move(q0: np.ndarray, q1: np.ndarray, velocity: np.ndarray,
                    acceleration: np.ndarray, jerk: np.ndarray, sample_period: float) -> Timing:
    """A synchronised joint-space move from ``q0`` to ``q1`` (rad), at rest at both ends."""
    return _time(np.asarray(q0, dtype=float), np.asarray(q1, dtype=float), velocity,
                 acceleration, jerk, sample_period)


def _time(start: np.ndarray, target: np.ndarray, velocity: np.ndarray,
          acceleration: np.ndarray, jerk: np.ndarray, period: float) -> Timing:
    dofs = len(start)
    otg = Ruckig(dofs, period)
    inp = InputParameter(dofs)
    inp.current_position = start.tolist()
    inp.current_velocity = [0.0] * dofs
    inp.current_acceleration = [0.0] * dofs
    inp.target_position = target.tolist()
    inp.target_velocity = [0.0] * dofs
    inp.target_acceleration = [0.0] * dofs
    inp.max_velocity = np.asarray(velocity, dtype=float).tolist()
    inp.max_acceleration = np.asarray(acceleration, dtype=float).tolist()
    inp.max_jerk = np.asarray(jerk, dtype=float).tolist()
    inp.duration_discretization = DurationDiscretization.Discrete
    trajectory = Trajectory(dofs)
    result = otg.calculate(inp, trajectory)
    if result not in (Result.Working, Result.Finished):
        raise TimingError(f"ruckig: {result} for {start} -> {target}")
    steps = round(trajectory.duration / period)
    times = np.arange(steps + 1) * period
    samples = [trajectory.at_time(t) for t in times]
    positions = np.array([s[0] for s in samples]).reshape(len(times), dofs)
    positions[-1] = target  # exact end: the duration is a multiple of the period
    velocities = np.array([s[1] for s in samples]).reshape(len(times), dofs)
    accelerations = np.array([s[2] for s in samples]).reshape(len(times), dofs)
    velocities[-1] = accelerations[-1] = 0.0  # at rest (ruckig leaves ~1e-16)
    return Timing(times, positions, velocities, accelerations)
