"""Honest step accounting: a move that meets what the belief did not contain is a step, and
the generator never proposes what the belief alone shows cannot be done."""

from __future__ import annotations

from dataclasses import replace

import pytest

from staxbt.actions.generate import FULL, generate_actions
from staxbt.actions.planning import scene_from_belief
from staxbt.config import DEFAULT
from staxbt.episode import run_episode
from staxbt.perception.belief import perceive
from staxbt.policies.base import make_policy
from staxbt.render.camera import Camera
from staxbt.robots.foss import FossRobot
from staxbt.world.action import Action
from staxbt.world.first_order import apply_action
from staxbt.world.geometry import collide
from staxbt.world.scene import Scene

from helpers import box, cyl, generated, make_state, observe

CAMERA = Camera.from_config(DEFAULT.camera)
TOL = DEFAULT.actions.contact_tolerance


def _hidden_behind() -> tuple:
    """A box in front hides a short box beside another one: pushing the visible one along +x
    meets the hidden one."""
    front = box("front", (0.14, 0.05, 0.3), (0.1, 0.2, 0.0))
    back = box("back", (0.1, 0.1, 0.1), (0.0, -0.1, 0.0))
    hidden = box("hidden", (0.08, 0.08, 0.06), (0.09, -0.1, 0.0))  # touching back's +x face
    return make_state([front, back, hidden])


def test_a_push_into_a_hidden_box_is_a_step_and_the_robot_remembers_the_box():
    state = _hidden_behind()
    robot = FossRobot(DEFAULT, Scene(state))
    belief = perceive(robot.observe(), DEFAULT)
    assert not belief.has("hidden") and belief.has("back")
    outcome = robot.execute(Action("push", "back", dx=0.1, q=(-0.05, -0.1, 0.05)))
    assert outcome.status == "blocked" and outcome.executed and outcome.blocked_by == "hidden"
    assert robot.true_state() == state  # nothing moved
    assert collide(outcome.felt, state.get("hidden").prism, 0.0)
    after = perceive(robot.observe(), DEFAULT, belief, felt=outcome.felt)
    assert after.felt == (outcome.felt,)
    # The felt volume is an obstacle now: the same push is not proposed again.
    pushes = [a for a in generate_actions(scene_from_belief(after), DEFAULT, CAMERA)
              if a.kind == "push" and a.object_id == "back" and a.dx > 0]
    assert pushes == [] or all(a.dx < 0.01 for a in pushes)


def test_a_felt_volume_is_dropped_once_an_estimate_explains_it():
    state = _hidden_behind()
    robot = FossRobot(DEFAULT, Scene(state))
    outcome = robot.execute(Action("push", "back", dx=0.1, q=(-0.05, -0.1, 0.05)))
    # The front box goes: the hidden one is seen, and its estimate stands for what was felt.
    robot.state = make_state([state.get("back"), state.get("hidden")])
    belief = perceive(robot.observe(), DEFAULT, felt=outcome.felt)
    assert belief.has("hidden") and belief.felt == ()


def test_a_round_object_against_a_hidden_one_is_felt_outside_itself():
    # Two touching cylinders side by side in y: the contact is off the pusher's axis.
    c = cyl("c", 0.05, 0.1, (0.0, -0.1, 0.0))
    d = cyl("d", 0.03, 0.05, (-0.048, -0.036, 0.0))  # touching c (0.08 apart), ahead in -x
    state = make_state([c, d])
    result = apply_action(state, Action("push", "c", dx=-0.1), DEFAULT.actions)
    assert result.status == "blocked" and result.blocked_by == "d"
    assert collide(result.felt, d.prism, 0.0) and not collide(result.felt, c.prism, 0.0)


def _seen(belief) -> set[str]:
    seen = {o.id for o in belief.objects}
    if belief.target_bound is not None:
        seen.add("target")
    return seen


def _preprocessed(scene: Scene) -> Scene:
    policy = make_policy("dar-destacked", DEFAULT, CAMERA)
    return replace(scene, state=policy.preprocess(scene.state))


@pytest.mark.parametrize("n", [10, 16, 20])
@pytest.mark.parametrize("prepare", [lambda s: s, _preprocessed], ids=["generated", "destacked"])
def test_no_generated_action_is_refused_or_blocked_by_what_the_belief_saw(n, prepare):
    checked = 0
    for scene in generated(n, 6, 11):
        state = prepare(scene).state
        belief = perceive(observe(state), DEFAULT)
        seen = _seen(belief)
        planning = scene_from_belief(belief)
        heights = {o.id: o.height for o in planning.objects}
        for action in generate_actions(planning, DEFAULT, CAMERA, FULL):
            result = apply_action(state, action, DEFAULT.actions)
            checked += 1
            if result.status == "done":
                continue
            why = (action.describe(), result.reason)
            if result.blocked_by is None:
                # The one refusal left to the truth: the object's bottom was hidden and it
                # proves taller than anything seen of it, too tall for the cup heights.
                assert "below its top" in result.reason, why
                true_height = state.get(action.object_id).height
                assert true_height > heights[action.object_id] + TOL, why
                continue
            # Whatever stopped it was not in view: hidden, or the target while unseen.
            assert result.blocked_by not in seen, why
    assert checked > 100


