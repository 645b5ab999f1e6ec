"""The default tree's DARSS with an arm: the seen target's pixels a move would hide, and
moves that make a reducing move the arm cannot make yet possible."""

from __future__ import annotations

from itertools import pairwise

import numpy as np
import pytest

from staxbt.actions.generate import FULL, generate_actions
from staxbt.actions.planning import scene_from_belief
from staxbt.config import DEFAULT
from staxbt.episode import run_episode
from staxbt.perception.belief import perceive
from staxbt.policies.base import make_policy
from staxbt.policies.darss import seen_covered, support_reduction
from staxbt.render.renderer import visibility_for
from staxbt.robots.foss import FossRobot
from staxbt.world.first_order import apply_action
from staxbt.world.generate import generate_scene, scene_seed
from staxbt.world.scene import Scene
from staxbt.world.state import ShelfState

from helpers import box, make_state, target_at

REACH = DEFAULT.with_overrides(motion={"foss_reach": True})


def _half_hidden() -> ShelfState:
    """"a" hides the target's left half; "g" stands aside."""
    return make_state([box("a", (0.06, 0.04, 0.12), (0.03, -0.05, 0.0)),
                       box("g", (0.05, 0.05, 0.08), (-0.3, 0.1, 0.0))],
                      target=target_at(0.0, -0.2))


def test_the_seen_pixels_a_move_may_hide_include_all_the_next_frame_no_longer_shows() -> None:
    # "a" hides half the target; some of its moves put it before the other half. On exact
    # frames the count, from the moved object's outer prism, is at least what the frame after
    # the move loses, and nothing where the frame loses nothing.
    state = _half_hidden()
    robot = FossRobot(DEFAULT, Scene(state))
    belief = perceive(robot.observe(), DEFAULT)
    assert belief.visibility == pytest.approx(0.5, abs=0.05)
    scene = scene_from_belief(belief)
    actions = generate_actions(scene, DEFAULT, robot.camera, FULL)
    covered = seen_covered(belief, actions, scene, robot.camera)
    lost = []
    for action in actions:
        after = apply_action(state, action, DEFAULT.actions)
        assert after.status == "done", action
        frame = perceive(FossRobot(DEFAULT, Scene(after.state)).observe(), DEFAULT)
        lost.append(np.count_nonzero(belief.target_mask & ~frame.target_mask))
    lost = np.array(lost)
    assert np.all(covered >= lost) and np.all(covered[lost == 0] == 0)
    assert lost.max() > 10 and lost.min() == 0  # some moves hide part of it, others none
    assert covered.sum() <= 2 * lost.sum()  # the outer prism's margin, not a blanket refusal


def test_with_seen_a_moves_score_is_eq2_less_the_seen_pixels_it_may_hide() -> None:
    state = _half_hidden()
    robot = FossRobot(DEFAULT, Scene(state))
    belief = perceive(robot.observe(), DEFAULT)
    policy = make_policy("darss:seen=1", DEFAULT, robot.camera)
    ranked = policy.rank(belief)
    scene = scene_from_belief(belief)
    score = support_reduction(belief, ranked, scene) - seen_covered(belief, ranked, scene,
                                                                    robot.camera)
    assert np.all(np.diff(score) <= 1e-9)  # best first
    hides = seen_covered(belief, ranked, scene, robot.camera) > 0
    assert hides.any() and not hides[0]


def _bench_shelf(index: int) -> Scene:
    """The benchmark's ten-object shelf ``index`` (scene seed 0)."""
    return generate_scene(10, scene_seed(10, 0, index), REACH, visibility_for(REACH))


@pytest.mark.parametrize(("index", "policy"), [(36, "darss:enabling=1"),
                                               (34, "darss:enabling=1,seen=1")])
def test_benchmark_shelves_the_arm_lost_are_revealed(index: int, policy: str) -> None:
    # foss --reach, the benchmark's shelves the default tree's DARSS lost at the horizon of
    # 20. Shelf 36: the box before the target's hidden third could only go before its seen
    # part, its move aside was beyond the palm (a neighbour in the way), and moving the
    # neighbour scored nothing. Shelf 34: a cylinder pushed into the corner, beyond the
    # arm, half hiding the target; with seen=1 no move hides the seen half on the way.
    scene = _bench_shelf(index)
    robot = FossRobot(REACH, scene)
    agent = make_policy(policy, REACH, robot.camera)
    result = run_episode(robot, agent, REACH, horizon=20, seed=scene.seed or 0)
    assert result.success, result.failure_reason


def test_on_shelf_36_without_seen_a_move_hides_the_seen_target_and_with_it_none_does() -> None:
    scene = _bench_shelf(36)
    runs = {}
    for policy in ("darss:enabling=1", "darss:enabling=1,seen=1"):
        robot = FossRobot(REACH, scene)
        agent = make_policy(policy, REACH, robot.camera)
        result = run_episode(robot, agent, REACH, horizon=20, seed=scene.seed or 0)
        seen = [r.visibility for r in result.records]
        runs[policy] = min(b - a for a, b in pairwise(seen))
    assert runs["darss:enabling=1"] < -0.3  # the seen part behind a box (0.67 -> 0.24)
    assert runs["darss:enabling=1,seen=1"] >= 0.0
