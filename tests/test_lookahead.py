"""The shelf predicted one move ahead (``staxbt.policies.lookahead``): what a move frees."""

from __future__ import annotations

import pytest

from staxbt.actions.generate import generate_actions
from staxbt.actions.planning import scene_from_belief
from staxbt.config import DEFAULT
from staxbt.perception.belief import perceive
from staxbt.perception.occupancy import occupancy_model
from staxbt.policies.lookahead import after_move, moved_scene
from staxbt.policies.mctsss import root_node
from staxbt.render.camera import Camera

from helpers import generated, observe

CAMERA = Camera.from_config(DEFAULT.camera)


def _may_rest_on(belief) -> dict[str, set[str]]:
    """Per object, what perception says it may rest on instead of its support."""
    ids = {o.label: o.id for o in belief.objects}
    return {o.id: {ids[m] for m in o.might_rest_on if m in ids} for o in belief.objects}


def _holding(scene, may: dict[str, set[str]], oid: str, but: str) -> bool:
    """Whether an object other than ``but`` rests, or may rest, on ``oid``."""
    return any(q.support == oid or oid in may[q.id] for q in scene.objects if q.id != but)


@pytest.mark.parametrize("n", [10, 16])
def test_a_moved_object_frees_what_it_rested_or_might_rest_on(n):
    checked = 0
    for shelf in generated(n, 12, 1):
        belief = perceive(observe(shelf.state), DEFAULT)
        scene = scene_from_belief(belief)
        actions = generate_actions(scene, DEFAULT, CAMERA)
        root = root_node(belief, actions, CAMERA, occupancy_model(DEFAULT, CAMERA))
        by_id = {o.id: o for o in scene.objects}
        may = _may_rest_on(belief)
        for o in scene.objects:
            moves = [a for a in actions if a.object_id == o.id]
            under = ({o.support} | may[o.id]) & set(by_id)
            if not moves or not may[o.id]:
                continue
            a = moves[0]
            after = {p.id: p for p in moved_scene(scene, a, after_move(root, o.label, o, a)
                                                  ).objects}
            for u in under - {a.support}:
                # Before the lookahead knew what an object may rest on, one it may have
                # rested on stayed "something rests on it" once it was gone.
                assert after[u].is_top == (not _holding(scene, may, u, o.id)), (o.id, u)
                checked += 1
    assert checked >= 3  # the shelves hold such objects: the test is not empty
