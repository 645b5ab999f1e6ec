"""DARSS's last resort: where no move reduces the support and none makes one possible, it
clears the way to the object that waits, instead of leaving the order to chance."""

from __future__ import annotations

from dataclasses import replace

import pytest

from staxbt.config import DEFAULT
from staxbt.episode import pair, run_episode
from staxbt.perception.belief import perceive
from staxbt.policies.base import make_policy
from staxbt.policies.darss import support_reduction
from staxbt.render.camera import Camera
from staxbt.robots.foss import FossRobot
from staxbt.world.scene import Scene

from helpers import box, make_state, observe, target_at

CONFIG = replace(DEFAULT, motion=replace(DEFAULT.motion, foss_reach=True))  # the arm's reach
CAMERA = Camera.from_config(CONFIG.camera)
POLICY = "darss:enabling=1,seen=1"


def _wall_corner():
    """The Fetch trial's trap, by hand: half the target is seen beside a wide box against
    the left wall (no room for the blade on its wall side; a push the other way covers the
    target). A tall box before the wide one's left half stands in the tool's way to its top,
    and a third box rests on the tall one, so the tall one cannot be moved yet: no single
    move makes a reducing one possible. Two distractors hide nothing of the target."""
    return make_state([box("wide", (0.16, 0.08, 0.10), (-0.32, -0.05, 0.0)),
                       box("front", (0.08, 0.06, 0.20), (-0.36, 0.10, 0.0)),
                       box("top", (0.06, 0.05, 0.06), (-0.36, 0.10, 0.20)),
                       box("distract", (0.08, 0.08, 0.1), (0.25, 0.05, 0.0)),
                       box("distract2", (0.08, 0.08, 0.1), (0.1, 0.15, 0.0))],
                      target=target_at(-0.25, -0.15), config=CONFIG,
                      support={"top": "front"})


def test_where_nothing_reduces_or_enables_darss_first_clears_the_way():
    robot = FossRobot(CONFIG, Scene(_wall_corner(), 0))
    belief = perceive(observe(_wall_corner()), CONFIG)
    assert belief.target_seen and belief.visibility < CONFIG.episode.visibility_threshold
    policy = make_policy(POLICY, CONFIG, CAMERA)
    pair(policy, robot)
    policy.reset(truth=None, seed=0)
    ranked = policy.rank(belief)
    made = policy.split_by_reach(belief, ranked)[0]
    assert max(support_reduction(belief, made)) == pytest.approx(0.0)  # nothing reduces now
    assert ranked[0].object_id == "top"
    assert ranked[0].support != "wide"  # taken off, not put down on the waiting box


@pytest.mark.parametrize("seed", range(6))
def test_darss_takes_the_top_box_the_tall_box_and_the_wide_one_whatever_the_seed(seed):
    # Before the rule the order among the tied moves was chance: 4 to 10 steps, and one
    # seed of eight ran out of its 10.
    robot = FossRobot(CONFIG, Scene(_wall_corner(), seed))
    result = run_episode(robot, make_policy(POLICY, CONFIG, CAMERA), CONFIG, 10, seed=seed)
    assert result.success
    assert [r.action.object_id for r in result.records] == ["top", "front", "wide"]
