"""Planning actions into checked joint trajectories, and failures as values."""

from __future__ import annotations

import numpy as np
import pytest

from staxbt.config import DEFAULT
from staxbt.motion.kinematics import FetchArm
from staxbt.motion.path import entry_y
from staxbt.motion.planner import KinematicFailure, MotionPlan, plan, reset_plan
from staxbt.motion.tool import working_pose
from staxbt.world.action import Action
from staxbt.world.objects import ShelfObject

BOX = ShelfObject.cuboid("box", (0.08, 0.08, 0.12), (0.0, 0.0, 0.0))
PUSH = Action("push", "box", dx=0.10)
REARRANGE = Action("rearrange", "box", dx=0.2, dy=-0.1, lift_z=0.13, place_z=0.13,
                   q=(0.0, 0.0, 0.12))
PERIOD = DEFAULT.motion.sample_period


def _plan(action: Action, arm: FetchArm, **kwargs) -> MotionPlan:
    result = plan(action, BOX, arm, DEFAULT, **kwargs)
    assert isinstance(result, MotionPlan), result
    return result


def _assert_feasible(p: MotionPlan, arm: FetchArm) -> None:
    """Joint position and velocity limits on the whole trajectory, uniform time steps."""
    j = p.joints
    assert np.allclose(np.diff(j.times), PERIOD)
    assert p.duration == pytest.approx(j.times[-1])
    assert arm.within_limits(j.q)
    speeds = np.abs(np.diff(j.q, axis=0)) / np.diff(j.times)[:, None]
    assert np.all(speeds <= arm.limits.velocity * (1 + 1e-6))
    assert np.all(np.diff(j.segment) >= 0)
    assert len(j.q) == len(j.vacuum) == len(j.segment) == len(p.tool.positions)


def _assert_tool_follows_the_joints(p: MotionPlan, arm: FetchArm) -> None:
    for k in range(0, len(p.joints.times), 7):
        pose = arm.fk(p.joints.q[k])
        assert np.linalg.norm(pose[:3, 3] - p.tool.positions[k]) < 1e-3


def test_push_plan(arm: FetchArm) -> None:
    p = _plan(PUSH, arm)
    assert [s.name for s in p.segments] == ["transit", "approach", "insert", "push", "back off",
                                          "retract"]
    _assert_feasible(p, arm)
    _assert_tool_follows_the_joints(p, arm)
    assert np.allclose(p.joints.q[0], arm.home)
    assert not p.joints.vacuum.any()
    assert p.tool.positions[-1] == pytest.approx(p.segments[-1].end)
    # The blade pushes along x only.
    push = p.tool.positions[p.joints.segment == 3]
    assert np.ptp(push[:, 1]) < 1e-9 and np.ptp(push[:, 2]) < 1e-9


def test_suction_plan(arm: FetchArm) -> None:
    p = _plan(REARRANGE, arm)
    names = [s.name for s in p.segments]
    assert names == ["transit", "approach", "contact", "vacuum on", "lift", "pull out",
                     "translate", "push in", "lower", "vacuum off", "rise", "retract"]
    _assert_feasible(p, arm)
    _assert_tool_follows_the_joints(p, arm)
    on = [names.index(n) for n in ("vacuum on", "lift", "pull out", "translate", "push in",
                                   "lower")]
    assert np.array_equal(p.joints.vacuum, np.isin(p.joints.segment, on))
    # The dwells hold still while the vacuum changes.
    dwell = p.joints.q[p.joints.segment == names.index("vacuum on")]
    assert len(dwell) > 1 and np.ptp(dwell, axis=0).max() == 0.0


def test_plans_chain_from_the_current_state(arm: FetchArm) -> None:
    first = _plan(PUSH, arm)
    second = _plan(REARRANGE, arm, current_q=first.final_q)
    assert np.allclose(second.joints.q[0], first.final_q)
    _assert_feasible(second, arm)


def test_unreachable_action_names_the_segment(arm: FetchArm) -> None:
    far = Action("rearrange", "box", dx=2.0, lift_z=0.13, place_z=0.13, q=(0.0, 0.0, 0.12))
    failure = plan(far, BOX, arm, DEFAULT)
    assert isinstance(failure, KinematicFailure)
    assert failure.segment == "translate"
    assert "no IK solution" in failure.reason
    assert failure.sample_index is not None and failure.position is not None


