"""A move that would put the shelf back as it was seen at an earlier step (or leave it as it
is) is not proposed when ``[actions] prune_revisits`` is on: seen again, that arrangement adds
nothing to the history P'_t."""

from __future__ import annotations

import numpy as np
import pytest

from staxbt.actions.generate import generate_actions
from staxbt.actions.planning import scene_from_belief
from staxbt.config import DEFAULT
from staxbt.perception.belief import perceive
from staxbt.render.camera import Camera
from staxbt.robots.foss import FossRobot
from staxbt.world.action import Action
from staxbt.world.scene import Scene

from helpers import box, generated, make_state

CAMERA = Camera.from_config(DEFAULT.camera)
PRUNE = DEFAULT.with_overrides(actions={"prune_revisits": True})
TOL = PRUNE.actions.revisit_tolerance


def _returns(action: Action, belief, where: tuple[float, float, float]) -> bool:
    """``action`` takes its object back to within TOL of ``where`` (bottom centre)."""
    after = np.add(_centre(belief, action.object_id), (action.dx, action.dy, action.dz))
    return bool(np.all(np.abs(after - where) <= TOL))


def _centre(belief, oid: str) -> tuple[float, float, float]:
    inner = belief.object(oid).inner
    return ((inner.x0 + inner.x1) / 2, (inner.y0 + inner.y1) / 2, inner.z0)


def test_the_move_back_to_where_an_object_stood_is_not_proposed_again() -> None:
    shelf = make_state([box("a", (0.08, 0.08, 0.08), (-0.2, -0.1, 0.0)),
                        box("b", (0.06, 0.06, 0.12), (0.2, 0.1, 0.0))])
    robot = FossRobot(DEFAULT, Scene(shelf))
    belief = perceive(robot.observe(), DEFAULT)
    # Two rearrangements of "a" to generated spots: the first spot is one the generator
    # proposes again from the second.
    for _ in range(2):
        moves = [a for a in generate_actions(scene_from_belief(belief), DEFAULT, CAMERA)
                 if a.object_id == "a" and a.kind == "rearrange" and abs(a.dx) > 0.1]
        assert robot.execute(moves[0]).status == "done"
        belief = perceive(robot.observe(), DEFAULT, belief)
        if len(belief.visited) == 2:
            spot = _centre(belief, "a")
    assert len(belief.visited) == 3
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


@pytest.mark.parametrize("n", [6, 10, 16])
def test_on_a_first_look_only_the_moves_that_change_nothing_go(n: int) -> None:
    for scene in generated(n, count=4, seed=3):
        belief = perceive(FossRobot(DEFAULT, scene).observe(), DEFAULT)
        everything = generate_actions(scene_from_belief(belief), DEFAULT, CAMERA)
        pruned = generate_actions(scene_from_belief(belief), PRUNE, CAMERA)
        still = [a for a in everything
                 if max(abs(a.dx), abs(a.dy), abs(a.dz)) > TOL]
        assert pruned == still
