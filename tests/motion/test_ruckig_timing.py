"""ruckig timing: limits hold at every sample, rest to rest, exact end points."""

from __future__ import annotations

import numpy as np
import pytest

from staxbt.config import DEFAULT
from staxbt.motion.timing import CartesianLimits, time_joint_move, time_line, time_path

LIMITS = CartesianLimits.from_config(DEFAULT.motion)
PERIOD = DEFAULT.motion.sample_period
TOL = 1e-6


def _within(values: np.ndarray, limit: float | np.ndarray) -> bool:
    return bool(np.all(np.abs(values) <= np.asarray(limit) * (1 + TOL) + 1e-12))


@pytest.mark.parametrize("length", [0.3, 0.02, 1.2, 0.1234])
def test_path_respects_limits_at_every_sample(length: float) -> None:
    t = time_path(length, LIMITS, PERIOD)
    s, v, a = t.positions[:, 0], t.velocities[:, 0], t.accelerations[:, 0]
    assert _within(v, LIMITS.velocity)
    assert _within(a, LIMITS.acceleration)
    # Finite differences: velocity from positions, jerk from accelerations (the mean value
    # theorem bounds both by the true maxima).
    assert _within(np.diff(s) / PERIOD, LIMITS.velocity)
    assert _within(np.diff(a) / PERIOD, LIMITS.jerk)
    assert np.all(np.diff(s) >= -1e-12)  # rest to rest along a line never backs up


@pytest.mark.parametrize("length", [0.3, 0.02, 1.2])
def test_path_starts_and_ends_at_rest_on_target(length: float) -> None:
    t = time_path(length, LIMITS, PERIOD)
    assert t.times[0] == 0.0
    assert t.positions[0, 0] == 0.0 and t.positions[-1, 0] == length
    assert t.velocities[0, 0] == 0.0 and t.velocities[-1, 0] == 0.0
    assert t.accelerations[0, 0] == 0.0 and t.accelerations[-1, 0] == 0.0
    assert np.allclose(np.diff(t.times), PERIOD)  # uniform: the duration is whole periods
    assert t.duration == pytest.approx(PERIOD * (len(t.times) - 1))


def test_long_path_cruises_at_the_velocity_limit() -> None:
    t = time_path(1.2, LIMITS, PERIOD)
    # (just under it: the duration is rounded up to whole sample periods)
    assert t.velocities[:, 0].max() == pytest.approx(LIMITS.velocity, rel=0.01)


def test_zero_length_is_one_sample() -> None:
    t = time_path(0.0, LIMITS, PERIOD)
    assert len(t.times) == 1 and t.duration == 0.0


def test_scaled_limits_slow_the_same_motion_down() -> None:
    fast, slow = time_path(0.4, LIMITS, PERIOD), time_path(0.4, LIMITS.scaled(0.5), PERIOD)
    assert slow.duration == pytest.approx(2 * fast.duration, abs=2 * PERIOD)
    assert slow.velocities.max() == pytest.approx(0.5 * fast.velocities.max(), rel=0.02)


def test_line_stays_on_the_line() -> None:
    start, end = np.array([0.1, 0.3, 0.2]), np.array([-0.2, 0.1, 0.25])
    t = time_line(start, end, LIMITS, PERIOD)
    assert np.allclose(t.positions[0], start) and np.allclose(t.positions[-1], end)
    direction = (end - start) / np.linalg.norm(end - start)
    offsets = t.positions - start
    along = offsets @ direction
    assert np.allclose(offsets, np.outer(along, direction), atol=1e-12)
    speed = np.linalg.norm(t.velocities, axis=1)
    assert _within(speed, LIMITS.velocity)


def test_joint_move_respects_each_joint_limit() -> None:
    q0 = np.zeros(7)
    q1 = np.array([1.0, -0.5, 2.0, 0.3, -1.5, 0.8, 3.0])
    v = np.array([1.256, 1.0, 1.57, 1.5, 1.57, 2.26, 2.26])
    a = np.array([1.5, 1.0, 1.5, 1.5, 1.5, 2.5, 2.5])
    j = 5 * a
    t = time_joint_move(q0, q1, v, a, j, PERIOD)
    assert np.allclose(t.positions[0], q0) and np.allclose(t.positions[-1], q1)
    assert _within(t.velocities, v) and _within(t.accelerations, a)
    assert _within(np.diff(t.positions, axis=0) / PERIOD, v)
    assert np.all(t.velocities[-1] == 0.0)
