"""Action generation: the paper's action set, its bound, its ablations, and its safety."""

from __future__ import annotations

import random
from collections import Counter
from dataclasses import replace

import pytest

from staxbt.actions.generate import (
    DAR,
    FULL,
    NO_DESTACK,
    NO_STACK,
    NO_SUCTION,
    action_bound,
    generate_actions,
)
from staxbt.actions.planning import scene_from_belief, scene_from_state
from staxbt.config import DEFAULT
from staxbt.perception.belief import perceive
from staxbt.render.camera import Camera
from staxbt.render.observation import observe_state
from staxbt.render.renderer import silhouette
from staxbt.world.first_order import apply_action

from helpers import box, cyl, generated, make_state, observe, target_at

CAMERA = Camera.from_config(DEFAULT.camera)


def _actions(state, kinds=FULL):
    belief = perceive(observe(state), DEFAULT)
    return generate_actions(scene_from_belief(belief), DEFAULT, CAMERA, kinds), belief


def test_a_lone_box_is_pushed_both_ways_by_the_largest_free_distance():
    a = box("a", (0.1, 0.1, 0.1), (0.0, 0.1, 0.0))
    state = make_state([a], target=target_at(0.3, -0.2))
    actions = generate_actions(scene_from_state(state), DEFAULT, CAMERA)
    pushes = {round(x.dx, 4) for x in actions if x.kind == "push"}
    assert pushes == {0.35, -0.35}  # to the walls; the target is behind, not in the way
    kinds = Counter(x.kind for x in actions)
    assert kinds["rearrange"] == DEFAULT.actions.bins
    assert kinds["destack"] == 0 and kinds["stack"] == 0  # nothing to stack on


def test_a_stack_top_is_destacked_and_restacked_and_its_base_stays():
    base = box("base", (0.14, 0.14, 0.10), (0.1, 0.0, 0.0))
    top = cyl("top", 0.05, 0.08, (0.1, 0.0, 0.10))
    other = box("other", (0.12, 0.12, 0.05), (-0.2, 0.1, 0.0))
    state = make_state([base, top, other], support={"top": "base"},
                       target=target_at(0.3, -0.2))
    actions = generate_actions(scene_from_state(state), DEFAULT, CAMERA)
    by_object = {(x.object_id, x.kind) for x in actions}
    assert ("base", "push") not in by_object and ("base", "rearrange") not in by_object
    assert ("top", "destack") in by_object and ("top", "push") not in by_object
    stacks = [x for x in actions if x.kind == "stack"]
    assert {(x.object_id, x.support) for x in stacks} == {("top", "other")}
    for x in actions:
        assert apply_action(state, x, DEFAULT.actions).status == "done", x.describe()


def test_stacking_obeys_the_footprint_area_and_ceiling_rules():
    small = box("small", (0.06, 0.06, 0.1), (-0.2, 0.0, 0.0))
    big = box("big", (0.15, 0.15, 0.1), (0.2, 0.0, 0.0))
    tall = box("tall", (0.1, 0.1, 0.2), (0.0, 0.1, 0.0))
    state = make_state([small, big, tall], target=target_at(0.3, -0.2))
    pairs = {(x.object_id, x.support) for x in generate_actions(scene_from_state(state),
                                                                 DEFAULT, CAMERA)
             if x.kind == "stack"}
    assert ("small", "big") in pairs and ("big", "small") not in pairs
    assert ("tall", "big") in pairs  # 0.1 + 0.2 = 0.3 m, under the 0.40 m limit
    assert ("big", "tall") not in pairs  # its 0.15 m footprint does not fit on 0.1 m


@pytest.mark.parametrize("n", [6, 12, 16, 20])
def test_the_bound_holds(n):
    for scene in generated(n, 10, 17):
        actions, belief = _actions(scene.state)
        assert len(actions) <= action_bound(len(belief.objects), DEFAULT.actions.bins)
        assert len(actions) > 0


