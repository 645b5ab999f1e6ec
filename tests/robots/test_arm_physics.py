"""The whole arm in the physics and in the plan: a link meeting an object is the step's outcome,
the planner keeps every link off the objects it believes in, and the hand filter drops before
ranking only what the planner would refuse."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from staxbt.config import DEFAULT, TORSO_RANGE
from staxbt.motion.collision import ShelfBox
from staxbt.motion.kinematics import FetchArm, torso_limits, torso_move
from staxbt.motion.planner import KinematicFailure, MotionPlan, plan
from staxbt.motion.tool import working_pose
from staxbt.perception.belief import perceive
from staxbt.policies.base import make_policy
from staxbt.render.camera import Camera
from staxbt.robots.base import PHYSICAL_OUTCOMES, Outcome
from staxbt.robots.foss import FossRobot
from staxbt.robots.guarded import guarded_move
from staxbt.robots.reach import (
    ReachFilter,
    believed_obstacles,
    estimate,
    plan_action,
    stations,
)
from staxbt.robots.sim import SimRobot
from staxbt.world.action import Action
from staxbt.world.scene import Scene

from helpers import box, generated, make_state, observe

CONFIG = DEFAULT
# "a" at the back; "f", tall and thin, in front of it and 4-8 cm to its side: out of the
# carried object's and the shaft's way, but in the palm's (14 cm wide, 23 cm behind the cup).
BACK = box("a", (0.06, 0.06, 0.06), (0.0, -0.15, 0.0))
FRONT = box("f", (0.04, 0.04, 0.15), (0.07, 0.10, 0.0))
PALM_SHELF = make_state([BACK, FRONT])
REARRANGE = Action("rearrange", "a", dx=-0.15, dy=0.0, lift_z=0.08, place_z=0.08,
                   q=(0.0, -0.15, 0.06))


def test_a_link_of_the_arm_meeting_an_object_in_physics_is_the_steps_outcome() -> None:
    robot = SimRobot(CONFIG, Scene(PALM_SHELF))  # no belief: the plan knows of no objects
    assert guarded_move(REARRANGE, PALM_SHELF, CONFIG)[1].status == "done"
    outcome = robot.execute(REARRANGE)
    assert outcome.status in PHYSICAL_OUTCOMES, outcome
    assert "the arm's gripper_link met f in approach" in outcome.reason
    assert ("f", "touched by the arm's gripper_link in approach") in outcome.details
    moved = np.subtract(robot.true_state().get("f").position, FRONT.position)
    assert np.linalg.norm(moved) > CONFIG.sim.knock_distance  # the palm really pushed it


def test_without_the_object_in_the_palms_way_the_same_move_is_done() -> None:
    alone = make_state([BACK])
    assert SimRobot(CONFIG, Scene(alone)).execute(REARRANGE).status == "done"


def test_the_planner_keeps_the_links_off_the_believed_objects() -> None:
    robot = SimRobot(CONFIG, Scene(PALM_SHELF))
    belief = perceive(robot.observe(), CONFIG)
    executed, _ = guarded_move(REARRANGE, PALM_SHELF, CONFIG)
    failure = plan_action(executed, PALM_SHELF.get("a"), CONFIG,
                          obstacles=believed_obstacles(belief, "a"))
    assert isinstance(failure, KinematicFailure)
    assert "gripper_link would hit f (as believed)" in failure.reason
    # The robot plans from its belief: told of it, it refuses instead of knocking f over.
    robot.on_event("belief", belief)
    outcome = robot.execute(REARRANGE)
    assert outcome.kinematic and "would hit f" in outcome.reason
    assert robot.true_state().get("f").position == pytest.approx(FRONT.position, abs=1e-3)


def test_the_planner_refuses_a_path_whose_forearm_would_sweep_a_believed_object() -> None:
    alone = make_state([BACK])
    planned = plan_action(REARRANGE, alone.get("a"), CONFIG)
    assert isinstance(planned.plan, MotionPlan)
    arm = stations(CONFIG).arms[planned.station]
    joints = planned.plan.joints
    push_in = [s.name for s in planned.plan.segments].index("push in")
    k = int(np.flatnonzero(joints.segment == push_in)[0])  # the forearm as the push in starts
    forearm, wrist = arm.poses_of(joints.q[k], ("forearm_roll_link", "wrist_flex_link"))
    # A small box 4.5 cm above the forearm's middle: inside its capsule (radius 5 cm), clear
    # of every other link along the path.
    centre = (forearm[:3, 3] + wrist[:3, 3]) / 2 + (0.0, 0.0, 0.045)
    ghost = ShelfBox("ghost", tuple(centre - 0.01), tuple(centre + 0.01))
    failure = plan_action(REARRANGE, alone.get("a"), CONFIG, obstacles=(ghost,))
    assert isinstance(failure, KinematicFailure)
    assert "forearm_roll_link would hit ghost (as believed)" in failure.reason


def test_the_hand_stands_where_forward_kinematics_puts_it() -> None:
    # The filter's premise: with the tool in the working orientation, the wrist, palm and
    # tool are placed by the TCP alone, whatever solution the IK finds.
    arm = FetchArm(CONFIG)
    rng = np.random.default_rng(3)
    solutions = 0
    for _ in range(40):
        tcp = np.array([rng.uniform(-0.35, 0.35), rng.uniform(-0.2, 0.4), rng.uniform(0.02, 0.4)])
        for seed in arm.seeds()[:4]:
            q = arm.ik(working_pose(tcp), seed)
            if q is None:
                continue
            solutions += 1
            for i, name in enumerate(arm.hand.links):
                pose = arm.poses_of(q, (name,))[0]
                g = arm._geometry(name)
                centres = g.sphere_centres @ pose[:3, :3].T + pose[:3, 3]
                mine = tcp + arm.hand.sphere_offsets[arm.hand.sphere_link == i]
                assert np.abs(centres - mine).max(initial=0.0) < 1.5e-3  # IK's tolerance
    assert solutions > 40


def test_the_reach_filter_drops_what_the_palm_would_hit_and_names_it() -> None:
    reach = ReachFilter(CONFIG)
    crowded = perceive(SimRobot(CONFIG, Scene(PALM_SHELF)).observe(), CONFIG)
    assert reach.why_not(crowded, REARRANGE) == "gripper_link would hit f in approach"
    assert reach(crowded, [REARRANGE]) == []
    alone = perceive(SimRobot(CONFIG, Scene(make_state([BACK]))).observe(), CONFIG)
    assert reach(alone, [REARRANGE]) == [REARRANGE]


def test_the_reach_filter_is_never_stricter_than_the_planner() -> None:
    # On generated shelves every action the filter drops, the planner refuses too (from home,
    # every station, the same believed objects): the filter checks the same links at the same
    # places without the IK.
    reach = ReachFilter(CONFIG)
    dropped = 0
    for scene in generated(10, 2, 0):
        robot = SimRobot(CONFIG, scene)
        belief = perceive(robot.observe(), CONFIG)
        policy = make_policy("darss", CONFIG, robot.camera)
        for action in policy.candidates(belief):
            if reach.why_not(belief, action) is None:
                continue
            dropped += 1
            result = plan_action(action, estimate(belief, action.object_id), CONFIG,
                                 obstacles=believed_obstacles(belief, action.object_id))
            assert isinstance(result, KinematicFailure), action
    assert dropped >= 5


def test_the_reach_filter_cuts_a_push_where_its_tool_would_meet_a_believed_object() -> None:
    # "f" stands in front of a's path: the thin blade slides a past it, the tool's shaft meets
    # it after 0.100 m (tests/robots/test_sim.py). f is seen, so the filter asks for no more,
    # and the robot makes the push as asked: done, not stopped. The other way is clear.
    state = make_state([box("a", (0.06, 0.06, 0.06), (0.0, -0.1, 0.0)),
                        box("f", (0.06, 0.06, 0.06), (0.1, 0.05, 0.0))])
    belief = perceive(observe(state), CONFIG)
    assert belief.has("f")
    reach = ReachFilter(CONFIG)
    (cut,) = reach(belief, [Action("push", "a", dx=0.2)])
    assert 0.09 < cut.dx <= 0.100 + 1e-6
    robot = FossRobot(CONFIG.with_overrides(motion={"foss_reach": True}), Scene(state))
    assert robot.execute(cut).status == "done"
    # DARSS scores a move by where it leaves the object's silhouette: the cut push's columns
    # are the object's in the next frame, not the whole push's.
    after = perceive(robot.observe(), CONFIG, belief, done=cut)
    assert np.abs(np.subtract(cut.columns, after.object("a").columns)).max() <= 1
    assert reach(belief, [Action("push", "a", dx=-0.15)]) == [Action("push", "a", dx=-0.15)]
    # Two pushes cut to the same length are one candidate.
    assert reach(belief, [Action("push", "a", dx=0.2), Action("push", "a", dx=0.25)]) == [cut]
    # A cut push is not out of reach: DARSS's enabling must not count a's whole push as a
    # move the arm cannot make (it did, taking the candidates from the generated actions).
    assert reach.split(belief, [Action("push", "a", dx=0.2)]) == ([cut], [])


def test_the_reach_filter_drops_a_push_whose_tool_cannot_get_in_past_a_believed_object(
        ) -> None:
    # "n" stands in front of "a", in the corridor the tool enters by to push a's -x face.
    state = make_state([box("a", (0.06, 0.06, 0.10), (0.0, -0.1, 0.0)),
                        box("n", (0.04, 0.04, 0.10), (-0.06, 0.0, 0.0))])
    belief = perceive(observe(state), CONFIG)
    push = Action("push", "a", dx=0.1)
    assert ReachFilter(CONFIG).split(belief, [push]) == ([], [push])


@pytest.mark.parametrize("n", [10, 16])
def test_no_push_the_filter_keeps_is_stopped_by_what_the_belief_saw(n) -> None:
    # On generated shelves and exact frames, every push a policy may rank is made by the
    # robot's guarded tool as asked, or stopped by something hidden: never by an object in
    # view (before, DARSS asked step after step for a push whose shaft met the box in front).
    reach, checked = ReachFilter(CONFIG), 0
    for scene in generated(n, 12, 11):
        belief = perceive(observe(scene.state), CONFIG)
        seen = {o.id for o in belief.objects} | ({"target"} if belief.target_bound else set())
        policy = make_policy("darss", CONFIG, Camera.from_config(CONFIG.camera))
        for action in reach(belief, policy.candidates(belief)):
            if action.kind != "push":
                continue
            checked += 1
            _, result = guarded_move(action, scene.state, CONFIG)
            if result.status in ("stopped", "blocked"):
                assert result.blocked_by not in seen, (action.describe(), result.reason)
    assert checked > 25


def test_a_policy_paired_with_the_robot_ranks_only_what_the_hand_can_make() -> None:
    robot = SimRobot(CONFIG, Scene(PALM_SHELF))
    belief = perceive(robot.observe(), CONFIG)
    policy = make_policy("darss", CONFIG, robot.camera)
    everything = policy.candidates(belief)
    policy.reach = robot.reach_filter
    ranked = policy.rank(belief)
    reach = ReachFilter(CONFIG)
    assert ranked and all(reach.why_not(belief, a) is None for a in ranked)
    assert len(ranked) < len(everything)


def test_in_the_transit_the_tool_too_keeps_off_the_believed_objects() -> None:
    # The joint-space transit from home to the entry pose is no move of the first-order model:
    # the tool is not meant to touch anything there, so it is checked like every other link;
    # along the tool's Cartesian segments its contacts are the first-order model's.
    arm = FetchArm(CONFIG)
    q = arm.home
    (shaft,) = arm.poses_of(q, ("bluction_link",))
    centre = shaft[:3, :3] @ np.array([0.2, 0.0, 0.0]) + shaft[:3, 3]  # on the shaft, near the tip
    ghost = ShelfBox("ghost", tuple(centre - 0.005), tuple(centre + 0.005))
    assert arm.contact(q, arm.object_collider([ghost])) is None  # the other links: clear
    assert arm.contact(q, arm.object_collider([ghost]), arm.tool_collider([ghost])) == \
        ("bluction_link", "ghost", False)


def test_the_torso_rises_within_its_limits_when_only_another_height_can_make_the_action(
        ) -> None:
    # From a lowered torso (0 m) the level tool cannot reach the shelf at all; at its top
    # height it can: the torso is a planning variable chosen per action with the base.
    config = replace(CONFIG, sim=replace(CONFIG.sim, base_stations=(0.0,),
                                         base_torsos=(0.0, 0.386)))
    shelf = make_state([BACK])
    robot = SimRobot(config, Scene(shelf))
    low, high = stations(config).arms
    assert isinstance(plan(REARRANGE, BACK, low, config), KinematicFailure)
    assert isinstance(plan(REARRANGE, BACK, high, config), MotionPlan)
    motion = robot.plan(REARRANGE)
    assert not isinstance(motion, Outcome), motion
    robot.start(motion)
    heights, times = [robot.world.arm.get_qpos()[0]], [0.0]
    while (outcome := robot.step()) is None:
        heights.append(robot.world.arm.get_qpos()[0])
        times.append(times[-1] + config.sim.step_chunk)
    assert outcome.status == "done", outcome
    limits = torso_limits()
    heights = np.array(heights)
    assert heights[0] == pytest.approx(0.0, abs=1e-6)
    assert heights[-1] == pytest.approx(0.386, abs=1e-4)
    assert np.all(heights >= limits.lower - 1e-6) and np.all(heights <= limits.upper + 1e-6)
    # Read every tick (0.25 s of simulated time): never faster than the joint's limit. The
    # physics takes the joints at the trajectory's samples, so a reading lags by up to one.
    speeds = np.abs(np.diff(heights)) / np.diff(times)
    chunk, period = config.sim.step_chunk, config.motion.sample_period
    assert speeds.max() <= limits.velocity * (chunk + period) / chunk + 1e-4
    assert speeds.max() > 0.5 * limits.velocity  # it did move, at its speed


def test_the_torsos_range_in_the_config_is_the_urdfs() -> None:
    limits = torso_limits()
    assert (limits.lower, limits.upper) == TORSO_RANGE
    timing = torso_move(0.0, 0.386, CONFIG.motion.sample_period)
    assert timing.positions[-1, 0] == pytest.approx(0.386)
    assert np.abs(timing.velocities).max() <= limits.velocity + 1e-9
    with pytest.raises(ValueError, match="torso height"):
        torso_move(0.0, 0.5, CONFIG.motion.sample_period)


def test_the_reach_filter_reads_a_predicted_planning_scene_too() -> None:
    # On the belief's own planning scene it refuses what it refuses on the belief; on the
    # scene predicted after "f" is taken out of the palm's way, it allows it.
    from staxbt.actions.planning import scene_from_belief

    reach = ReachFilter(CONFIG)
    crowded = perceive(SimRobot(CONFIG, Scene(PALM_SHELF)).observe(), CONFIG)
    scene = scene_from_belief(crowded)
    assert reach(scene, [REARRANGE]) == []
    moved = tuple(replace(o, outer=o.outer.shifted(0.25, 0.0, 0.0),
                          inner=o.inner.shifted(0.25, 0.0, 0.0)) if o.id == "f" else o
                  for o in scene.objects)
    assert reach(replace(scene, objects=moved), [REARRANGE]) == [REARRANGE]


def test_where_no_move_reduces_anything_darss_enabling_first_moves_what_frees_the_occluder():
    # The target hides behind "a", which the palm cannot reach past "f"; "g" stands aside.
    # No move the arm can make reduces anything (none is of "a"); with enabling=1 DARSS ranks,
    # among the moves tied at the best score, every one that lets the arm reach "a" next
    # before those that do not. Without it the episode's seeded tie order decides, and here
    # puts a g move first.
    from staxbt.policies.darss import support_reduction
    from staxbt.robots.foss import FossRobot
    from staxbt.world.first_order import apply_action

    from helpers import target_at

    config = CONFIG.with_overrides(motion={"foss_reach": True})
    state = make_state([box("a", (0.08, 0.06, 0.12), (0.0, -0.15, 0.0)), FRONT,
                        box("g", (0.05, 0.05, 0.08), (-0.3, 0.1, 0.0))],
                       target=target_at(0.0, -0.215, 0.05))
    robot = FossRobot(config, Scene(state))
    belief = perceive(robot.observe(), config)

    def frees_a(action: Action) -> bool:
        after = apply_action(state, action, config.actions).state
        policy = make_policy("darss", config, robot.camera)
        policy.reach = robot.reach_filter
        return any(x.object_id == "a" for x in
                   policy.candidates(perceive(FossRobot(config, Scene(after)).observe(), config)))

    orders = {}
    for enabling in (0, 1):
        policy = make_policy(f"darss:enabling={enabling}", config, robot.camera)
        policy.reach = robot.reach_filter
        orders[enabling] = policy.rank(belief)
    ranked = orders[1]
    assert {a.object_id for a in ranked} == {"f", "g"}
    score = support_reduction(belief, ranked)
    assert score.max() == 0.0
    freeing = [frees_a(a) for a, s in zip(ranked, score, strict=True) if s == 0.0]
    assert any(freeing) and not all(freeing)
    first_not = freeing.index(False)
    assert all(freeing[:first_not]) and not any(freeing[first_not:])
    assert orders[0][0].object_id == "g"