def test_episodes_never_repeat_a_blocked_action():
    for scene in generated(20, 6, 0):
        scene = _preprocessed(scene)
        robot = FossRobot(DEFAULT, scene)
        policy = make_policy("dar-destacked", DEFAULT, CAMERA)
        result = run_episode(robot, policy, DEFAULT, 40, seed=scene.seed or 0)
        blocked = [r.action for r in result.records if r.outcome.status == "blocked"]
        assert len(blocked) == len(set(blocked)), [a.describe() for a in blocked]


def test_a_blocked_move_is_not_proposed_again_even_where_the_estimates_explain_it():
    # With RGB-D segmentation a move can be blocked by a seen object whose estimate is off;
    # the felt volume then lies in that estimate and goes, but the move must not come back.
    scene = generated(10, 1, 4)[0]
    frame = observe(scene.state)
    belief = perceive(frame, DEFAULT)
    actions = generate_actions(scene_from_belief(belief), DEFAULT, CAMERA)
    blocked = actions[0]
    after = perceive(frame, DEFAULT, belief, blocked=blocked)
    again = generate_actions(scene_from_belief(after), DEFAULT, CAMERA)
    assert blocked not in again and after.blocked == (blocked,)
    assert [a for a in actions if a.object_id != blocked.object_id] == \
        [a for a in again if a.object_id != blocked.object_id]


def test_after_a_blocked_push_no_push_of_that_object_that_way_from_there_comes_back():
    # A push is blocked only when its object cannot move at all, so a push of another length
    # the same way meets the same thing at once; the other way, and other objects, stay.
    scene = generated(10, 1, 4)[0]
    frame = observe(scene.state)
    belief = perceive(frame, DEFAULT)
    actions = generate_actions(scene_from_belief(belief), DEFAULT, CAMERA)
    push = next(a for a in actions if a.kind == "push")
    longer = replace(push, dx=push.dx * 2.5)  # what a wandering estimate proposes
    after = perceive(frame, DEFAULT, belief, blocked=longer)
    again = generate_actions(scene_from_belief(after), DEFAULT, CAMERA)
    same_way = [a for a in again if a.kind == "push" and a.object_id == push.object_id
                and (a.dx > 0) == (push.dx > 0)]
    assert push not in again and not same_way
    assert [a for a in actions if a.object_id != push.object_id or a.kind != "push"
            or (a.dx > 0) != (push.dx > 0)] == again


def _pushes_seen_whole(scene: Scene, belief) -> list[Action]:
    """The belief's pushes of objects whose both x edges were seen, longer than a judged one."""
    actions = generate_actions(scene_from_belief(belief), DEFAULT, CAMERA)
    whole = {o.id for o in belief.objects if all(o.x_known)}
    return [a for a in actions if a.kind == "push" and a.object_id in whole
            and abs(a.dx) >= DEFAULT.perception.judged_push]


def test_a_push_done_whose_object_is_seen_not_to_move_counts_as_blocked():
    # A robot that cannot feel a push stop (the Fetch's arm follows its trajectory) reports it
    # done; the next frame shows the object where it was, so the push is not proposed again
    # and the chain of exactly known moves starts again.
    checked = 0
    for scene in generated(10, 4, 4):
        frame = observe(scene.state)
        belief = perceive(frame, DEFAULT)
        for push in _pushes_seen_whole(scene, belief)[:3]:
            after = perceive(frame, DEFAULT, belief, done=push)  # nothing moved
            assert after.blocked == (push,) and after.moves == ()
            again = generate_actions(scene_from_belief(after), DEFAULT, CAMERA)
            assert not [a for a in again if a.kind == "push" and a.object_id == push.object_id
                        and (a.dx > 0) == (push.dx > 0)]
            checked += 1
    assert checked >= 6


def test_a_push_done_that_moved_its_object_is_a_known_move_not_a_blocked_one():
    checked = 0
    for scene in generated(10, 4, 4):
        belief = perceive(observe(scene.state), DEFAULT)
        for push in _pushes_seen_whole(scene, belief)[:3]:
            moved = apply_action(scene.state, push, DEFAULT.actions)
            assert moved.status == "done", moved.reason
            after = perceive(observe(moved.state), DEFAULT, belief, done=push)
            assert after.blocked == () and after.moves == (push,)
            checked += 1
    assert checked >= 6


def test_after_a_lost_grasp_no_move_of_that_object_grasped_there_comes_back():
    # The cup could not seal where the estimate put the top face: a move of the object grasped
    # there fails again wherever it goes; other grasps of it, its pushes and other objects stay.
    scene = generated(10, 1, 4)[0]
    frame = observe(scene.state)
    belief = perceive(frame, DEFAULT)
    actions = generate_actions(scene_from_belief(belief), DEFAULT, CAMERA)
    lost = next(a for a in actions if a.is_suction)
    after = perceive(frame, DEFAULT, belief, lost=lost)
    again = generate_actions(scene_from_belief(after), DEFAULT, CAMERA)

    def there(a: Action) -> bool:
        return a.is_suction and a.object_id == lost.object_id and \
            abs(a.q[0] - lost.q[0]) < 0.01 and abs(a.q[1] - lost.q[1]) < 0.01

    assert sum(there(a) for a in actions) >= 2  # more destinations than the one lost
    assert not any(there(a) for a in again) and after.lost == (lost,)
    assert [a for a in actions if not there(a)] == again
