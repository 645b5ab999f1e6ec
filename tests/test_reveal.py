"""REVEAL, the project's own policy: it clears a row that blocks a partly seen target, where
DARSS's column support cannot tell the freeing move from any other."""

from __future__ import annotations

import numpy as np
import pytest

from staxbt.actions.generate import generate_actions
from staxbt.actions.planning import scene_from_belief
from staxbt.config import DEFAULT
from staxbt.episode import run_episode
from staxbt.perception.belief import perceive
from staxbt.policies.base import make_policy
from staxbt.policies.darss import support_reduction
from staxbt.render.camera import Camera
from staxbt.robots.foss import FossRobot
from staxbt.world.scene import Scene

from helpers import box, generated, make_state, observe, target_at

CAMERA = Camera.from_config(DEFAULT.camera)
FREEING = {"front", "left"}  # the moves that let the middle box be moved


def _row_blockage():
    """The target peeks out behind the middle box, which can be neither lifted (a tall thin
    box stands in front of it, the ceiling too low to carry it over) nor pushed (the left box
    touches it; pushing it +x covers the target more). The front box, off to the left, hides
    none of the target's columns: the paper's multi-blockage."""
    return make_state([box("middle", (0.12, 0.08, 0.15), (0.0, -0.1, 0.0)),
                       box("left", (0.18, 0.08, 0.15), (-0.15, -0.1, 0.0)),
                       box("front", (0.06, 0.04, 0.34), (-0.03, 0.1, 0.0)),
                       box("distract", (0.08, 0.08, 0.1), (-0.3, 0.15, 0.0))],
                      target=target_at(0.06, -0.2))


def test_on_a_row_blockage_reveal_frees_the_blocked_box_first():
    state = _row_blockage()
    belief = perceive(observe(state), DEFAULT)
    assert belief.target_seen and belief.visibility < DEFAULT.episode.visibility_threshold
    actions = generate_actions(scene_from_belief(belief), DEFAULT, CAMERA)
    assert "middle" not in {a.object_id for a in actions}  # blocked now
    # DARSS scores every freeing move zero: no better than moving the distractor.
    darss = support_reduction(belief, actions)
    freeing = [s for a, s in zip(actions, darss, strict=True) if a.object_id in FREEING]
    distract = [s for a, s in zip(actions, darss, strict=True) if a.object_id == "distract"]
    assert max(freeing) == pytest.approx(0.0) and max(distract) == pytest.approx(0.0)
    ranked = make_policy("reveal", DEFAULT, CAMERA).rank(belief)
    assert ranked[0].object_id in FREEING


@pytest.mark.parametrize("seed", range(4))
def test_reveal_clears_the_row_in_two_steps_whatever_the_seed(seed):
    robot = FossRobot(DEFAULT, Scene(_row_blockage(), seed))
    result = run_episode(robot, make_policy("reveal", DEFAULT, CAMERA), DEFAULT, 8, seed=seed)
    assert result.success and result.steps == 2


def test_reveal_reads_the_belief_alone_and_ranks_every_generated_action():
    for scene in generated(10, 4, 3):
        belief = perceive(observe(scene.state), DEFAULT)
        policy = make_policy("reveal", DEFAULT, CAMERA)
        policy.reset(truth=None, seed=1)
        ranked = policy.rank(belief)
        generated_actions = generate_actions(scene_from_belief(belief), DEFAULT, CAMERA)
        assert sorted(map(repr, ranked)) == sorted(map(repr, generated_actions))
        again = make_policy("reveal", DEFAULT, CAMERA)
        again.reset(truth=None, seed=1)
        assert again.rank(belief) == ranked  # the same seed, the same ranking