def test_tool_driven_into_the_shelf_frame_is_a_failure(arm: FetchArm) -> None:
    # Pushing towards -x from beside the right wall: the tool does not fit between the box
    # and the wall, and the first knot inside the opening hits the front frame.
    box = ShelfObject.cuboid("box", (0.06, 0.06, 0.12), (0.36, 0.0, 0.0))
    failure = plan(Action("push", "box", dx=-0.1), box, arm, DEFAULT)
    assert isinstance(failure, KinematicFailure)
    assert failure.segment == "approach"
    assert "hits the shelf's front frame, right" in failure.reason


def test_malformed_action_is_a_failure_not_an_exception(arm: FetchArm) -> None:
    failure = plan(Action("push", "box", dx=0.0), BOX, arm, DEFAULT)
    assert isinstance(failure, KinematicFailure) and failure.segment == "path"


def test_fast_tool_limits_are_retimed_to_the_joint_limits(arm: FetchArm) -> None:
    fast = DEFAULT.with_overrides(motion={"tool_max_velocity": 3.0,
                                          "tool_max_acceleration": 30.0,
                                          "tool_max_jerk": 600.0})
    result = plan(REARRANGE, BOX, arm, fast)
    assert isinstance(result, MotionPlan), result
    assert min(result.speed_scales) < 1.0
    _assert_feasible(result, arm)


def test_reset_from_inside_the_shelf_withdraws_first(arm: FetchArm) -> None:
    p = _plan(REARRANGE, arm)
    inside = p.joints.q[np.flatnonzero(p.joints.segment == 4)[-1]]  # the end of the lift
    reset = reset_plan(inside, arm, DEFAULT)
    assert [s.name for s in reset.segments] == ["withdraw", "home"]
    withdraw_end = reset.tool.positions[reset.joints.segment == 0][-1]
    assert withdraw_end[1] == pytest.approx(entry_y(DEFAULT))
    assert np.allclose(reset.final_q, arm.home)
    _assert_feasible(reset, arm)


def test_reset_from_outside_goes_straight_home(arm: FetchArm) -> None:
    start = _plan(PUSH, arm).final_q  # the tool at the entry pose, in front of the shelf
    reset = reset_plan(start, arm, DEFAULT)
    assert [s.name for s in reset.segments] == ["home"]
    assert np.allclose(reset.joints.q[0], start) and np.allclose(reset.final_q, arm.home)
    _assert_feasible(reset, arm)


def test_a_pose_no_seed_reaches_ends_the_search_over_start_solutions(arm: FetchArm,
                                                                    monkeypatch) -> None:
    # Every start solution's path must pass a point out of reach: tracking it from the other
    # starts (up to six, each tens of IK knots) would end there again. A point some seed
    # reaches (the tracking from one start lost it) lets the next start try.
    import staxbt.motion.planner as planner

    ends = []
    real = planner._plan_from

    def tracked(*args):
        try:
            return real(*args)
        except planner._PlanError as failed:
            ends.append(failed.unsolved)
            raise

    monkeypatch.setattr(planner, "_plan_from", tracked)
    far = Action("rearrange", "box", dx=2.0, lift_z=0.13, place_z=0.13, q=(0.0, 0.0, 0.12))
    failure = plan(far, BOX, arm, DEFAULT)
    assert isinstance(failure, KinematicFailure) and "no IK solution" in failure.reason
    assert 1 <= len(ends) < DEFAULT.motion.max_start_attempts
    assert ends[-1] is not None and not planner._solvable(arm, ends[-1], arm.home)
    assert all(p is None or planner._solvable(arm, p, arm.home) for p in ends[:-1])
    assert np.allclose(failure.position, ends[-1])
    ends.clear()
    assert isinstance(plan(PUSH, BOX, arm, DEFAULT), MotionPlan) and ends == []


def test_the_ik_step_comes_from_the_config(arm: FetchArm) -> None:
    # [motion] ik_step spaces the planner's knots (and the hand check's samples).
    from staxbt.motion.path import tool_path
    from staxbt.motion.planner import _track

    segment = next(s for s in tool_path(PUSH, BOX, DEFAULT) if s.name == "push")
    first = arm.ik(working_pose(segment.start), arm.home)
    assert first is not None
    coarse = DEFAULT.with_overrides(motion={"ik_step": 0.04})
    fine, wide = (_track(segment, first, arm, c, None)[0] for c in (DEFAULT, coarse))
    assert len(fine) >= 1 + np.ceil(segment.length / 0.01) > len(wide) >= 2
