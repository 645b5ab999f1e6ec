"""The first-order model: each move, each blocked move and each refusal on hand-built shelves."""

from __future__ import annotations

import math

import pytest

from staxbt.config import DEFAULT
from staxbt.world.action import Action
from staxbt.world.first_order import apply_action

from helpers import box, cyl, make_state, target_at

P = DEFAULT.actions


def run(state, action):
    return apply_action(state, action, P)


def test_push_moves_the_requested_distance_when_free():
    state = make_state([box("a", (0.1, 0.1, 0.1), (0.0, 0.0, 0.0))])
    result = run(state, Action("push", "a", dx=0.12))
    assert result.status == "done"
    assert result.state.get("a").position == pytest.approx((0.12, 0.0, 0.0))


def test_push_stops_at_first_contact_with_a_hidden_object():
    a = box("a", (0.1, 0.1, 0.1), (0.0, 0.0, 0.0))
    target = target_at(0.2, 0.0)  # its face at x = 0.17: 0.12 of free travel
    result = run(make_state([a], target=target), Action("push", "a", dx=0.3))
    assert result.status == "stopped" and result.blocked_by == "target"
    assert result.state.get("a").position[0] == pytest.approx(0.12)


def test_push_stops_at_the_wall_and_never_leaves_the_shelf():
    a = box("a", (0.1, 0.1, 0.1), (-0.2, 0.0, 0.0))
    result = run(make_state([a]), Action("push", "a", dx=-0.5))
    assert result.status == "stopped" and result.blocked_by == "wall"
    assert result.state.get("a").position[0] == pytest.approx(-0.35)


def test_cylinder_push_touches_a_box_corner_where_geometry_says():
    c = cyl("c", 0.05, 0.1, (0.0, 0.0, 0.0))
    b = box("b", (0.1, 0.1, 0.1), (0.2, 0.08, 0.0))  # its corner at (0.15, 0.03)
    result = run(make_state([c, b]), Action("push", "c", dx=0.2))
    # The circle touches the corner when its centre is sqrt(0.05^2 - 0.03^2) = 0.04 left of it.
    assert result.state.get("c").position[0] == pytest.approx(0.15 - 0.04, abs=1e-5)
    assert result.blocked_by == "b"


def test_push_refused_for_a_stack_base_and_for_a_stacked_object():
    base = box("base", (0.12, 0.12, 0.1), (0.0, 0.0, 0.0))
    top = box("top", (0.08, 0.08, 0.05), (0.0, 0.0, 0.1))
    state = make_state([base, top], support={"top": "base"})
    refused = run(state, Action("push", "base", dx=0.1))
    assert refused.status == "refused" and "top rests on base" in refused.reason
    assert refused.state is state
    refused = run(state, Action("push", "top", dx=0.1))
    assert refused.status == "refused" and "not on the floor" in refused.reason


def _suction(state, kind, oid, dx, dy, support, lift, place, cup=None):
    """A suction action gripping the top-face centre; lift/place are cup heights."""
    o = state.get(oid)
    q = cup or (o.position[0], o.position[1], o.top)
    return Action(kind, oid, dx=dx, dy=dy, support=support, lift_z=lift, place_z=place, q=q)


def test_rearrange_lifts_over_a_short_object_in_front():
    a = box("a", (0.08, 0.08, 0.15), (0.0, -0.1, 0.0))
    short = box("short", (0.1, 0.05, 0.06), (0.0, 0.15, 0.0))
    state = make_state([a, short])
    # Hanging 0.15 m below the cup, the box clears the 0.06 m one only with the cup above 0.21.
    too_low = run(state, _suction(state, "rearrange", "a", -0.25, -0.05, "floor", 0.18, 0.16))
    assert too_low.status == "blocked" and too_low.blocked_by == "short"
    assert too_low.reason.startswith("pull out") and too_low.state is state  # put back
    ok = run(state, _suction(state, "rearrange", "a", -0.25, -0.05, "floor", 0.22, 0.16))
    assert ok.status == "done"
    assert ok.state.get("a").position == pytest.approx((-0.25, -0.15, 0.0))


def test_destack_to_the_floor_and_restack_onto_another_object():
    base = box("base", (0.14, 0.14, 0.1), (0.0, 0.0, 0.0))
    top = cyl("top", 0.05, 0.08, (0.0, 0.0, 0.1))
    other = box("other", (0.12, 0.12, 0.05), (-0.25, 0.0, 0.0))
    state = make_state([base, top, other], support={"top": "base"})
    down = run(state, _suction(state, "destack", "top", 0.25, 0.0, "floor", 0.2, 0.1))
    assert down.status == "done" and down.state.support["top"] == "floor"
    assert down.state.get("top").position == pytest.approx((0.25, 0.0, 0.0))
    up = run(state, _suction(state, "stack", "top", -0.25, 0.0, "other", 0.2, 0.15))
    assert up.status == "done" and up.state.support["top"] == "other"
    assert up.state.get("top").position == pytest.approx((-0.25, 0.0, 0.05))  # settled on it
    assert up.state.is_top("base") and not up.state.is_top("other")