def test_a_first_move_that_shows_more_of_the_possible_poses_ranks_higher():
    # Nothing of the target is seen: the wide box hides far more of the shelf than the
    # narrow one, and taking it away shows more of the possible poses.
    state = make_state([box("wide", (0.3, 0.06, 0.12), (-0.15, 0.0, 0.0)),
                        box("narrow", (0.06, 0.06, 0.12), (0.25, 0.0, 0.0))],
                       target=target_at(-0.15, -0.2))
    belief = perceive(observe(state), DEFAULT)
    assert not belief.target_seen
    ranked = make_policy("reveal", DEFAULT, CAMERA).rank(belief)
    firsts = [a.object_id for a in ranked]
    assert firsts[0] == "wide"
    assert np.argmax(np.array(firsts) == "narrow") > 0


def _stack_blockage():
    """The target peeks out beside the bottom box of a stack of three, which can be moved only
    once the two above it are off; those two stand over the bottom box's other end and hide
    none of the target's columns."""
    return make_state([box("base", (0.16, 0.10, 0.12), (0.0, 0.0, 0.0)),
                       box("middle", (0.06, 0.06, 0.08), (0.05, 0.0, 0.12)),
                       box("top", (0.05, 0.05, 0.08), (0.05, 0.0, 0.20)),
                       box("distract", (0.08, 0.08, 0.1), (0.28, 0.15, 0.0))],
                      target=target_at(-0.09, -0.2), support={"middle": "base", "top": "middle"})


def test_on_a_stack_blockage_reveal_takes_the_stack_apart_from_the_top():
    belief = perceive(observe(_stack_blockage()), DEFAULT)
    assert belief.target_seen and belief.visibility < DEFAULT.episode.visibility_threshold
    actions = generate_actions(scene_from_belief(belief), DEFAULT, CAMERA)
    assert {a.object_id for a in actions} == {"top", "distract"}  # the rest hold things up
    # DARSS scores the top's best move zero: no better than moving the distractor.
    darss = support_reduction(belief, actions)
    for oid in ("top", "distract"):
        assert max(s for a, s in zip(actions, darss, strict=True)
                   if a.object_id == oid) == pytest.approx(0.0)
    ranked = make_policy("reveal", DEFAULT, CAMERA).rank(belief)
    assert ranked[0].object_id == "top"


@pytest.mark.parametrize("seed", range(4))
def test_reveal_clears_the_stack_in_three_steps_whatever_the_seed(seed):
    robot = FossRobot(DEFAULT, Scene(_stack_blockage(), seed))
    result = run_episode(robot, make_policy("reveal", DEFAULT, CAMERA), DEFAULT, 8, seed=seed)
    assert result.success and result.steps == 3


def _tall_stack_behind_a_box():
    """Benchmark shelf 10 of 16 objects, by hand: the target peeks out behind a stack of three
    whose middle and top boxes share a footprint, with a low box in front of the stack."""
    return make_state([box("base", (0.14, 0.05, 0.08), (-0.08, 0.07, 0.0)),
                       box("middle", (0.065, 0.05, 0.16), (-0.053, 0.07, 0.08)),
                       box("top", (0.065, 0.05, 0.065), (-0.053, 0.07, 0.24)),
                       box("front", (0.12, 0.06, 0.08), (-0.07, 0.19, 0.0)),
                       box("distract", (0.08, 0.08, 0.1), (0.3, -0.2, 0.0))],
                      target=target_at(-0.08, -0.1), support={"middle": "base", "top": "middle"})


@pytest.mark.parametrize("seed", range(4))
def test_reveal_takes_a_tall_stack_apart_whatever_the_seed(seed):
    # When the middle box's outer prism reached the stack's top, the top box had no move and
    # every seed reached the horizon.
    robot = FossRobot(DEFAULT, Scene(_tall_stack_behind_a_box(), seed))
    result = run_episode(robot, make_policy("reveal", DEFAULT, CAMERA), DEFAULT, 10, seed=seed)
    assert result.success and result.steps <= 4
    assert [r.action.object_id for r in result.records][-3:] == ["top", "middle", "base"]
