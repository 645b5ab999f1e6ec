"""A move that would put the shelf back as it was after an earlier step (or leave it as it is)
is not proposed when ``[actions] prune_revisits`` is on: seen again, that arrangement adds
nothing to the history P'_t. The robot knows it from its own moves (those done as asked), not
from the estimates, which change with what hides what."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from staxbt.actions.generate import generate_actions
from staxbt.actions.planning import scene_from_belief
from staxbt.config import DEFAULT
from staxbt.episode import run_episode
from staxbt.perception.belief import perceive
from staxbt.policies.base import make_policy
from staxbt.render.camera import Camera
from staxbt.robots.base import Outcome
from staxbt.robots.foss import FossRobot
from staxbt.world.action import Action
from staxbt.world.scene import Scene

from helpers import box, generated, make_state

CAMERA = Camera.from_config(DEFAULT.camera)
PRUNE = DEFAULT.with_overrides(actions={"prune_revisits": True})
TOL = PRUNE.actions.revisit_tolerance
SHELF = make_state([box("a", (0.08, 0.08, 0.08), (-0.2, -0.1, 0.0)),
                    box("b", (0.06, 0.06, 0.12), (0.2, 0.1, 0.0))])


def _centre(belief, oid: str) -> np.ndarray:
    inner = belief.object(oid).inner
    return np.array(((inner.x0 + inner.x1) / 2, (inner.y0 + inner.y1) / 2, inner.z0))


def _returns(action: Action, belief, where: np.ndarray) -> bool:
    """``action`` takes its object to within TOL of ``where`` (bottom centre)."""
    after = _centre(belief, action.object_id) + np.array((action.dx, action.dy, action.dz))
    return bool(np.all(np.abs(after - where) <= TOL))


def _two_moves_of_a(robot: FossRobot, outcome_of_second: str = "done"):
    """Rearrange "a" twice to generated spots; the belief after, and where "a" stood after
    the first."""
    belief = perceive(robot.observe(), DEFAULT)
    spot = None
    for k in range(2):
        move = next(a for a in generate_actions(scene_from_belief(belief), DEFAULT, CAMERA)
                    if a.object_id == "a" and a.kind == "rearrange" and abs(a.dx) > 0.1)
        outcome = robot.execute(move)
        assert outcome.status == "done"
        status = outcome_of_second if k == 1 else "done"
        belief = perceive(robot.observe(), DEFAULT, belief,
                          done=move if status == "done" else None)
        if k == 0:
            spot = _centre(belief, "a")
    return belief, spot


def test_the_move_back_to_where_an_object_stood_is_not_proposed_again() -> None:
    belief, spot = _two_moves_of_a(FossRobot(DEFAULT, Scene(SHELF)))
    assert len(belief.moves) == 2
    everything = generate_actions(scene_from_belief(belief), DEFAULT, CAMERA)
    back = [a for a in everything if a.object_id == "a" and _returns(a, belief, spot)]
    assert back, "the generator proposes the move back when revisits are allowed"
    pruned = generate_actions(scene_from_belief(belief), PRUNE, CAMERA)
    assert not [a for a in pruned if a.object_id == "a" and _returns(a, belief, spot)]
    # Only the revisits went (the moves back, and those that change nothing): every other
    # move is still proposed, in the same order.
    still = [a for a in everything
             if a not in back and max(abs(a.dx), abs(a.dy), abs(a.dz)) > TOL]
    assert pruned == still


def test_after_a_step_not_done_as_asked_nothing_earlier_counts() -> None:
    # Where a step did not end as asked, the robot no longer knows the shelf's earlier
    # arrangements exactly: only the moves that change nothing are still dropped.
    belief, spot = _two_moves_of_a(FossRobot(DEFAULT, Scene(SHELF)), "stopped")
    assert belief.moves == ()
    pruned = generate_actions(scene_from_belief(belief), PRUNE, CAMERA)
    assert [a for a in pruned if a.object_id == "a" and _returns(a, belief, spot)]


@pytest.mark.parametrize("n", [6, 10, 16])
def test_on_a_first_look_only_the_moves_that_change_nothing_go(n: int) -> None:
    for scene in generated(n, count=4, seed=3):
        belief = perceive(FossRobot(DEFAULT, scene).observe(), DEFAULT)
        everything = generate_actions(scene_from_belief(belief), DEFAULT, CAMERA)
        pruned = generate_actions(scene_from_belief(belief), PRUNE, CAMERA)
        assert pruned == [a for a in everything if max(abs(a.dx), abs(a.dy), abs(a.dz)) > TOL]


@pytest.mark.parametrize("n", [10, 16])
def test_episodes_never_return_the_shelf_to_an_arrangement_they_left(n: int) -> None:
    # Over generated shelves: after every run of steps done as asked, no object's net
    # displacement since any earlier step is zero for all objects at once.
    for scene in generated(n, count=4, seed=5):
        result = run_episode(FossRobot(PRUNE, scene), make_policy("darss", PRUNE, CAMERA),
                             PRUNE, PRUNE.horizon(n))
        chain: list[Action] = []
        for record in result.records:
            known = record.outcome.known_move(record.action)
            if known is None:
                chain = []
                continue
            if record.outcome.status == "done":  # a blocked step was meant to move
                net: dict[str, np.ndarray] = {}
                for step in reversed([*chain, known]):
                    net[step.object_id] = net.get(step.object_id, np.zeros(3)) + np.array(
                        (step.dx, step.dy, step.dz))
                    assert not all(np.all(np.abs(d) <= TOL) for d in net.values()), record
            chain.append(known)


def test_a_blocked_step_moved_nothing_and_keeps_what_the_robot_knows() -> None:
    move = Action("push", "a", dx=0.1)
    assert Outcome("done").known_move(move) == move
    assert Outcome("blocked").known_move(move) == replace(move, dx=0.0)
    for status in ("stopped", "knocked", "toppled", "suction_lost", "off_support"):
        assert Outcome(status).known_move(move) is None