def test_grasp_blocked_when_a_taller_object_stands_in_the_tools_way():
    a = box("a", (0.08, 0.08, 0.08), (0.0, -0.1, 0.0))
    tall = box("tall", (0.1, 0.05, 0.2), (0.0, 0.1, 0.0))
    state = make_state([a, tall])
    result = run(state, _suction(state, "rearrange", "a", 0.2, 0, "floor", 0.45, 0.1))
    assert result.status == "blocked" and result.reason.startswith("grasp: met tall")
    # The tool felt the tall box where its arm passes over the short one's top.
    assert result.felt.y0 == pytest.approx(0.075) and result.felt.z0 == pytest.approx(0.08)


def test_the_cup_must_land_on_the_top_face():
    a = box("a", (0.08, 0.08, 0.08), (0.0, -0.1, 0.0))
    state = make_state([a])
    miss = _suction(state, "rearrange", "a", 0.2, 0, "floor", 0.1, 0.1, cup=(0.05, -0.1, 0.08))
    result = run(state, miss)
    assert result.status == "refused" and "misses the top face" in result.reason


def test_placement_breaking_a_stack_rule_is_refused():
    big = box("big", (0.14, 0.14, 0.1), (0.2, 0.0, 0.0))
    small = box("small", (0.06, 0.06, 0.1), (-0.2, 0.0, 0.0))
    state = make_state([big, small])
    result = run(state, _suction(state, "stack", "big", -0.4, 0.0, "small", 0.12, 0.22))
    assert result.status == "refused" and "stack rule" in result.reason
    assert "footprint" in result.reason
    assert result.state is state


def test_refused_when_the_tool_would_pass_the_ceiling():
    base = box("base", (0.14, 0.14, 0.2), (0.0, 0.0, 0.0))
    top = box("top", (0.1, 0.1, 0.18), (0.0, 0.0, 0.2))
    state = make_state([base, top], support={"top": "base"})
    result = run(state, _suction(state, "destack", "top", 0.25, 0.0, "floor", 0.48, 0.2))
    assert result.status == "refused" and "ceiling" in result.reason


def test_the_target_and_unknown_objects_are_never_moved():
    state = make_state([box("a", (0.1, 0.1, 0.1), (0.0, 0.0, 0.0))])
    assert run(state, Action("push", "target", dx=0.1)).status == "refused"
    assert run(state, Action("push", "ghost", dx=0.1)).status == "refused"
    bad = run(state, Action("push", "a", dx=math.nan))
    assert bad.status == "refused" and "not finite" in bad.reason
    low = run(state, _suction(state, "rearrange", "a", 0.2, 0.0, "floor", 0.05, 0.1))
    assert low.status == "refused" and "below its top" in low.reason


def test_a_push_into_a_hidden_box_is_a_blocked_step_that_feels_the_box():
    a = box("a", (0.1, 0.1, 0.1), (0.0, 0.0, 0.0))
    hidden = box("hidden", (0.1, 0.1, 0.1), (0.1, 0.0, 0.0))  # touching a's +x face
    result = run(make_state([a, hidden]), Action("push", "a", dx=0.1))
    assert result.status == "blocked" and result.blocked_by == "hidden" and not result.moved
    assert result.state.get("a").position == (0.0, 0.0, 0.0)
    felt = result.felt  # inside the hidden box, just beyond a's face
    assert (felt.x0, felt.x1) == pytest.approx((0.05, 0.06))
    assert (felt.y0, felt.y1, felt.z0, felt.z1) == pytest.approx((-0.05, 0.05, 0.0, 0.1))


def test_a_suction_move_sweeping_a_hidden_object_is_aborted_there():
    a = box("a", (0.08, 0.08, 0.08), (-0.2, -0.1, 0.0))
    hidden = box("hidden", (0.06, 0.06, 0.1), (0.2, -0.1, 0.0))  # where a is lowered
    state = make_state([a, hidden])
    result = run(state, _suction(state, "rearrange", "a", 0.4, 0.0, "floor", 0.2, 0.2))
    assert result.status == "blocked" and result.blocked_by == "hidden"
    assert result.reason.startswith("lower: met hidden") and result.state is state
    felt = result.felt
    assert felt.x0 >= 0.17 - 1e-9 and felt.x1 <= 0.23 + 1e-9 and felt.z1 <= 0.1 + 1e-9
