"""Fetch kinematics: the model matches the reference numbers, IK reaches the shelf and refuses
what it cannot reach."""

from __future__ import annotations

import math

import numpy as np
import pytest

from staxbt.config import DEFAULT
from staxbt.motion.kinematics import (
    ARM_JOINTS,
    FetchArm,
    rotation_angle,
)
from staxbt.motion.tool import DEFAULT_TOOL, WORKING_ROTATION, working_pose

POSITION_TOL, ANGLE_TOL = DEFAULT.motion.ik_position_tolerance, DEFAULT.motion.ik_angle_tolerance

# TCP positions inside the shelf (shelf frame, m) that the default placement (the middle
# station, the shelf floor 0.55 m up) reaches.
SHELF_POSES = [(0.0, -0.1, 0.2), (0.2, 0.0, 0.06), (-0.2, -0.15, 0.3), (0.1, 0.15, 0.12),
               (-0.3, -0.15, 0.2), (0.25, 0.2, 0.25)]


def _solve(arm: FetchArm, position: tuple[float, float, float]) -> np.ndarray | None:
    for seed in arm.seeds():
        q = arm.ik(working_pose(position), seed)
        if q is not None:
            return q
    return None


def test_joint_limits_come_from_the_reference(arm: FetchArm) -> None:
    limits = dict(zip(ARM_JOINTS, zip(arm.limits.lower, arm.limits.upper, strict=True),
                      strict=True))
    assert limits["shoulder_pan_joint"] == pytest.approx((-1.6056, 1.6056))
    assert limits["elbow_flex_joint"] == pytest.approx((-2.251, 2.251))
    velocity = dict(zip(ARM_JOINTS, arm.limits.velocity, strict=True))
    assert velocity["shoulder_lift_joint"] == 1.0  # the planning limit, below the URDF's 1.454
    assert velocity["elbow_flex_joint"] == 1.5
    assert velocity["wrist_roll_joint"] == 2.26
    assert np.all(arm.limits.acceleration > 0) and np.all(arm.limits.jerk > 0)


def test_zero_configuration_matches_the_reference_chain(arm: FetchArm) -> None:
    # All joint origins add up along base x: -0.086875 + 0.119525 + 0.117 + 0.219 + 0.133 +
    # 0.197 + 0.1245 + 0.1385 + 0.16645 + 0.228 (TCP); height 0.37743 + torso + 0.34858 + 0.06
    # - 0.045 above the ground.
    pose = np.linalg.inv(arm.base_pose) @ arm.fk(np.zeros(7))
    assert pose[:3, 3] == pytest.approx([1.3561, 0.0, 0.74101 + arm.placement.torso], abs=1e-5)
    assert np.allclose(pose[:3, :3], np.eye(3), atol=1e-5)  # SAPIEN poses are float32


def test_tool_constants_match_the_urdf(arm: FetchArm) -> None:
    poses = arm.link_poses(arm.home)
    in_gripper = np.linalg.inv(poses["gripper_link"]) @ poses["tcp"]
    assert in_gripper[:3, 3] == pytest.approx(DEFAULT_TOOL.tcp_in_gripper, abs=1e-6)
    assert np.allclose(in_gripper[:3, :3], np.eye(3), atol=1e-6)


def test_home_is_level_outside_the_shelf_and_clear(arm: FetchArm) -> None:
    pose = arm.fk(arm.home)
    assert rotation_angle(pose[:3, :3], WORKING_ROTATION) < math.radians(0.5)
    assert pose[1, 3] > arm.config.shelf.depth / 2 + 0.1  # in front of the opening
    assert arm.within_limits(arm.home)
    assert arm.shelf_contact(arm.home) is None
    assert arm.body_contact() is None


@pytest.mark.parametrize("position", SHELF_POSES)
def test_ik_reaches_shelf_poses(arm: FetchArm, position: tuple[float, float, float]) -> None:
    q = _solve(arm, position)
    assert q is not None
    assert arm.within_limits(q)
    pose = arm.fk(q)
    assert np.linalg.norm(pose[:3, 3] - position) < POSITION_TOL
    assert rotation_angle(pose[:3, :3], WORKING_ROTATION) < ANGLE_TOL
    assert arm.shelf_contact(q) is None


@pytest.mark.parametrize("position", [
    (0.0, -1.1, 0.2),  # 2 m from the base
    (0.0, -0.6, 0.02),  # behind the back wall, at the bottom
    (0.0, 0.0, 2.0),  # far above the shelf
    (1.5, 0.5, 0.2),  # far to the side
])
def test_ik_refuses_unreachable_poses(arm: FetchArm, position: tuple[float, float, float]) -> None:
    for seed in arm.seeds():
        assert arm.ik(working_pose(position), seed) is None


def test_ik_results_stay_within_limits(arm: FetchArm) -> None:
    rng = np.random.default_rng(3)
    for _ in range(30):
        target = working_pose(rng.uniform([-0.5, -0.3, -0.2], [0.5, 0.6, 0.6]))
        q = arm.ik(target, rng.uniform(arm.limits.lower, arm.limits.upper))
        if q is not None:
            assert arm.within_limits(q)
            assert np.linalg.norm(arm.fk(q)[:3, 3] - target[:3, 3]) < POSITION_TOL


def test_ik_from_a_nearby_seed_stays_near_it(arm: FetchArm) -> None:
    q0 = _solve(arm, (0.0, -0.1, 0.2))
    q1 = arm.ik(working_pose((0.0, -0.11, 0.2)), q0)
    assert q1 is not None and np.max(np.abs(q1 - q0)) < 0.1
