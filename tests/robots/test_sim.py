"""The SAPIEN robot: moves end where the first-order model says, suction lets go, stacks stand,
physical outcomes are detected, kinematic failures are recovered, observations match foss."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from staxbt.bt.recorder import read_recording
from staxbt.bt.trial import run_tree_trial
from staxbt.config import DEFAULT
from staxbt.episode import execute_first_feasible, run_episode
from staxbt.motion.kinematics import sapien
from staxbt.motion.planner import KinematicFailure
from staxbt.motion.tool import DEFAULT_TOOL, working_pose
from staxbt.perception.belief import Belief, perceive
from staxbt.policies.base import PolicyBase, make_policy
from staxbt.robots.base import Motion, Outcome
from staxbt.robots.foss import FossRobot
from staxbt.robots.guarded import as_executed, guarded_move
from staxbt.robots.reach import reachable
from staxbt.robots.sim import SimError, SimRobot
from staxbt.robots.sim.camera import vulkan_problem
from staxbt.robots.sim.outcomes import classify
from staxbt.robots.sim.state import reconstruct, tilt
from staxbt.world.action import Action
from staxbt.world.first_order import apply_action
from staxbt.world.geometry import collide
from staxbt.world.objects import FLOOR
from staxbt.world.scene import Scene

from helpers import box, generated, make_state, stacked_shelf, target_at

CONFIG = DEFAULT
ACCURACY = 5e-3  # m: the bound between the physics and the first-order model

# A stack in the middle, a cuboid and a cylinder beside it, and a lone small box in front.
SHELF = stacked_shelf()
PUSH = Action("push", "c", dx=0.08)
REARRANGE = Action("rearrange", "a", dx=-0.05, dy=-0.12, lift_z=0.13, place_z=0.13,
                   q=(0.2, -0.05, 0.12))
DESTACK = Action("destack", "top", dx=0.2, dy=0.05, dz=-0.12, lift_z=0.21, place_z=0.09,
                 q=(0.0, 0.0, 0.20))
STACK = Action("stack", "s", dx=0.3, dy=-0.2, dz=0.12, support="a", lift_z=0.19, place_z=0.19,
               q=(-0.1, 0.15, 0.06))


def _robot(state=SHELF, **kwargs) -> SimRobot:
    return SimRobot(CONFIG, Scene(state), **kwargs)


def _predicted(robot: SimRobot, action: Action):
    return apply_action(robot.true_state(), action, CONFIG.actions).state


def _error(robot: SimRobot, predicted, object_id: str) -> float:
    return float(np.linalg.norm(np.subtract(robot.true_state().get(object_id).position,
                                            predicted.get(object_id).position)))


def _centre_error(robot: SimRobot, state) -> float:
    """Largest distance (m) between a body's physics pose and the state's object centre."""
    poses = robot.world.poses()
    worst = 0.0
    for obj in state.all_objects():
        x, y, z = obj.position
        centre = np.array([x, y, z + obj.height / 2])
        worst = max(worst, float(np.linalg.norm(poses[obj.id][:3, 3] - centre)))
    return worst


def _done(action: Action):
    """A robot on SHELF that executed ``action`` as asked, and the first-order prediction."""
    robot = _robot()
    predicted = _predicted(robot, action)
    outcome = robot.execute(action)
    assert outcome.status == "done", outcome
    return robot, predicted


@pytest.mark.parametrize("action", [PUSH, REARRANGE], ids=["push", "rearrange"])
def test_move_ends_where_the_first_order_model_says(action: Action) -> None:
    robot, predicted = _done(action)
    assert _error(robot, predicted, action.object_id) < ACCURACY
    assert _centre_error(robot, predicted) < ACCURACY  # the raw physics poses, not snapped
    assert robot.true_state().support == predicted.support


def test_suction_is_released_after_the_move() -> None:
    robot = _robot()
    motion = robot.plan(REARRANGE)
    robot.start(motion)
    held = set()
    while (outcome := robot.step()) is None:
        held.add(robot.holding())
    assert outcome.status == "done"
    assert "a" in held  # it was carried
    assert robot.holding() is None
    body = robot.world.bodies["a"]
    assert np.linalg.norm(body.linear_velocity) < 1e-3  # resting, not hanging on the cup
    assert robot.true_state().get("a").bottom == 0.0


def test_destack_of_the_top_leaves_the_base_standing() -> None:
    robot, predicted = _done(DESTACK)
    state = robot.true_state()
    assert state.support["top"] == FLOOR
    assert _error(robot, predicted, "top") < ACCURACY
    assert state.get("base") == SHELF.get("base")  # not moved beyond the 1 mm deadband
    assert tilt(robot.world.poses()["base"]) < math.radians(1.0)


def test_stack_onto_another_object() -> None:
    robot, predicted = _done(STACK)
    state = robot.true_state()
    assert state.support["s"] == "a"
    assert state.get("s").bottom == pytest.approx(state.get("a").top)
    assert _error(robot, predicted, "s") < ACCURACY
    assert not state.violations()


def test_forced_kinematic_failure_then_reset_then_success() -> None:
    robot = _robot(fail_plans=1)
    failed = robot.execute(PUSH)
    assert failed.kinematic and failed.segment == "transit"
    assert robot.true_state() == SHELF  # nothing moved
    assert robot.reset_arm().status == "done"
    assert robot.execute(PUSH).status == "done"


def test_the_runners_recovery_saves_a_forced_failure() -> None:
    robot = _robot(fail_plans=1)
    action, outcome, tried = execute_first_feasible(robot, [PUSH])
    assert action == PUSH and outcome.status == "done" and tried == ()
    assert outcome.details[0][0] == "retried after"
    assert [o.status for _, o in robot.history] == ["kinematic_failure", "done"]


def test_unmoved_generated_scene_is_its_own_true_state() -> None:
    scene = generated(10, 1, 0)[0]
    robot = SimRobot(CONFIG, scene)
    assert robot.true_state() == scene.state
    assert _centre_error(robot, scene.state) < 1e-3


def test_observation_has_the_foss_format() -> None:
    sim, foss = _robot().observe(), FossRobot(CONFIG, Scene(SHELF)).observe()
    for name in ("rgb", "depth", "segmentation"):
        a, b = getattr(sim, name), getattr(foss, name)
        assert a.shape == b.shape and a.dtype == b.dtype
        assert np.array_equal(a, b)
    assert sim.labels == foss.labels and sim.target_label == foss.target_label
    assert sim.target_pixels_alone == foss.target_pixels_alone
    assert sim.camera == foss.camera


def test_first_order_refusal_is_not_executed() -> None:
    robot = _robot()
    outcome = robot.execute(Action("push", "top", dx=0.1))  # a stack top is never pushed
    assert outcome.status == "refused" and not outcome.executed
    assert robot.true_state() == SHELF and robot.sim_time == 0.0


def test_push_into_a_wall_stops_at_the_contact() -> None:
    robot = _robot()
    predicted = _predicted(robot, Action("push", "a", dx=0.3))
    outcome = robot.execute(Action("push", "a", dx=0.3))
    assert outcome.status == "stopped" and "wall" in outcome.reason
    assert _error(robot, predicted, "a") < ACCURACY
    assert robot.true_state().get("a").prism.x1 == pytest.approx(0.4, abs=ACCURACY)


def test_a_push_whose_tool_cannot_get_in_is_a_blocked_step() -> None:
    # "n" stands in front of "a", in the corridor the tool enters by to push a's -x face.
    state = make_state([box("a", (0.06, 0.06, 0.10), (0.0, -0.1, 0.0)),
                        box("n", (0.04, 0.04, 0.10), (-0.06, 0.0, 0.0))])
    push = Action("push", "a", dx=0.1)
    assert apply_action(state, push, CONFIG.actions).status == "done"  # the thin-blade model
    robot = _robot(state)
    # A motion, not a planning answer: the tree's ExecuteMotion reports it as a step, as the
    # episode runner counts it.
    assert isinstance(robot.plan(push), Motion)
    robot = _robot(state)
    outcome = robot.execute(push)
    assert outcome.status == "blocked" and outcome.blocked_by == "n" and outcome.executed
    assert "way in" in outcome.reason and robot.true_state() == state
    assert collide(outcome.felt, state.get("n").prism, 0.0)  # the tool felt n
    reach = FossRobot(CONFIG.with_overrides(motion={"foss_reach": True}), Scene(state))
    assert isinstance(reach.plan(push), Motion)
    assert reach.execute(push).status == "blocked"


def test_a_push_stops_where_the_tool_meets_an_object_in_front() -> None:
    # "f" stands in front of a's path: a slides past it, but the tool's shaft would not.
    state = make_state([box("a", (0.06, 0.06, 0.06), (0.0, -0.1, 0.0)),
                        box("f", (0.06, 0.06, 0.06), (0.1, 0.05, 0.0))])
    push = Action("push", "a", dx=0.2)
    executed, prediction = guarded_move(push, state, CONFIG)
    # The tool's +x side starts push_gap short of a's face (x = -0.03), at -0.035, and meets
    # f's face (x = 0.07) after 0.105 m: a, push_gap ahead of it, has moved 0.100 m.
    assert prediction.status == "stopped" and prediction.blocked_by == "f"
    gap = DEFAULT.motion.push_gap
    assert executed.dx == pytest.approx(0.07 - (-0.03 - gap) - gap, abs=1e-9)
    robot = _robot(state)
    outcome = robot.execute(push)
    assert outcome.status == "stopped" and "tool met f" in outcome.reason
    after = robot.true_state()
    assert _error(robot, prediction.state, "a") < ACCURACY
    assert np.linalg.norm(np.subtract(after.get("f").position, state.get("f").position)) < 0.005
    foss = FossRobot(CONFIG.with_overrides(motion={"foss_reach": True}), Scene(state))
    assert foss.execute(push).status == "stopped"
    assert foss.true_state().get("a").position == pytest.approx(after.get("a").position,
                                                                abs=ACCURACY)


def test_another_object_moved_is_knocked() -> None:
    before = make_state([box("a", (0.06, 0.06, 0.10), (0.0, -0.1, 0.0)),
                         box("n", (0.04, 0.04, 0.10), (-0.2, 0.1, 0.0))])
    push = Action("push", "a", dx=0.1)
    prediction = apply_action(before, push, CONFIG.actions)
    after = prediction.state.with_moved("n", (-0.17, 0.1, 0.0), FLOOR)  # 3 cm along
    outcome = classify(push, before, prediction, after, {}, [])
    assert outcome.status == "knocked" and "n moved" in outcome.reason
    assert ("n", "knocked 3.0 cm") in outcome.details


def test_too_heavy_an_object_is_lost_from_the_cup() -> None:
    heavy = CONFIG.with_overrides(objects={"density": 20000.0})  # 15 kg: over the cup's hold
    robot = SimRobot(heavy, Scene(SHELF))
    # Lifted high enough that dragging it along the floor cannot count as holding it.
    outcome = robot.execute(replace(REARRANGE, lift_z=0.17, place_z=0.17))
    assert outcome.status == "suction_lost", outcome
    assert robot.holding() is None


def test_toppling_is_detected_and_the_toppled_object_becomes_its_bounding_box() -> None:
    robot = _robot()
    robot.start(robot.plan(PUSH))
    robot.step()
    # Knock "s" over in the middle of the push: lying on its side, on the floor.
    lying = robot.world.bodies["s"]
    quarter = [math.cos(math.pi / 4), math.sin(math.pi / 4), 0.0, 0.0]
    lying.set_entity_pose(sapien.Pose([-0.1, 0.15, CONFIG.sim.shelf_elevation + 0.03],
                                      quarter))
    while (outcome := robot.step()) is None:
        pass
    assert outcome.status == "toppled" and "s" in outcome.reason
    s = robot.true_state().get("s")
    assert s.shape == "cuboid" and s.size == pytest.approx((0.06, 0.06, 0.06), abs=2e-3)
    assert robot.true_state().support["s"] == FLOOR


def test_the_tool_is_where_the_arm_puts_it() -> None:
    robot = _robot()
    robot.execute(PUSH)
    arm_tcp, tool = robot.world.tcp_link_pose(), robot.tool_pose()
    assert np.linalg.norm(arm_tcp[:3, 3] - tool[:3, 3]) < 1e-3
    assert np.allclose(arm_tcp[:3, :3], tool[:3, :3], atol=1e-3)


def test_same_scene_and_action_give_the_same_physics() -> None:
    first, second = _robot(), _robot()
    first.execute(REARRANGE)
    second.execute(REARRANGE)
    a, b = first.world.poses(), second.world.poses()
    assert all(np.array_equal(a[k], b[k]) for k in a)


def test_foss_reachability_agrees_with_the_planner() -> None:
    result = apply_action(SHELF, PUSH, CONFIG.actions)
    assert reachable(as_executed(PUSH, SHELF, result), SHELF.get("c"), CONFIG) is None
    # Near the wall the palm of the gripper hits the shelf's frame before the cup gets deep.
    corner = make_state([box("w", (0.06, 0.06, 0.06), (-0.36, -0.2, 0.0))])
    action = Action("rearrange", "w", dx=0.3, dy=0.1, lift_z=0.07, place_z=0.07,
                    q=(-0.36, -0.2, 0.06))
    failure = reachable(action, corner.get("w"), CONFIG)
    assert isinstance(failure, KinematicFailure) and "front frame" in failure.reason
    assert _robot(corner).execute(action).kinematic


def test_sapien_renderer_needs_vulkan() -> None:
    # tests/robots/test_sapien_camera.py checks its frames; here: it is built where Vulkan is.
    problem = vulkan_problem()
    if problem is None:
        assert _robot(renderer="sapien").renderer == "sapien"
    else:
        with pytest.raises(SimError, match="renderer 'sapien' needs a Vulkan device"):
            _robot(renderer="sapien")


def test_a_move_onto_the_wrong_support_is_off_support() -> None:
    before = make_state([box("a", (0.10, 0.10, 0.10), (0.0, 0.0, 0.0)),
                         box("b", (0.10, 0.10, 0.10), (0.2, 0.0, 0.0)),
                         box("m", (0.05, 0.05, 0.05), (-0.2, 0.0, 0.0))])
    action = Action("stack", "m", dx=0.2, dz=0.10, support="a", lift_z=0.16, place_z=0.16,
                    q=(-0.2, 0.0, 0.05))
    prediction = apply_action(before, action, CONFIG.actions)
    landed = before.with_moved("m", (0.2, 0.0, 0.10), "b")  # on b instead of a
    outcome = classify(action, before, prediction, landed, {}, [])
    assert outcome.status == "off_support" and "rests on b" in outcome.reason


def test_reconstruct_snaps_upright_objects_and_finds_the_support_tree() -> None:
    state = SHELF
    objects = {o.id: o for o in state.all_objects()}
    poses, bounds = {}, {}
    for obj in state.all_objects():
        x, y, z = obj.position
        pose = np.eye(4)
        pose[:3, 3] = (x + 0.003, y, z + obj.height / 2 + 0.0004)  # moved 3 mm, floating
        w, d, h = obj.size
        lo, hi = pose[:3, 3] - (w / 2, d / 2, h / 2), pose[:3, 3] + (w / 2, d / 2, h / 2)
        poses[obj.id], bounds[obj.id] = pose, (lo, hi)
    rebuilt = reconstruct(state, objects, poses, bounds)
    assert rebuilt.support == state.support
    assert rebuilt.get("top").bottom == rebuilt.get("base").top  # snapped onto its support
    assert rebuilt.get("a").position == pytest.approx((0.203, -0.05, 0.0))
    assert not rebuilt.violations()


@pytest.mark.parametrize(("yaw", "size"), [(90.0, (0.06, 0.10, 0.12)),
                                           (30.0, (0.1166, 0.1020, 0.12))])
def test_a_turned_cuboid_is_swapped_or_becomes_its_bounding_box(yaw: float, size) -> None:
    obj = box("b", (0.10, 0.06, 0.12), (0.0, 0.0, 0.0))
    state = make_state([obj])
    c, s = math.cos(math.radians(yaw)), math.sin(math.radians(yaw))
    pose = np.eye(4)
    pose[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    pose[:3, 3] = (0.0, 0.0, 0.06)
    half = (np.abs(pose[:3, :3]) @ np.array([0.05, 0.03, 0.06]))
    poses = {"b": pose, "target": np.eye(4)}
    poses["target"][:3, 3] = (0.3, -0.2, 0.03)
    bounds = {"b": (pose[:3, 3] - half, pose[:3, 3] + half),
              "target": (np.array([0.27, -0.23, 0.0]), np.array([0.33, -0.17, 0.06]))}
    objects = {o.id: o for o in state.all_objects()}
    rebuilt = reconstruct(state, objects, poses, bounds).get("b")
    assert rebuilt.shape == "cuboid"
    assert rebuilt.size == pytest.approx(size, abs=1e-4)
    assert rebuilt.position == pytest.approx((0.0, 0.0, 0.0), abs=1e-9)


def test_a_grasp_that_finds_no_face_is_reported() -> None:
    robot = _robot()
    motion = robot.plan(REARRANGE)
    # The object is taken away after planning: the cup finds air at "vacuum on".
    robot.world.bodies["a"].set_entity_pose(sapien.Pose([0.32, 0.15, 0.61]))
    robot.start(motion)
    while (outcome := robot.step()) is None:
        pass
    assert outcome.status == "suction_lost" and "no top face" in outcome.reason
    # Had nothing moved, the step would count as not executed.
    prediction = apply_action(SHELF, REARRANGE, CONFIG.actions)
    missed = classify(REARRANGE, SHELF, prediction, SHELF, {}, [("a", "no top face")], True)
    assert missed.status == "refused" and not missed.executed


def test_an_object_off_the_shelf_is_not_put_back_on_its_floor() -> None:
    robot = _robot()
    robot.world.bodies["s"].set_entity_pose(sapien.Pose([0.0, 0.6, 0.03]))  # on the ground
    robot.execute(PUSH)
    s = robot.true_state().get("s")
    assert s.bottom < -0.5 and robot.true_state().violations()


def test_the_default_tree_recovers_a_forced_kinematic_failure_on_sim(tmp_path) -> None:
    lone = make_state([box("wall", (0.14, 0.06, 0.16), (0.0, 0.1, 0.0))],
                      target=target_at(0.0, -0.1))
    scene = Scene(lone, seed=1)
    robot = SimRobot(CONFIG, scene)
    assert robot.execute(Action("push", "wall", dx=-0.05)).executed  # the arm away from home
    robot.fail_plans = 1
    result = run_tree_trial(robot, CONFIG, scene, horizon=4, seed=1, record=tmp_path / "t.mcap")
    assert result.success and result.steps == 1
    _, (first, failed), (again, done) = robot.history
    assert failed.kinematic and done.executed
    assert first == again  # reset arm, then the same action once more
    # The reset is a motion of the arm: ResetArm kept the tree ticking while it ran.
    statuses = [n["status"] for tick in read_recording(tmp_path / "t.mcap").ticks
                for n in tick["nodes"] if n["type"] == "ResetArm"]
    assert "RUNNING" in statuses and statuses[-1] == "SUCCESS"


def test_a_reset_is_stepped_like_a_motion() -> None:
    robot = _robot()
    robot.execute(PUSH)
    away = robot.q.copy()
    robot.start_reset()
    steps = 0
    while (outcome := robot.step()) is None:
        steps += 1
    home = robot.stations.arms[robot.station].home
    assert steps >= 1 and outcome.status == "done"
    assert not np.allclose(away, home) and np.allclose(robot.q, home, atol=1e-6)
    assert np.allclose(robot.world.tcp_link_pose(), robot.stations.arms[robot.station].fk(home),
                       atol=1e-3)


def test_foss_with_reach_refuses_what_sim_cannot_plan() -> None:
    reach = CONFIG.with_overrides(motion={"foss_reach": True})
    failures = 0
    for scene in generated(10, 2, 7):
        observation = FossRobot(CONFIG, scene).observe()
        policy = make_policy("darss", CONFIG, observation.camera)
        policy.reset(seed=0)
        ranked = policy.rank(perceive(observation, CONFIG))[:6]
        for action in ranked:
            foss = FossRobot(reach, scene).plan(action)
            sim = SimRobot(CONFIG, scene).plan(action)
            assert isinstance(foss, Outcome) == isinstance(sim, Outcome), action.describe()
            if isinstance(sim, Outcome):
                assert foss.status == sim.status and foss.reason == sim.reason
                failures += sim.kinematic
    assert failures  # the scenes hold unreachable actions: the check is exercised


def test_the_guarded_tool_box_is_the_urdf_tools() -> None:
    robot = _robot()
    tcp = (0.1, 0.4, 0.2)
    robot.world.tool.set_entity_pose(robot.world.world_pose(working_pose(tcp)))
    lo, hi = (np.asarray(v, dtype=float) for v in robot.world.tool.compute_global_aabb_tight())
    lift = np.array([0.0, 0.0, CONFIG.sim.shelf_elevation])
    expected_lo, expected_hi = DEFAULT_TOOL.extent(tcp)
    assert lo - lift == pytest.approx(expected_lo, abs=1e-3)
    assert hi - lift == pytest.approx(expected_hi, abs=1e-3)


def test_on_generated_shelves_physics_does_what_the_guarded_model_predicts() -> None:
    # DARSS's first four steps on generated shelves: every executed move ends as the guarded
    # first-order model predicts (within SimConfig.done_tolerance), nothing else moving. On
    # shelf 2 a push's tool would sweep the target in front (knocking it along without the
    # guard); it stops at the target instead.
    executed, tool_stops = 0, 0
    for scene in generated(10, 4, 0):
        robot = SimRobot(CONFIG, scene)
        policy = make_policy("darss", CONFIG, robot.camera)
        run_episode(robot, policy, CONFIG, horizon=4, seed=scene.seed or 0)
        outcomes = [o for _, o in robot.history if o.executed]
        assert all(o.status in ("done", "stopped", "blocked") for o in outcomes), outcomes
        executed += len(outcomes)
        tool_stops += sum("the tool met" in o.reason for o in outcomes)
    assert executed >= 8 and tool_stops >= 1


def test_an_object_that_came_off_the_cup_is_not_grasped_there_again() -> None:
    # Too heavy for the cup: a suction move of the base loses it near where it stood, and any
    # move of it grasped at the same spot would lose it again, wherever it took it; like a
    # blocked move, perception keeps those out (the generator's order would try the base's
    # next destination at once).
    heavy = CONFIG.with_overrides(objects={"density": 20000.0})
    robot = SimRobot(heavy, Scene(SHELF))
    result = run_episode(robot, _SuctionFirst(heavy, robot.camera), heavy, horizon=3)
    lost = [k for k, r in enumerate(result.records) if r.outcome.status == "suction_lost"]
    assert lost and len(result.records) == 3, [r.outcome for r in result.records]
    for k in lost:
        a = result.records[k].action
        for later in result.records[k + 1:]:
            b = later.action
            assert not (b.is_suction and b.object_id == a.object_id
                        and abs(a.q[0] - b.q[0]) < 0.01 and abs(a.q[1] - b.q[1]) < 0.01), (a, b)


class _SuctionFirst(PolicyBase):
    """The generated suction moves in the generator's order, then the pushes: the same
    ranking for the same belief, so a move that is not excluded comes first again."""

    def rank(self, belief: Belief) -> list[Action]:
        return sorted(self.candidates(belief), key=lambda a: not a.is_suction)