def test_each_ablation_removes_exactly_its_actions():
    for scene in generated(12, 8, 19):
        full, _ = _actions(scene.state)
        keys = Counter(a.key for a in full)
        for kinds, removed in ((NO_STACK, {"stack"}), (NO_DESTACK, {"destack"}),
                               (DAR, {"stack", "destack"}),
                               (NO_SUCTION, {"stack", "destack", "rearrange"})):
            subset, _ = _actions(scene.state, kinds)
            expected = Counter({k: v for k, v in keys.items() if k[0] not in removed})
            assert Counter(a.key for a in subset) == expected


def _refusal_is_explained(state, belief, action, result) -> bool:
    """Refused or cut short only because of an object the observation does not show."""
    if result.status == "done":
        return True
    return result.blocked_by is not None and not belief.has(result.blocked_by)


@pytest.mark.parametrize("n", [6, 10, 14, 18])
def test_foss_never_refuses_a_generated_action_without_a_hidden_cause(n):
    """Over many generated shelves, and the shelves a few random actions lead to."""
    rng = random.Random(n)
    for scene in generated(n, 25, 23):
        state = scene.state
        for _step in range(3):
            actions, belief = _actions(state)
            for action in actions:
                result = apply_action(state, action, DEFAULT.actions)
                assert _refusal_is_explained(state, belief, action, result), (
                    action.describe(), result.reason)
            moved = [r.state for a in rng.sample(actions, min(4, len(actions)))
                     if (r := apply_action(state, a, DEFAULT.actions)).status == "done"]
            if not moved:
                break
            state = moved[0]


def test_predicted_columns_are_where_the_moved_object_renders():
    for scene in generated(10, 6, 29):
        state = scene.state
        for action in generate_actions(scene_from_state(state), DEFAULT, CAMERA)[::5]:
            after = apply_action(state, action, DEFAULT.actions)
            if after.status != "done":
                continue
            (_, _, c0, _), mask = silhouette(after.state.get(action.object_id), CAMERA)
            cols = mask.any(axis=0).nonzero()[0] + c0
            assert action.columns == (cols.min(), cols.max())


def test_actions_carry_their_parameters():
    state = generated(8, 1, 2)[0].state
    belief = perceive(observe_state(state, CAMERA), DEFAULT)
    for a in generate_actions(scene_from_belief(belief), DEFAULT, CAMERA):
        assert a.columns is not None
        if a.is_suction:
            assert a.lift_z > belief.object(a.object_id).top
            assert a.place_z > 0 and a.q[2] == pytest.approx(belief.object(a.object_id).top)
        else:
            assert a.dx != 0 and a.dy == 0 and a.dz == 0


def test_a_top_seen_only_along_its_front_edge_is_grasped_behind_that_edge():
    # The head camera can see a top face as a strip along its front (the rest hidden or
    # unfitted): the strip's middle lies on the edge, where a cup finds no seal. The cup goes
    # half the shallowest object's depth behind the seen front instead, which is on the face of
    # any object the shelf can hold; an object seen whole keeps the middle of its face.
    state = make_state([box("deep", (0.12, 0.15, 0.10), (0.0, 0.0, 0.0))],
                       target=target_at(0.3, -0.2))
    scene = scene_from_state(state)
    true = scene.objects[0]
    strip = replace(true, inner=replace(true.inner, y0=true.inner.y1 - 0.004),
                    outer=replace(true.outer, y0=-DEFAULT.shelf.depth / 2))
    inset = min(DEFAULT.objects.cuboid_depth[0], 2 * DEFAULT.objects.cylinder_radius[0]) / 2
    for seen, y in ((true, 0.0), (strip, true.inner.y1 - inset)):
        suction = [a for a in generate_actions(replace(scene, objects=(seen,)), DEFAULT, CAMERA)
                   if a.is_suction]
        assert suction and {round(a.q[1], 6) for a in suction} == {round(y, 6)}
        assert all(true.outer.y0 < a.q[1] < true.outer.y1 for a in suction)
