"""The support tree and the stack rules of DESIGN.md §2, each violation rejected."""

from __future__ import annotations

import pytest

from staxbt.world.state import StackRuleError

from helpers import box, cyl, make_state, target_at


def _rules(state):
    return {(p.object_id, p.rule) for p in state.violations()}


def test_a_valid_stack_has_no_violation_and_answers_queries():
    base = box("base", (0.16, 0.12, 0.10), (0.0, 0.0, 0.0))
    mid = box("mid", (0.10, 0.10, 0.08), (0.0, 0.0, 0.10))
    top = cyl("top", 0.04, 0.06, (0.0, 0.0, 0.18))
    lone = box("lone", (0.06, 0.06, 0.1), (-0.3, 0.1, 0.0))
    state = make_state([base, mid, top, lone], support={"mid": "base", "top": "mid"})
    assert state.violations() == []
    assert state.resting_on("base") == ["mid"]
    assert state.is_top("top") and not state.is_top("mid") and state.is_top("lone")
    assert state.below("top") == ["mid", "base"]
    assert state.stack_tops() == ["top"]
    assert state.stacks() == [["base", "mid", "top"]]
    assert state.level("top") == 3 and state.level("lone") == 1


def test_floating_object_is_rejected():
    base = box("base", (0.16, 0.12, 0.10), (0.0, 0.0, 0.0))
    up = box("up", (0.10, 0.10, 0.08), (0.0, 0.0, 0.12))
    assert ("up", "support") in _rules(make_state([base, up], support={"up": "base"}))
    assert ("base", "support") in _rules(make_state(
        [box("base", (0.1, 0.1, 0.1), (0.0, 0.0, 0.01))]))


def test_footprint_must_lie_inside_the_one_beneath():
    base = box("base", (0.10, 0.10, 0.10), (0.0, 0.0, 0.0))
    over = box("over", (0.08, 0.08, 0.05), (0.03, 0.0, 0.10))
    assert ("over", "footprint") in _rules(make_state([base, over], support={"over": "base"}))


def test_mixed_shapes_stack_when_the_footprint_fits():
    round_base = cyl("round", 0.07, 0.1, (0.0, 0.0, 0.0))
    square = box("square", (0.095, 0.095, 0.05), (0.0, 0.0, 0.1))  # corners 6.7 cm out
    assert make_state([round_base, square], support={"square": "round"}).violations() == []
    too_big = box("big", (0.10, 0.10, 0.05), (0.0, 0.0, 0.1))  # corners 7.07 cm out
    assert ("big", "footprint") in _rules(make_state([round_base, too_big],
                                                      support={"big": "round"}))
    plate = box("plate", (0.12, 0.12, 0.05), (0.0, 0.0, 0.0))
    can = cyl("can", 0.06, 0.1, (0.0, 0.0, 0.05))
    assert make_state([plate, can], support={"can": "plate"}).violations() == []


def test_area_rule_violation_detected_even_when_footprint_contained():
    # Containment at every level implies the area rule, so it can only break together with
    # the footprint rule; both must be reported.
    base = box("base", (0.16, 0.16, 0.1), (0.0, 0.0, 0.0))
    thin = box("thin", (0.16, 0.05, 0.05), (0.0, 0.0, 0.1))
    wide = box("wide", (0.10, 0.10, 0.05), (0.0, 0.0, 0.15))
    state = make_state([base, thin, wide], support={"thin": "base", "wide": "thin"})
    rules = _rules(state)
    assert ("wide", "footprint") in rules  # 10 cm deep on a 5 cm deep box
    assert ("wide", "cross-section") in rules  # 100 cm^2 above 80 cm^2


def test_overlap_outside_and_ceiling_are_rejected():
    a = box("a", (0.1, 0.1, 0.1), (0.0, 0.0, 0.0))
    b = box("b", (0.1, 0.1, 0.1), (0.05, 0.0, 0.0))
    assert ("a", "overlap") in _rules(make_state([a, b]))
    outside = box("out", (0.1, 0.1, 0.1), (0.38, 0.0, 0.0))
    assert ("out", "inside shelf") in _rules(make_state([outside]))
    base = box("base", (0.16, 0.16, 0.22), (0.0, 0.0, 0.0))
    high = box("high", (0.1, 0.1, 0.20), (0.0, 0.0, 0.22))
    assert ("high", "ceiling margin") in _rules(make_state([base, high], support={"high": "base"}))


def test_touching_objects_do_not_collide():
    a = box("a", (0.1, 0.1, 0.1), (0.0, 0.0, 0.0))
    b = box("b", (0.1, 0.1, 0.1), (0.1, 0.0, 0.0))
    c = cyl("c", 0.05, 0.1, (0.0, 0.1, 0.0))
    assert make_state([a, b, c]).violations() == []


def test_support_cycles_and_unknown_supports_are_rejected():
    a = box("a", (0.1, 0.1, 0.1), (0.0, 0.0, 0.0))
    assert ("a", "support") in _rules(make_state([a], support={"a": "ghost"}))
    b = box("b", (0.1, 0.1, 0.1), (0.0, 0.0, 0.1))
    c = box("c", (0.1, 0.1, 0.1), (0.0, 0.0, 0.2))
    cyclic = make_state([b, c], support={"b": "c", "c": "b"})
    assert any(rule == "support" for _, rule in _rules(cyclic))


def test_nothing_rests_on_the_target():
    target = target_at(0.0, 0.0)
    up = box("up", (0.05, 0.05, 0.05), (0.0, 0.0, 0.06))
    assert ("up", "support") in _rules(make_state([up], target=target, support={"up": "target"}))


def test_with_moved_enforces_rules_and_stack_order():
    base = box("base", (0.16, 0.12, 0.10), (0.0, 0.0, 0.0))
    top = box("top", (0.10, 0.10, 0.08), (0.0, 0.0, 0.10))
    state = make_state([base, top], support={"top": "base"})
    with pytest.raises(StackRuleError, match="stack order"):
        state.with_moved("base", (0.2, 0.0, 0.0), "floor")
    moved = state.with_moved("top", (0.25, 0.0, 0.0), "floor")
    assert moved.support["top"] == "floor" and moved.get("top").position == (0.25, 0.0, 0.0)
    assert state.get("top").position == (0.0, 0.0, 0.10)  # the original is untouched
    with pytest.raises(StackRuleError, match="overlap"):
        state.with_moved("top", (0.05, 0.0, 0.0), "floor")
    with pytest.raises(StackRuleError, match="target"):
        state.with_moved("target", (0.0, 0.1, 0.0), "floor")
